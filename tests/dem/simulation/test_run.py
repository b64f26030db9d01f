"""Real LAMMPS runs of tiny chutes (seconds each): flow, verdicts, particles.h5, run.json,
stress balance, restart, error handling, two MPI ranks."""
import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from dem.simulation import inputs
from dem.simulation import run as dem_run
from dem.simulation.lammps_session import LammpsError
from dem.particles.frames import ParticleFrames
from dem.simulation.run import VERDICTS, run_scene
from dem.simulation.scene import Scene

ROOT = Path(__file__).resolve().parents[3]
TINY = Scene.from_toml(ROOT / "scenes" / "tiny-chute.toml")


def tiny(**changes) -> Scene:
    data = TINY.to_dict()
    for key, value in changes.items():
        section, name = key.split("__")
        data[section][name] = value
    return Scene.from_dict(data)


def test_tiny_chute_flows_and_writes_valid_particles(tmp_path):
    scene = tiny(run__flow_time=0.06, run__sample_unsteady=True)
    record = run_scene(scene, tmp_path, progress=False)
    assert record.verdict in VERDICTS and record.reason
    on_disk = json.loads((tmp_path / "run.json").read_text())
    assert on_disk["verdict"] == record.verdict and on_disk["scene_id"] == scene.id
    assert on_disk["lammps_version"].startswith("LAMMPS 2025")
    assert on_disk["steps"] == record.steps > 0 and on_disk["simulated_time"] > 0.15
    frames = ParticleFrames.open(tmp_path / "particles.h5")
    assert frames.n_frames == record.n_frames >= 4
    assert frames.n_particles == record.n_particles
    assert frames.scene["channel"]["slope"] == 30.0
    assert set(np.unique(frames.types)) == {1, 2}
    assert np.all(np.diff(frames.times) > 0)
    last = list(frames.iter_frames())[-1]
    free = frames.types == 1
    assert last.position.shape == (frames.n_particles, 3)
    # Flowing downstream (+y), inside the channel, above the base.
    assert last.velocity[free, 1].mean() > 0.005
    assert np.all((last.position[:, 0] > 0) & (last.position[:, 0] < scene.width_m))
    assert np.all(last.position[free, 2] > 0)
    assert not list(tmp_path.glob("*.tmp"))
    # A resumed run continues from the restart written after the tilt, also from a folder moved
    # elsewhere (state.json records the restart's absolute path; the restart beside it is used)
    moved = tmp_path.parent / (tmp_path.name + "-moved")
    shutil.move(tmp_path, moved)
    again = run_scene(scene, moved, progress=False, resume=True)
    assert any(f"resumed from {moved}" in w for w in again.warnings) and again.n_frames == record.n_frames


def test_gentle_slope_arrests_and_stress_balances_weight(tmp_path):
    # At rest on a flat base with a periodic width, the contact virial must carry the weight:
    # sum over grains of S_zz = -sum m g z (the base contacts sit at z = 0).
    scene = tiny(channel__slope=0.0, channel__base="flat", walls__side_walls=False,
                 run__flow_time=0.06, run__steady_window=0.025, run__steady_windows=2, run__sample_time=0.005,
                 run__sample_unsteady=True, sampling__stress=True)
    record = run_scene(scene, tmp_path, progress=False)
    assert record.verdict == "arrested"
    frames = ParticleFrames.open(tmp_path / "particles.h5")
    assert frames.has_stress
    frame = list(frames.iter_frames())[-1]
    mass = scene.particles.density * 4.0 / 3.0 * math.pi * frames.radius ** 3
    weight_moment = float(np.sum(mass * 9.81 * frame.position[:, 2]))
    assert float(np.sum(frame.stress[:, 2])) == pytest.approx(-weight_moment, rel=0.03)


def test_steep_slope_is_not_steady(tmp_path):
    record = run_scene(tiny(channel__slope=50.0, run__flow_time=0.06), tmp_path, progress=False)
    assert record.verdict in ("accelerating", "not_steady", "timestep_unsafe")
    assert record.particles is None and not (tmp_path / "particles.h5").exists()


