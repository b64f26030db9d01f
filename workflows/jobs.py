"""A job's state and its supervisor: ``run_job`` runs in an executor's worker.

The supervisor claims the job (workflows.job_lock), starts ``python -m workflows.job_worker``
for the work itself, refreshes the claim while it runs, kills it when it exceeds the
campaign's ``run.max_wall_time``, and turns a process that died (signal or exit code) into a
failed job.json with that reason. So one job's crash never breaks the executor's pool.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from dem.simulation.lammps_session import STOP_SIGNALS
from granflow_io import write_text
from workflows.job_lock import HEARTBEAT, claim, heartbeat, is_stale, read_claim, release

ROOT = Path(__file__).resolve().parents[1]
# Signals with which people stop a job (STOP_SIGNALS, on the job's process or its ranks): it stays
# pending. SIGKILL (the out-of-memory killer, a hung job) and crashes (SIGSEGV, ...) fail it.


def analysis_key(options: dict, verdicts_done: tuple[str, ...] = ()) -> str:
    """The identity of a job's analysis: changed options mean a new analysis (not a new run).
    The run verdicts a campaign takes as results (``Campaign.verdicts_done``) are part of it, so
    jobs judged under other ones are judged again (from their run.json, not run again)."""
    ident = {"options": options, "verdicts_done": sorted(verdicts_done)} if verdicts_done else options
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]


def code_version() -> dict:
    """The commit of the code that runs a job (and whether its tree had uncommitted changes):
    recorded in job.json, so shipped data name the code that made them."""
    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  check=True, timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None
    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit or "unknown", "dirty": bool(status) if status is not None else None}


def job_state(job_dir: Path) -> dict:
    """{"status": "done" | "failed" | "pending", ...} from the job's files only."""
    marker = Path(job_dir) / "job.json"
    if not marker.exists():
        return {"status": "pending"}
    try:
        return json.loads(marker.read_text())
    except ValueError:
        return {"status": "pending"}


def continued_job(job_dir: Path, scene):
    """(folder, Scene) of the sibling job (OUT/jobs/*) whose run this job's scene continues
    (``dem.simulation.continuation``: the same scene with a longer flow time), with a restart to
    resume; the one furthest on when several; None when there is none. Only jobs nobody runs
    (finished, or stopped: no live claim): a running one rewrites its restart while it would be
    copied."""
    from dem.simulation.continuation import RESUMABLE, continuable
    from dem.simulation.scene import Scene, SceneError

    job_dir = Path(job_dir)
    best = None
    for other in sorted(job_dir.parent.iterdir()):
        state_path = other / "run" / "restart" / "state.json"
        if other == job_dir or not state_path.exists():
            continue
        held = read_claim(other)
        if not (other / "job.json").exists() and held is not None and not is_stale(held):
            continue
        try:
            old = Scene.from_toml(other / "scene.toml")
            state = json.loads(state_path.read_text())
        except (OSError, ValueError, SceneError):
            continue
        if continuable(old, scene) is None or state.get("next") not in RESUMABLE:
            continue
        if best is None or state.get("step", 0) > best[2]:
            best = (other, old, state.get("step", 0))
    return None if best is None else best[:2]


def driver_alive(driver: tuple[str, int] | None) -> bool:
    """Whether the campaign driver (host, pid) that submitted a job still runs. A local pool's
    workers outlive a killed driver and would go on starting the jobs queued to them; a driver
    on another host (a dask cluster) cannot be checked from here and counts as alive."""
    if driver is None or driver[0] != socket.gethostname():
        return True
    try:
        os.kill(int(driver[1]), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a killed driver stays a zombie until its parent reaps it (a driver started with nohup from a
    # shell that has gone is reaped by init, which may take its time): signal 0 still reaches it
    return not _zombie(int(driver[1]))


def _zombie(pid: int) -> bool:
    """Linux: whether process pid has exited and waits to be reaped (state Z in /proc)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[-1].split()[:1] == ["Z"]


def run_job(job_dir: str, ranks: int = 1, analysis: dict | None = None, max_wall_time: float | None = None,
            driver: tuple[str, int] | None = None, verdicts_done: tuple[str, ...] = ()) -> dict:
    """Run one job to its products (in a worker process). Never raises for a failing job: the
    failure is recorded in job.json and returned. A job another driver holds is left alone
    (``{"status": "claimed"}``); so is a job whose driver (host, pid) is gone by the time a
    worker takes it (``{"status": "pending"}``: stopping the driver stops the campaign)."""
    job = Path(job_dir).resolve()
    analysis = dict(analysis or {})
    key = analysis_key(analysis, verdicts_done)
    if not driver_alive(driver):
        return {"status": "pending", "job": job.name,
                "reason": f"not started: its driver (pid {driver[1]}) has stopped"}
    if claim(job) is None:
        held = read_claim(job) or {}
        return {"status": "claimed", "job": job.name,
                "reason": f"claimed by {held.get('host')} pid {held.get('pid')} (another driver)"}
    try:
        state = job_state(job)
        if state["status"] in ("done", "failed") and state.get("analysis_key") == key:
            return state                                   # finished by another driver meanwhile
        t0 = time.time()
        with (job / "attempts.jsonl").open("a") as fh:     # the audit trail of "no job run twice"
            fh.write(json.dumps({"start": t0, "pid": os.getpid(), "host": socket.gethostname(),
                                 "code": code_version()}) + "\n")
        argv = [sys.executable, "-m", "workflows.job_worker", str(job), "--ranks", str(ranks),
                "--analysis", json.dumps(analysis), "--analysis-key", key, "--parent", str(os.getpid()),
                "--verdicts-done", ",".join(verdicts_done)]
        with (job / "worker.log").open("a") as log:
            # its own session and process group: a timeout kills the job's mpiexec and ranks with it
            # (a killed supervisor takes the child with it through PR_SET_PDEATHSIG, job_worker)
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)
            heartbeat(job, worker_pid=proc.pid)
            timed_out = False
            while True:
                try:
                    proc.wait(timeout=HEARTBEAT if max_wall_time is None else
                              max(0.05, min(HEARTBEAT, t0 + max_wall_time - time.time())))
                    break
                except subprocess.TimeoutExpired:
                    if max_wall_time is not None and time.time() - t0 >= max_wall_time:
                        timed_out = True
                        _kill_group(proc)
                        proc.wait()
                        break
                    heartbeat(job, worker_pid=proc.pid)
        state = job_state(job)
        rc = proc.returncode
        if not timed_out and rc is not None and -rc in STOP_SIGNALS and state["status"] == "pending":
            # stopped by its operator (kill, Ctrl-C): not a failure; the next run resumes it
            # from its restart files
            return {"status": "pending", "job": job.name,
                    "reason": f"stopped by signal {signal.Signals(-rc).name}: resumes on the next run"}
        if timed_out or rc != 0 or state.get("analysis_key") != key:
            if timed_out:
                reason = f"exceeded run.max_wall_time = {max_wall_time:g} s (killed after {time.time() - t0:.0f} s)"
            elif rc is not None and rc < 0:
                reason = f"job process killed by signal {signal.Signals(-rc).name}"
            else:
                reason = f"job process exited with code {rc} before writing job.json (log: worker.log)"
            state = {"status": "failed", "reason": reason, "job": job.name, "wall_time": time.time() - t0,
                     "finished": time.time(), "analysis_key": key, "analysis_options": analysis}
            write_text(job / "job.json", json.dumps(state, indent=1, sort_keys=True))
        return state
    finally:
        release(job)


def _kill_group(proc) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
