"""The start protocol on real LAMMPS (about 40 s): at a slope between the stop and start angles
a pile settled at rest stays at rest, and the same pile started from a flowing state (tilted
beyond its start angle first, then lowered) keeps flowing to a steady state. The band was
measured on this scene beforehand (scenes/start-band.toml gives the scan); the test checks the
physical hysteresis the protocol exists for (Silbert et al. 2001's start from a steep slope)."""
import dataclasses
import json
import math
from pathlib import Path

from dem.simulation.run import run_scene
from dem.simulation.scene import GRAVITY, Scene

ROOT = Path(__file__).resolve().parents[3]
BAND = Scene.from_toml(ROOT / "scenes" / "start-band.toml")


def test_slope_in_the_band_stays_at_rest_from_rest_and_flows_steadily_when_started(tmp_path):
    assert BAND.run.start_slope == 0 and BAND.channel.slope == 21.0
    at_rest = run_scene(BAND, tmp_path / "rest", progress=False)
    assert at_rest.verdict == "arrested", at_rest.reason
    assert "launch" not in at_rest.phases

    started = dataclasses.replace(BAND, run=dataclasses.replace(BAND.run, start_slope=26.0,
                                                                start_time=0.3))
    flowing = run_scene(started, tmp_path / "flowing", progress=False)
    assert flowing.verdict == "steady", flowing.reason
    launch = flowing.phases["launch"]
    assert math.isclose(launch["time"], 0.3, rel_tol=0.02)
    speed = flowing.steady_test["velocity"]["mean"]
    # A real flow, not a creep: well above the arrest threshold and of the order of sqrt(g h).
    assert speed > 20 * BAND.run.arrest_speed * math.sqrt(GRAVITY * BAND.d)
    assert 0.05 < speed / math.sqrt(GRAVITY * BAND.channel.fill_height * BAND.d) < 5
    # The steady state is that of the target slope: the restart after the launch carries it.
    state = json.loads((tmp_path / "flowing" / "restart" / "state.json").read_text())
    assert state["tilt"] == math.radians(21.0)
