"""``granflow campaign status DIR``: what a campaign folder's files say, without running anything."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from workflows.job_lock import is_stale, read_claim
from workflows.jobs import job_state
from workflows.results import campaign_membership


def campaign_status(folder: Path, workers: int = 1) -> dict:
    folder = Path(folder)
    if not (folder / "jobs").is_dir():
        raise FileNotFoundError(f"{folder}: not a campaign folder (no jobs/; run `granflow campaign run`)")
    members = campaign_membership(folder)
    jobs = sorted(p for p in (folder / "jobs").iterdir() if p.is_dir())
    out = {"folder": str(folder), "jobs": len(jobs), "done": [], "failed": {}, "running": {}, "pending": [],
           "stale_claims": [], "wall_times": [], "campaigns": sorted({c for v in members.values() for c in v})}
    now = time.time()
    for job in jobs:
        state = job_state(job)
        claim = read_claim(job)
        if state["status"] == "done":
            out["done"].append(job.name)
        elif state["status"] == "failed":
            out["failed"][job.name] = state.get("reason", "")
        elif claim is not None and not is_stale(claim):
            out["running"][job.name] = {"host": claim.get("host"), "pid": claim.get("pid"),
                                        "for_s": now - float(claim.get("start", now)),
                                        "progress": run_progress(job, now)}
        else:
            out["pending"].append(job.name)
            if claim is not None:
                out["stale_claims"].append(job.name)
        if state.get("wall_time"):
            out["wall_times"].append(float(state["wall_time"]))
    used = sum(out["wall_times"])
    left = None
    if out["wall_times"]:
        mean = used / len(out["wall_times"])
        remaining = len(out["pending"]) + len(out["running"])
        left = math.ceil(remaining / max(workers, 1)) * mean if remaining else 0.0
    out["time_used_s"], out["time_left_s"] = used, left
    return out


def run_progress(job: Path, now: float | None = None) -> dict | None:
    """Where a running job's LAMMPS run stands, from the state.json its newest restart wrote: the
    phase it resumes at, the simulated time reached (the steady test's last check in the flow,
    else the finished phases), the flow's mean velocity, and the restart's age. None before the
    first restart. A long job shows progress without touching LAMMPS."""
    path = Path(job) / "run" / "restart" / "state.json"
    try:
        state = json.loads(path.read_text())
        age = (time.time() if now is None else now) - path.stat().st_mtime
    except (OSError, ValueError):
        return None
    out = {"phase": state.get("next"), "restart_age_s": age,
           "simulated_s": sum(float(p.get("time", 0.0)) for p in (state.get("phases") or {}).values())}
    monitor = (state.get("flow") or {}).get("monitor") or {}
    if monitor.get("times"):
        out["simulated_s"] = float(monitor["times"][-1])
        velocity = (monitor.get("series") or {}).get("velocity") or []
        if velocity:
            out["mean_velocity_m_s"] = float(velocity[-1])
    return out


def status_lines(st: dict) -> list[str]:
    lines = [f"{st['folder']}: {st['jobs']} jobs" + (f" of campaign(s) {', '.join(st['campaigns'])}"
                                                      if st["campaigns"] else "")
             + f": {len(st['done'])} done, {len(st['failed'])} failed, {len(st['running'])} running, "
             f"{len(st['pending'])} pending"]
    for job, reason in st["failed"].items():
        lines.append(f"  failed  {job}: {reason}")
    for job, c in st["running"].items():
        at = c.get("progress")
        where = "" if at is None else (
            f"; {at['simulated_s']:.2f} s simulated at its newest restart ({at['restart_age_s']:.0f} s ago, "
            f"resumes at {at['phase']})"
            + (f", mean velocity {at['mean_velocity_m_s']:.3g} m/s" if "mean_velocity_m_s" in at else ""))
        lines.append(f"  running {job}: {c['host']} pid {c['pid']}, for {c['for_s']:.0f} s{where}")
    if st["stale_claims"]:
        lines.append(f"  stale claims (their driver is gone; the next run takes them): {', '.join(st['stale_claims'])}")
    left = "n/a (no job finished yet)" if st["time_left_s"] is None else f"~{st['time_left_s']:.0f} s"
    lines.append(f"time used {st['time_used_s']:.0f} s (sum of job wall times); time left {left}")
    return lines
