"""``granflow campaign status``: a running job shows where its LAMMPS run stands, read from the
state.json of its newest restart (a real tiny run), without touching LAMMPS."""
from __future__ import annotations

import json
from pathlib import Path

from dem.simulation.run import run_scene
from dem.simulation.scene import Scene
from workflows.campaign_status import campaign_status, status_lines
from workflows.job_lock import claim, release

ROOT = Path(__file__).resolve().parents[2]


def test_a_running_job_shows_the_simulated_time_and_velocity_of_its_newest_restart(tmp_path):
    data = Scene.from_toml(ROOT / "scenes" / "tiny-chute.toml").to_dict()
    data["run"].update(flow_time=0.06, restart_interval=0.02, sample_unsteady=True)
    scene = Scene.from_dict(data)
    job = tmp_path / "camp" / "jobs" / scene.id
    record = run_scene(scene, job / "run", progress=False)
    state = json.loads((job / "run" / "restart" / "state.json").read_text())
    flow_checks = state["flow"]["monitor"]["times"]
    assert state["next"] == "flow" and flow_checks          # a restart within the flow
    assert claim(job) is not None                            # held by this live process: running
    try:
        st = campaign_status(tmp_path / "camp")
    finally:
        release(job)
    at = st["running"][scene.id]["progress"]
    assert at["phase"] == "flow" and at["simulated_s"] == flow_checks[-1]
    # the newest flow restart lies after the launch and before the run's end
    before_flow = sum(p["time"] for p in state["phases"].values())
    assert before_flow < at["simulated_s"] <= record.simulated_time
    assert at["mean_velocity_m_s"] == state["flow"]["monitor"]["series"]["velocity"][-1] > 0.0
    line = next(s for s in status_lines(st) if s.startswith(f"  running {scene.id}"))
    assert f"{at['simulated_s']:.2f} s simulated at its newest restart" in line and "resumes at flow" in line