def test_lammps_error_is_raised_with_message_and_step_and_leaves_nothing(tmp_path, monkeypatch):
    real = inputs.build_deck

    def broken(scene, **kw):
        deck = real(scene, **kw)
        # A huge sideways force throws grains through the side wall: LAMMPS loses atoms.
        phases = tuple(dataclasses.replace(p, before=p.before + "fix kick free addforce 1.0e3 0 0\n")
                       if p.name == "sample" else p for p in deck.phases)
        return dataclasses.replace(deck, phases=phases)

    monkeypatch.setattr(dem_run.inputs, "build_deck", broken)
    with pytest.raises(LammpsError, match=r"phase sample at step \d+: ERROR: .*[Ll]ost atoms"):
        run_scene(tiny(run__flow_time=0.01, run__sample_unsteady=True), tmp_path, progress=False)
    assert not (tmp_path / "particles.h5").exists() and not (tmp_path / "run.json").exists()
    assert not list(tmp_path.glob("*.tmp"))


def test_two_ranks_through_mpiexec(tmp_path):
    scene = tiny(run__flow_time=0.01, run__sample_time=0.01, run__sample_unsteady=True)
    record = run_scene(scene, tmp_path, np=2, progress=False)
    assert record.ranks == 2 and record.n_frames >= 2
    assert ParticleFrames.open(tmp_path / "particles.h5").n_particles == record.n_particles


@pytest.mark.parametrize("side_walls", [True, False])
def test_weir_blocks_grains_and_bed_stays_frozen(tmp_path, side_walls):
    scene = Scene.from_dict({
        "particles": {"youngs_modulus": 1e6}, "walls": {"youngs_modulus": 1e6, "side_walls": side_walls},
        "channel": {"width": 4, "length": 6, "fill_height": 3, "base": "bed", "bed_thickness": 1.5,
                    "weir_height": 1.5, "slope": 35.0},
        "run": {"settle_time": 0.04, "tilt_time": 0.005, "flow_time": 0.03, "sample_time": 0.005,
                "check_interval": 0.0025, "steady_window": 0.0125, "sample_unsteady": True},
        "sampling": {"interval": 0.0025}})
    record = run_scene(scene, tmp_path, progress=False)
    assert record.verdict in ("not_steady", "accelerating", "steady", "arrested"), record.reason
    frames = ParticleFrames.open(tmp_path / "particles.h5")
    frame = list(frames.iter_frames())[-1]
    free, bed = frames.types == 1, frames.types == 2
    assert bed.sum() > 10 and np.all(frame.velocity[bed] == 0.0)
    (y0, y1), h = scene.weir_span, scene.channel.weir_height * scene.d
    x = frame.position[free]
    inside = (x[:, 1] > y0) & (x[:, 1] < y1) & (x[:, 2] < h)
    assert not inside.any(), "grain centres inside the weir block"


def test_overlap_check_ends_a_too_soft_run(tmp_path):
    # A limit below the overlaps of ordinary impacts must end the run with a verdict, not data.
    record = run_scene(tiny(run__max_overlap=0.004, run__flow_time=0.05, run__sample_unsteady=True),
                       tmp_path, progress=False)
    assert record.verdict == "too_soft" and "overlap" in record.reason
    assert record.particles is None and json.loads((tmp_path / "run.json").read_text())["verdict"] == "too_soft"


def _momentum_rate(frames, scene):
    """d/dt of the free grains' downslope momentum from the particle frames (least squares)."""
    free = frames.types == 1
    mass = scene.particles.density * 4.0 / 3.0 * math.pi * frames.radius[free] ** 3
    p = [float(np.sum(mass * fr.velocity[free, 1])) for fr in frames.iter_frames()]
    return np.polyfit(frames.times, p, 1)[0], float(np.sum(mass))


def test_force_balance_of_an_accelerating_sample_is_its_acceleration(tmp_path):
    # Sampled right after the tilt the flow accelerates: the boundary forces do not carry the
    # weight, and what is left over is the momentum change read from the particle velocities.
    scene = tiny(run__flow_time=0.0, run__sample_time=0.05, run__sample_unsteady=True,
                 sampling__interval=0.0025)
    record = run_scene(scene, tmp_path, progress=False)
    fb = record.force_balance
    rate, mass = _momentum_rate(ParticleFrames.open(tmp_path / "particles.h5"), scene)
    expected = rate / (mass * 9.81 * math.sin(math.radians(30.0)))
    assert fb["weight_downslope"] == pytest.approx(mass * 9.81 * 0.5, rel=1e-9)
    res = fb["residual"]
    assert res["value"] > 3 * res["stderr"] and expected > 0.05
    assert abs(res["value"] - expected) < 3 * res["stderr"] + 0.02
    assert fb["base_shear"]["value"] > 0 and fb["wall_shear"]["value"] > 0
    assert 0 < fb["wall_friction"]["value"] <= scene.walls.friction + 1e-9


