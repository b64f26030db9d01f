"""Continuing a run under a longer flow time, from the restart of the run that ran out of it.

``run.flow_time`` only caps the flow phase: up to the cap, a scene with a longer one runs the same
steps (the deck, the time step, the steady test's checks do not depend on it). So a run that
reached its cap without a steady verdict need not be repeated from the settling: the scene with
the longer cap (another job id) takes the old run's newest flow restart and its steady-test
history and goes on. Every other field changes the trajectory and is refused.

    what = continuable(old_scene, new_scene)         # "run.flow_time 12 -> 24 s", or None
    continue_run(old_run_dir, old_scene, new_scene, new_run_dir)

The new run folder gets the old restart and a state.json in the new scene's name that records
where it came from (``continued_from``: the old scene's id, its step, the flow steps done and its
flow time); the run then resumes as from its own restart (``dem.simulation.run``) and says so in
run.json's warnings.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from dem.simulation.scene import Scene
from granflow_io import write_text

# Fields that only cap the run: the trajectory up to the old cap is the same under a longer one.
CAP_FIELDS = ("run.flow_time",)
# Phases a restart may resume into (a state after the flow, e.g. of a sampled run, is not continued).
RESUMABLE = ("tilt", "launch", "flow")


def _without_caps(scene: Scene) -> dict:
    data = scene.to_dict()
    for dotted in CAP_FIELDS:
        section, name = dotted.split(".")
        data.get(section, {}).pop(name, None)
    return data


def continuable(old: Scene, new: Scene) -> str | None:
    """A one-line description of what the new scene extends (``run.flow_time 12 -> 24 s``), or None
    when the new scene is not the old one with a longer flow time."""
    if _without_caps(old) != _without_caps(new) or not new.run.flow_time > old.run.flow_time:
        return None
    return f"run.flow_time {old.run.flow_time:g} -> {new.run.flow_time:g} s"


def continue_run(old_run: Path, old_scene: Scene, new_scene: Scene, new_run: Path) -> dict:
    """Lay the old run's newest restart out in ``new_run`` so that resuming it runs ``new_scene``;
    returns the ``continued_from`` record. Refused (ValueError, nothing written) when the scenes
    are not continuable, the new folder already has a restart, or the old one has no restart in a
    resumable phase."""
    what = continuable(old_scene, new_scene)
    if what is None:
        raise ValueError(f"scene {new_scene.id} does not continue scene {old_scene.id}: they differ in more "
                         f"than {', '.join(CAP_FIELDS)} (or the new flow time is not longer)")
    old_state_path = Path(old_run) / "restart" / "state.json"
    if not old_state_path.exists():
        raise ValueError(f"{old_state_path}: no restart to continue from")
    state = json.loads(old_state_path.read_text())
    if state.get("scene_id") != old_scene.id:
        raise ValueError(f"{old_state_path} belongs to scene {state.get('scene_id')}, not {old_scene.id}")
    if state.get("next") not in RESUMABLE:
        raise ValueError(f"{old_state_path}: its restart resumes the {state.get('next')!r} phase; only "
                         + ", ".join(RESUMABLE) + " are continued")
    restart = old_state_path.parent / Path(state["file"]).name
    if not restart.exists():
        raise ValueError(f"{restart}: the restart that {old_state_path} names is missing")
    target = Path(new_run) / "restart"
    if (target / "state.json").exists():
        raise ValueError(f"{target / 'state.json'} exists: {new_run} has a run of its own to resume")
    record = {"scene_id": old_scene.id, "step": state.get("step"), "next": state["next"],
              "flow_steps_done": (state.get("flow") or {}).get("done_steps", 0), "extends": what,
              "old_flow_time": old_scene.run.flow_time}
    target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(restart, target / restart.name)
    state.update(file=str(target / restart.name), scene_id=new_scene.id, continued_from=record)
    write_text(target / "state.json", json.dumps(state, indent=2))   # last: the restart is in place
    return record
