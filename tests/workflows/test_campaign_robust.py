"""Real tiny campaigns under the failures users meet: a job's process killed with SIGKILL, an
executor's worker killed (the pool rebuilt), changed analysis options, two campaign files in one
folder, a second driver on the same folder, a job over its wall-time limit."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

from workflows.campaign import Campaign, job_state, read_results, run_campaign
from workflows.cli import main
from workflows.job_lock import claim, read_claim, release
from workflows.jobs import run_job


def _attempts(job) -> int:
    p = job / "attempts.jsonl"
    return len(p.read_text().splitlines()) if p.exists() else 0


def _wait(cond, timeout=180.0, what=""):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if cond():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_killed_job_process_fails_alone_and_a_lost_worker_rebuilds_the_pool(campaign_file, tmp_path):
    path = campaign_file('"channel.slope" = [27.0, 29.0, 31.0]')
    out = tmp_path / "out"
    jobs = [out / "jobs" / s.id for s in Campaign.from_toml(path).scenes()]
    box = {}
    thread = threading.Thread(target=lambda: box.update(run=run_campaign(Campaign.from_toml(path), out, workers=2,
                                                                         log=lambda m: None)))
    thread.start()
    try:
        running = lambda: [j for j in jobs if (read_claim(j) or {}).get("worker_pid")]  # noqa: E731
        _wait(lambda: len(running()) == 2, what="two jobs running")
        a, b = running()
        time.sleep(1.0)
        os.kill(read_claim(a)["worker_pid"], signal.SIGKILL)      # the job's own process (LAMMPS inside)
        _wait(lambda: job_state(a)["status"] == "failed", what="the killed job recorded")
        os.kill(read_claim(b)["pid"], signal.SIGKILL)             # the executor's worker process itself
    finally:
        thread.join(timeout=300)
    run = box["run"]
    assert run.failed == {a.name: "job process killed by signal SIGKILL"}
    assert sorted(run.done) == sorted(j.name for j in jobs if j != a)
    assert _attempts(b) == 2                                  # lost with its worker, run again on the new pool
    assert all(job_state(j)["status"] == "done" for j in jobs if j != a)
    assert not any((j / "claim.json").exists() for j in jobs)


def test_changed_analysis_reruns_only_the_analysis_and_campaigns_share_a_folder(campaign_file, tmp_path, capsys):
    out = tmp_path / "out"
    first = campaign_file('"channel.slope" = [28.0]', name="a")
    run_campaign(Campaign.from_toml(first), out, workers=1, log=lambda m: None)
    job = out / "jobs" / Campaign.from_toml(first).scenes()[0].id
    run_record = (job / "run" / "run.json").read_text()
    key = job_state(job)["analysis_key"]
    # the same scene, other analysis options: the job is run again, its LAMMPS run is not
    first.write_text(first.read_text().replace("blocks = 2", "blocks = 3"))
    again = run_campaign(Campaign.from_toml(first), out, workers=1, log=lambda m: None)
    state = job_state(job)
    assert again.done == [job.name] and state["run_reused"] and state["analysis_key"] != key
    assert state["analysis_options"] == {"blocks": 3}
    assert (job / "run" / "run.json").read_text() == run_record
    # unchanged: skipped
    assert run_campaign(Campaign.from_toml(first), out, workers=1, log=lambda m: None).skipped == [job.name]
    # a second campaign file into the same folder: both campaigns' jobs in results.csv
    second = tmp_path / "b.toml"
    second.write_text(first.read_text().replace('name = "a"', 'name = "b"').replace("28.0", "30.0"))
    run_campaign(Campaign.from_toml(second), out, workers=1, log=lambda m: None)
    table = read_results(out)
    assert sorted(table["campaign"]) == ["a", "b"] and (table["status"] == "done").all()
    capsys.readouterr()
    assert main(["campaign", "status", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "2 jobs of campaign(s) a, b: 2 done, 0 failed, 0 running, 0 pending" in printed
    assert "time left ~0 s" in printed


def test_a_job_claimed_by_a_live_driver_is_not_run_and_a_stale_claim_is_taken(tmp_path):
    job = tmp_path / "job"
    job.mkdir()
    other = subprocess.Popen(["sleep", "60"])
    try:
        (job / "claim.json").write_text(json.dumps({"host": os.uname().nodename, "pid": other.pid,
                                                    "start": time.time(), "heartbeat": time.time()}))
        state = run_job(str(job))
        assert state["status"] == "claimed" and str(other.pid) in state["reason"]
        assert _attempts(job) == 0 and not (job / "job.json").exists()
    finally:
        other.kill()
        other.wait()
    held = claim(job)                       # its process is gone: stale, taken over
    assert held is not None and held["pid"] == os.getpid()
    assert claim(job) is None or read_claim(job)["pid"] == os.getpid()
    release(job)
    assert not (job / "claim.json").exists()


def test_max_wall_time_fails_the_job_and_the_exit_status_says_so(campaign_file, tmp_path, capsys):
    path = campaign_file('"channel.slope" = [28.0]')
    path.write_text(path.read_text() + "\n[run]\nmax_wall_time = 1.5\n")
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["campaign", "run", str(path), "--out", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert "1 job(s) failed" in err and "exceeded run.max_wall_time = 1.5 s" in err
    job = out / "jobs" / Campaign.from_toml(path).scenes()[0].id
    assert job_state(job)["status"] == "failed"
    assert main(["campaign", "status", str(out)]) == 0
    assert "exceeded run.max_wall_time" in capsys.readouterr().out


def test_a_killed_driver_starts_no_more_jobs(campaign_file, tmp_path):
    # `granflow campaign run` in its own process, one worker, three jobs; the driver is killed
    # while the first job runs. Its pool's worker outlives it and holds the next job already
    # queued: that job must not start (the in-flight one may finish: it is not lost).
    import sys
    path = campaign_file('"channel.slope" = [27.0, 29.0, 31.0]')
    out = tmp_path / "out"
    jobs = [out / "jobs" / s.id for s in Campaign.from_toml(path).scenes()]
    driver = subprocess.Popen([sys.executable, "-m", "workflows.cli", "campaign", "run", str(path),
                               "--out", str(out), "--workers", "1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait(lambda: (read_claim(jobs[0]) or {}).get("worker_pid"), what="the first job running")
        driver.kill()
        driver.wait()
        _wait(lambda: job_state(jobs[0])["status"] != "pending" or not (jobs[0] / "claim.json").exists(),
              what="the first job over")
        time.sleep(3.0)                       # time for a surviving pool worker to take a queued job
        assert _attempts(jobs[1]) == 0 and _attempts(jobs[2]) == 0
    finally:
        if driver.poll() is None:
            driver.kill()
    # and the campaign resumes from where it stopped
    assert main(["campaign", "run", str(path), "--out", str(out), "--workers", "1"]) == 0
    assert all(job_state(j)["status"] == "done" for j in jobs)


def _stopped_then_resumed(path, stop):
    """Run the one-job campaign at ``path`` in a thread, call ``stop(job)`` while its job runs:
    the job must end pending (no job.json, not failed) and the next run must finish it."""
    out = path.parent / "out"
    job = out / "jobs" / Campaign.from_toml(path).scenes()[0].id
    box = {}
    thread = threading.Thread(target=lambda: box.update(run=run_campaign(Campaign.from_toml(path), out, workers=1,
                                                                         log=lambda m: None)))
    thread.start()
    try:
        stop(job)
    finally:
        thread.join(timeout=900)
    assert box["run"].failed == {} and box["run"].elsewhere == [job.name]
    assert job_state(job)["status"] == "pending" and not (job / "job.json").exists()
    run = run_campaign(Campaign.from_toml(path), out, workers=1, log=lambda m: None)
    assert run.done == [job.name] and job_state(job)["status"] == "done"
    return job


def test_a_job_stopped_with_sigterm_stays_pending_and_resumes(campaign_file):
    # kill -TERM on a job's process is an operator's stop, not a failure (SIGKILL is one:
    # test_killed_job_process_fails_alone...): the job stays pending and the next run finishes it.
    def stop(job):
        _wait(lambda: (read_claim(job) or {}).get("worker_pid"), what="the job running")
        time.sleep(1.0)
        os.kill(read_claim(job)["worker_pid"], signal.SIGTERM)

    _stopped_then_resumed(campaign_file('"channel.slope" = [28.0]'), stop)


def test_a_two_rank_job_whose_ranks_get_sigterm_stays_pending_and_resumes(tmp_path):
    # kill -TERM on the MPI ranks themselves (pkill, a batch system's limit) reaches the job only
    # as mpiexec's exit: it is an operator's stop all the same (it used to fail the job with
    # "LammpsError: mpiexec exited 15")
    from tests.workflows.conftest import TINY

    path = tmp_path / "c.toml"
    path.write_text(f'[campaign]\nname = "t"\nbase = "{TINY}"\nmode = "grid"\nranks = 2\n\n[base]\n'
                    "run = { settle_time = 0.1, tilt_time = 0.01, flow_time = 0.2, sample_time = 0.02, "
                    "check_interval = 0.005, steady_window = 0.025, sample_unsteady = true, restart_interval = 0.01 }\n"
                    '\n[sweep]\n"channel.slope" = [28.0]\n\n[analysis]\nblocks = 2\n')

    def stop(job):
        # (two MPI ranks spin while they wait for each other: on a machine whose cores are taken by
        # other LAMMPS jobs the tiny chute took over 180 s to write its first restart)
        _wait(lambda: (job / "run" / "restart" / "state.json").exists(), timeout=600.0,
              what="the job's first restart")
        ranks = subprocess.run(["pgrep", "-f", f"^[^ ]*python[^ ]* -m dem.simulation.run {job}"], capture_output=True,
                               text=True).stdout.split()
        assert len(ranks) == 2, ranks
        for pid in ranks:
            os.kill(int(pid), signal.SIGTERM)

    job = _stopped_then_resumed(path, stop)
    assert any("resumed from" in w for w in json.loads((job / "run" / "run.json").read_text())["warnings"])


def test_a_job_given_a_longer_flow_time_continues_the_job_that_ran_out_of_it(campaign_file, tmp_path):
    """The campaign file raises a job's flow time after its run ended without a steady verdict:
    the new job (another scene id) goes on from the old job's newest restart instead of settling
    again (dem.simulation.continuation), and says so in job.json and run.json."""
    out = tmp_path / "out"
    sweep = '"run.flow_time" = [{}]\n"run.sample_unsteady" = [false]\n"run.restart_interval" = [0.01]'
    first = campaign_file(sweep.format(0.03), name="a")
    run_campaign(Campaign.from_toml(first), out, workers=1, log=lambda m: None)
    old = out / "jobs" / Campaign.from_toml(first).scenes()[0].id
    assert job_state(old)["status"] == "failed"            # its flow time ran out: nothing sampled
    old_run = json.loads((old / "run" / "run.json").read_text())
    first.write_text(first.read_text().replace("[0.03]", "[0.06]"))
    run_campaign(Campaign.from_toml(first), out, workers=1, log=lambda m: None)
    new = out / "jobs" / Campaign.from_toml(first).scenes()[0].id
    assert new != old
    state = job_state(new)
    assert state["continued_from"]["scene_id"] == old.name
    assert state["continued_from"]["extends"] == "run.flow_time 0.03 -> 0.06 s"
    new_run = json.loads((new / "run" / "run.json").read_text())
    assert new_run["phases"]["settle"] == old_run["phases"]["settle"]        # not settled again
    assert any(f"continues scene {old.name}'s run" in w for w in new_run["warnings"])
    assert new_run["simulated_time"] > old_run["simulated_time"]


def test_a_driver_that_exited_and_waits_to_be_reaped_is_not_alive():
    # a zombie still answers signal 0: a killed driver whose parent had not reaped it yet let its
    # pool's worker start the next queued job (seen 2026-12-22 with a driver started by nohup)
    import socket
    import sys

    from workflows.jobs import driver_alive

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        _wait(lambda: open(f"/proc/{child.pid}/stat").read().rsplit(")", 1)[1].split()[0] == "Z",
              timeout=30.0, what="the child to exit")
        os.kill(child.pid, 0)                              # signal 0 reaches it ...
        assert not driver_alive((socket.gethostname(), child.pid))   # ... but it is not running
    finally:
        child.wait()
    assert driver_alive((socket.gethostname(), os.getpid()))
    assert not driver_alive((socket.gethostname(), child.pid))       # reaped: gone