def test_force_balance_of_a_pile_at_rest_closes(tmp_path):
    # Below its stop angle the pile arrests: weight and boundary forces balance within the error,
    # and the base carries the weight's normal component less what the walls hold by friction.
    scene = tiny(channel__slope=12.0, run__flow_time=0.1, run__steady_window=0.025, run__steady_windows=2,
                 run__sample_time=0.02, run__sample_unsteady=True, sampling__interval=0.0025)
    record = run_scene(scene, tmp_path, progress=False)
    assert record.verdict == "arrested"
    fb = record.force_balance
    res = fb["residual"]
    assert abs(res["value"]) < max(3 * res["stderr"], 0.02)
    assert fb["base_normal"]["value"] == pytest.approx(fb["weight_normal"], rel=0.1)
    assert fb["base_friction"]["value"] <= math.tan(math.radians(12.0)) * 1.1


def test_resumed_flow_keeps_its_steady_history_and_flow_time(tmp_path):
    # A run that never turns steady writes flow restarts; resuming from the last one must
    # continue the steady test's checks (not start a new span) and end when the flow's total
    # flow_time is reached, i.e. at the same simulated time as the uninterrupted run.
    scene = tiny(run__flow_time=0.06, run__restart_interval=0.02, run__sample_unsteady=True,
                 run__steady_window=0.03, run__steady_windows=3)
    first = run_scene(scene, tmp_path, progress=False)
    state = json.loads((tmp_path / "restart" / "state.json").read_text())
    assert state["next"] == "flow" and state["flow"]["done_steps"] > 0
    checks = len(state["flow"]["monitor"]["times"])
    assert checks > 0 and max(state["flow"]["monitor"]["times"]) <= first.simulated_time
    again = run_scene(scene, tmp_path, progress=False, resume=True)
    assert any(f"with {checks} checks" in w for w in again.warnings)
    assert again.phases["flow"]["steps"] == first.phases["flow"]["steps"] - state["flow"]["done_steps"]
    assert again.simulated_time == pytest.approx(first.simulated_time, abs=2 * scene.run.check_interval)


def test_a_collapse_column_stands_over_its_bed_when_the_flow_begins_and_spreads_both_ways(tmp_path):
    # a settled 6 d layer cut to a 2 d bed outside a 4 d column: right after the cut no grain
    # centre lies above the cut outside the column; then the column slumps onto the bed, on
    # both sides alike (the periodic length holds one column spreading both ways)
    scene = Scene.from_dict({
        "particles": {"youngs_modulus": 1e6}, "walls": {"side_walls": False},
        "channel": {"width": 3, "length": 12, "fill_height": 6, "slope": 0.0, "base": "rough",
                    "column_length": 4, "column_bed": 2},
        "run": {"settle_time": 0.1, "tilt_time": 0.0005, "flow_time": 0.0, "sample_time": 0.04,
                "check_interval": 0.004, "steady_window": 0.02, "sample_unsteady": True},
        "sampling": {"interval": 0.002}})
    record = run_scene(scene, tmp_path, progress=False)
    assert record.particles is not None, record.reason
    frames = ParticleFrames.open(tmp_path / "particles.h5")
    y0, y1, z_cut = scene.column_span
    d = scene.d
    free = frames.types == 1
    frame_list = list(frames.iter_frames())
    first, last = frame_list[0], frame_list[-1]
    y, z = first.position[free, 1], first.position[free, 2]
    outside = (y < y0 - 0.5 * d) | (y > y1 + 0.5 * d)
    assert not np.any(z[outside] > z_cut + 0.5 * d), "grains above the bed outside the column after the cut"
    assert np.any(z[~outside] > z_cut + 3 * d), "the column is not there"
    # the column's grains above the bed end on both sides of it, about as many on each
    tall = free & (first.position[:, 2] > z_cut + d)
    ye = last.position[tall, 1]
    left, right = int(np.sum(ye < y0)), int(np.sum(ye > y1))
    assert left > 3 and right > 3 and abs(left - right) <= 0.5 * (left + right), (left, right)
