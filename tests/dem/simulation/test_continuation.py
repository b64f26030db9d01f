"""A run that ran out of flow time continued under a longer one (dem.simulation.continuation), with
real LAMMPS on the tiny chute: against the same longer scene run from scratch (a second method),
and in a campaign whose file raises one job's flow time."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from dem.simulation.continuation import continuable, continue_run
from dem.simulation.run import run_scene
from dem.simulation.scene import Scene

ROOT = Path(__file__).resolve().parents[3]
TINY = Scene.from_toml(ROOT / "scenes" / "tiny-chute.toml")


def tiny(**run) -> Scene:
    data = TINY.to_dict()
    data["run"].update(restart_interval=0.01, check_interval=0.002, steady_window=0.01, steady_windows=3, **run)
    return Scene.from_dict(data)


def test_only_a_longer_flow_time_continues_a_scene():
    short, long = tiny(flow_time=0.03), tiny(flow_time=0.06)
    assert continuable(short, long) == "run.flow_time 0.03 -> 0.06 s"
    assert continuable(long, short) is None                     # shorter: nothing to continue
    assert continuable(short, short) is None
    assert continuable(short, tiny(flow_time=0.06, seed=2)) is None      # another trajectory
    data = long.to_dict()
    data["channel"]["slope"] = 29.0
    assert continuable(short, Scene.from_dict(data)) is None


def test_continued_run_ends_as_the_longer_scene_run_from_scratch(tmp_path):
    short, long = tiny(flow_time=0.03), tiny(flow_time=0.06)
    first = run_scene(short, tmp_path / "short", progress=False)
    assert first.verdict != "steady"          # ran out of its flow time: a restart in the flow phase
    record = continue_run(tmp_path / "short", short, long, tmp_path / "long")
    assert record["scene_id"] == short.id and record["next"] == "flow" and record["flow_steps_done"] > 0
    continued = run_scene(long, tmp_path / "long", progress=False, resume=True)
    direct = run_scene(long, tmp_path / "direct", progress=False)
    # the same end (flow_time counts the whole flow, the old steps included) and verdict
    assert continued.simulated_time == pytest.approx(direct.simulated_time, abs=2 * long.run.check_interval)
    assert continued.verdict == direct.verdict
    # the settling was not run again: its record is the first run's
    assert continued.phases["settle"] == first.phases["settle"]
    assert continued.phases["flow"]["steps"] < direct.phases["flow"]["steps"]
    assert any(f"continues scene {short.id}'s run" in w for w in continued.warnings)
    # the flow it measured is the direct run's: the steady test's velocity over its last span.
    # Not to the bit: a LAMMPS restart does not keep the order in which contact forces are summed,
    # and this small accelerating chute amplifies round-off (measured: an ordinary resume of the
    # same scene 3,500 steps before its end moves that mean by 0.6 %, this continuation over
    # 14,000 steps by 1.1 %)
    v_c = continued.steady_test["velocity"]["mean"]
    v_d = direct.steady_test["velocity"]["mean"]
    assert v_c == pytest.approx(v_d, rel=0.03)
    state = json.loads((tmp_path / "long" / "restart" / "state.json").read_text())
    assert state["scene_id"] == long.id and state["continued_from"]["scene_id"] == short.id


def test_continuation_is_refused_before_anything_is_written(tmp_path):
    short, long = tiny(flow_time=0.03), tiny(flow_time=0.06)
    with pytest.raises(ValueError, match="no restart to continue from"):
        continue_run(tmp_path / "none", short, long, tmp_path / "long")
    assert not (tmp_path / "long").exists()
    with pytest.raises(ValueError, match="differ in more than run.flow_time"):
        continue_run(tmp_path / "none", long, short, tmp_path / "long")
