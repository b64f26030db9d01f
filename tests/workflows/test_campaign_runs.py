"""Real tiny campaigns: a killed campaign resumes without re-running finished jobs or leaving
half-written files; a failing job is recorded while the others complete (on a dask LocalCluster);
a calibration over too few runs is refused in one line."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from workflows.campaign import Campaign, job_state, read_results, run_campaign
from workflows.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _attempts(job: Path) -> int:
    p = job / "attempts.jsonl"
    return len(p.read_text().splitlines()) if p.exists() else 0


def test_killed_campaign_resumes_without_rerunning_finished_jobs(campaign_file, tmp_path):
    path = campaign_file('"channel.slope" = [28.0, 30.0]')
    out = tmp_path / "out"
    jobs = [out / "jobs" / s.id for s in Campaign.from_toml(path).scenes()]
    cmd = [sys.executable, "-m", "workflows.cli", "campaign", "run", str(path), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 150
        while time.time() < deadline and not ((jobs[0] / "job.json").exists() and _attempts(jobs[1]) >= 1):
            assert proc.poll() is None, proc.stderr.read()
            time.sleep(0.2)
        assert (jobs[0] / "job.json").exists(), "first job did not finish in time"
        time.sleep(1.0)                                   # let the second job's LAMMPS get going
        os.killpg(proc.pid, signal.SIGKILL)               # the whole campaign: main process and worker
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert job_state(jobs[0])["status"] == "done"
    assert job_state(jobs[1])["status"] == "pending"      # killed: nothing says it is done
    for f in (jobs[1] / "run").glob("*"):                 # anything under a final name is whole
        if f.name == "particles.h5":
            with h5py.File(f, "r") as h:
                assert h["time"].shape[0] > 0
        if f.name == "run.json":
            json.loads(f.read_text())
    first_record = (jobs[0] / "run" / "run.json").read_text()

    run = run_campaign(Campaign.from_toml(path), out, workers=1, log=lambda m: None)
    assert run.skipped == [jobs[0].name] and run.done == [jobs[1].name] and not run.failed
    assert _attempts(jobs[0]) == 1                        # never run twice
    assert _attempts(jobs[1]) == 2                        # the killed attempt, then the restart
    assert (jobs[0] / "run" / "run.json").read_text() == first_record
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]
    table = read_results(out)
    assert list(table["status"]) == ["done", "done"] and table["C"].notna().all()


def test_failing_job_is_recorded_and_others_complete_on_dask(campaign_file, tmp_path, capsys):
    pytest.importorskip("dask.distributed")
    # E = 200 Pa passes the Scene's checks but the pile would overlap far beyond max_overlap:
    # the job's run refuses it (a bad scene that slipped past the campaign).
    path = campaign_file('"particles.youngs_modulus" = [1.0e6, 200.0]', mode="grid")
    out = tmp_path / "out"
    run = run_campaign(Campaign.from_toml(path), out, workers=2, executor="dask", log=lambda m: None)
    assert len(run.done) == 1 and len(run.failed) == 1
    reason = next(iter(run.failed.values()))
    assert "too soft" in reason and "particles.youngs_modulus" in reason
    failed_job = out / "jobs" / next(iter(run.failed))
    assert job_state(failed_job)["status"] == "failed"
    table = read_results(out)
    assert sorted(table["status"]) == ["done", "failed"]
    assert "too soft" in table.loc[table["status"] == "failed", "reason"].iloc[0]
    # Re-running keeps the failure (no retry unless asked) and runs nothing.
    again = run_campaign(Campaign.from_toml(path), out, workers=1, log=lambda m: None)
    assert len(again.skipped) == 2 and not again.done
    # One finished run is fewer than any fit needs.
    capsys.readouterr()
    assert main(["calibrate", str(out), "--include-unsteady"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "calibration needs at least 3 runs" in err and "has 1 of 2" in err


def _arresting_campaign(path: Path, verdicts_done: str) -> Path:
    # a tiny layer on a flat base, not sampled unless steady: its run ends "arrested"
    from tests.workflows.conftest import TINY

    path.write_text(f'[campaign]\nname = "arrest"\nbase = "{TINY}"\n{verdicts_done}\n\n[base]\n'
                    "run = { settle_time = 0.1, tilt_time = 0.01, flow_time = 0.06, steady_window = 0.025, "
                    "steady_windows = 2, check_interval = 0.005, sample_time = 0.005, sample_unsteady = false }\n"
                    'channel = { base = "flat" }\nwalls = { side_walls = false }\n\n'
                    '[sweep]\n"channel.slope" = [0.0]\n\n[analysis]\nblocks = 2\n')
    return path


def test_a_verdict_the_campaign_takes_as_its_result_finishes_the_job_as_done(tmp_path):
    """An arrested layer (a real LAMMPS run) is a failed job by default, and a done one, with
    its verdict and nothing analysed, once the campaign lists "arrested" in verdicts_done; the
    second campaign judges the job again from its run.json without running it again, and
    shipping it copies its scene and run records only."""
    from workflows.ship import ship

    out = tmp_path / "out"
    first = run_campaign(Campaign.from_toml(_arresting_campaign(tmp_path / "a.toml", "")), out, workers=1,
                         log=lambda m: None)
    (jid, reason), = first.failed.items()
    assert reason.startswith("run verdict 'arrested'")
    job = out / "jobs" / jid
    record = (job / "run" / "run.json").read_text()
    campaign = Campaign.from_toml(_arresting_campaign(tmp_path / "b.toml", 'verdicts_done = ["arrested"]'))
    again = run_campaign(campaign, out, workers=1, log=lambda m: None)
    assert again.done == [jid] and not again.failed
    state = job_state(job)
    assert state["status"] == "done" and state["verdict"] == "arrested" and state["sampled"] is False
    assert state["run_reused"] and (job / "run" / "run.json").read_text() == record
    assert not (job / "analysis").exists() and _attempts(job) == 2
    table = read_results(out)
    assert list(table["status"]) == ["done"] and list(table["verdict"]) == ["arrested"]
    summary = ship(out, tmp_path / "shipped")
    assert sorted(p.name for p in (tmp_path / "shipped" / "jobs" / jid).iterdir()) == \
        ["job.json", "run.json", "scene.toml"], summary


def test_frames_of_a_pile_at_rest_finish_the_job_as_done_without_the_flow_analysis(tmp_path):
    """A layer on a level flat base sampled regardless of its verdict (sample_unsteady), run in
    LAMMPS; its frames are then set at rest (every velocity 0: the known answer "no flow") and the
    job run again, which reuses the run: the steady-flow analysis refuses the frames, and the job
    is done with them, marked not analysed with the reason; shipping copies its scene and run
    records."""
    import shutil

    from tests.workflows.conftest import TINY
    from workflows.ship import ship

    path = tmp_path / "rest.toml"
    path.write_text(f'[campaign]\nname = "rest"\nbase = "{TINY}"\n\n[base]\n'
                    "run = { settle_time = 0.1, tilt_time = 0.001, flow_time = 0.0, steady_window = 0.025, "
                    "steady_windows = 2, check_interval = 0.005, sample_time = 0.01, sample_unsteady = true }\n"
                    'channel = { base = "flat" }\nwalls = { side_walls = false }\n\n'
                    '[sweep]\n"channel.slope" = [0.0]\n\n[analysis]\nblocks = 2\n')
    out = tmp_path / "out"
    campaign = Campaign.from_toml(path)
    run_campaign(campaign, out, workers=1, log=lambda m: None)
    (scene,) = campaign.scenes()
    job = out / "jobs" / scene.id
    with h5py.File(job / "run" / "particles.h5", "r+") as f:
        f["particles/all/velocity/value"][...] = 0.0
    (job / "job.json").unlink(missing_ok=True)
    shutil.rmtree(job / "analysis", ignore_errors=True)
    again = run_campaign(campaign, out, workers=1, log=lambda m: None)
    assert again.done == [scene.id] and not again.failed, again.failed
    state = job_state(job)
    assert state["status"] == "done" and state["run_reused"]
    assert state["analysed"] is False and "NoFlowError" in state["analysis_reason"]
    ship(out, tmp_path / "shipped")
    assert sorted(p.name for p in (tmp_path / "shipped" / "jobs" / scene.id).iterdir()) == \
        ["job.json", "run.json", "scene.toml"]


def test_verdicts_done_outside_the_run_verdicts_are_refused_in_one_line(tmp_path):
    from workflows.campaign import CampaignError

    with pytest.raises(CampaignError, match=r"^campaign\.verdicts_done = \['steady'\] is not allowed: expected a "
                                            r"list of run verdicts among arrested, accelerating"):
        Campaign.from_toml(_arresting_campaign(tmp_path / "c.toml", 'verdicts_done = ["steady"]'))
