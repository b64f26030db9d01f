"""The stand-alone input says that it has no steady test and how long it runs."""
from __future__ import annotations

import re
from pathlib import Path

from dem.simulation.inputs import render
from dem.simulation.scene import Scene

ROOT = Path(__file__).resolve().parents[3]


def test_header_states_no_steady_test_and_the_run_length():
    scene = Scene.from_toml(ROOT / "scenes" / "scaled-small.toml")
    text = render(scene)
    head = "\n".join(text.splitlines()[:10])
    assert "No steady-state test" in head
    runs = sum(int(n) for n in re.findall(r"^run\s+(\d+)", text, re.M))       # what LAMMPS will execute
    total = int(re.search(r"#   total\s+([\d,]+) steps", text).group(1).replace(",", ""))
    assert total == runs
    dt = float(re.search(r"^timestep\s+(\S+)", text, re.M).group(1))
    rc = scene.run
    planned = rc.settle_time + rc.tilt_time + rc.flow_time + rc.sample_time
    assert abs(total * dt - planned) <= 4 * dt      # each phase rounds up to whole steps
