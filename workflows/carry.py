"""Carry a campaign folder to another machine: its finished jobs from the shipped data folder,
its unfinished ones from a checkpoint of their newest restart.

A campaign of many hours outlives the machine it started on, and a session's machine may keep
nothing but the repository. ``ship`` already keeps the finished jobs' products; a checkpoint
keeps, per unfinished job that has a restart, its ``scene.toml``, ``run/restart/state.json``
and the one restart file that state names (not the particle files, not the older restarts):

    granflow campaign checkpoint runs/reference-width --to checkpoints/reference-width.tar.gz
    granflow campaign restore runs/reference-width --shipped data/reference-width \
        --checkpoint checkpoints/reference-width.tar.gz
    granflow campaign run campaigns/reference-width.toml --out runs/reference-width

``restore`` lays the shipped jobs out as ``campaign run`` writes them (``ship.PRODUCTS`` read
backwards), so the run skips them, and unpacks the checkpoint, so the run resumes those jobs
from their restart (``dem.simulation.run`` reads the restart beside its state.json, not the
absolute path the old machine recorded). Nothing in a folder that already holds a job's files is
overwritten; both write through temporary names.
"""
from __future__ import annotations

import json
import shutil
import tarfile
from pathlib import Path, PurePosixPath

from granflow_io import atomic_path
from workflows.campaign_status import run_progress
from workflows.jobs import job_state
from workflows.ship import PRODUCTS


def _restart_files(job: Path) -> list[Path] | None:
    """state.json and the restart it names, or None if the job has no usable restart."""
    state_path = job / "run" / "restart" / "state.json"
    if not state_path.exists():
        return None
    state = json.loads(state_path.read_text())
    restart = state_path.parent / Path(state["file"]).name
    return [state_path, restart] if restart.exists() else None


def checkpoint(campaign_dir, dest) -> dict:
    """Write ``dest`` (.tar.gz) with every unfinished job's scene and newest restart; returns
    {"jobs": {id: {"next_phase", "simulated_s"} of its restart}, "bytes": size}."""
    src = Path(campaign_dir)
    if not (src / "jobs").is_dir():
        raise ValueError(f"campaign_dir = {str(src)!r} is not allowed: it has no jobs/ folder "
                         "(a folder written by `granflow campaign run`)")
    jobs = {}
    members = []
    for job in sorted(p for p in (src / "jobs").iterdir() if p.is_dir()):
        if job_state(job)["status"] == "done":
            continue
        files = _restart_files(job)
        if files is None:
            continue
        progress = run_progress(job) or {}
        jobs[job.name] = {"next_phase": progress.get("phase"), "simulated_s": progress.get("simulated_s")}
        members += [job / "scene.toml", *files]
    if not jobs:
        raise ValueError(f"campaign_dir = {str(src)!r} has no unfinished job with a restart to checkpoint")
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(dest) as tmp:
        with tarfile.open(tmp, "w:gz", compresslevel=1) as tar:
            for path in members:
                tar.add(path, arcname=str(path.relative_to(src)))
    return {"jobs": jobs, "bytes": dest.stat().st_size}


def _safe_member(name: str) -> bool:
    parts = PurePosixPath(name).parts
    return len(parts) >= 3 and parts[0] == "jobs" and ".." not in parts and not name.startswith("/")


def restore(campaign_dir, *, shipped=None, checkpoint_file=None) -> dict:
    """Lay out ``shipped`` (a ``ship`` folder) and unpack ``checkpoint_file`` into ``campaign_dir``;
    returns {"shipped": [...], "resumable": [...], "kept": [...]} (kept: jobs already there)."""
    out = Path(campaign_dir)
    if shipped is None and checkpoint_file is None:
        raise ValueError("restore needs --shipped, --checkpoint or both")
    done, resumable, kept = [], [], []
    if shipped is not None:
        shipped = Path(shipped)
        if not (shipped / "jobs").is_dir():
            raise ValueError(f"shipped = {str(shipped)!r} is not allowed: it has no jobs/ folder "
                             "(a folder written by `granflow campaign ship`)")
        for job in sorted(p for p in (shipped / "jobs").iterdir() if p.is_dir()):
            target = out / "jobs" / job.name
            if (target / "job.json").exists():
                kept.append(job.name)
                continue
            # job.json last: until it is there the job counts as pending
            for rel, name in sorted(PRODUCTS, key=lambda pr: pr[0] == "job.json"):
                if (job / name).exists():
                    (target / rel).parent.mkdir(parents=True, exist_ok=True)
                    with atomic_path(target / rel) as tmp:
                        shutil.copyfile(job / name, tmp)
            done.append(job.name)
    if checkpoint_file is not None:
        with tarfile.open(checkpoint_file, "r:gz") as tar:
            names = tar.getnames()
            bad = [n for n in names if not _safe_member(n)]
            if bad:
                raise ValueError(f"checkpoint = {str(checkpoint_file)!r} is not allowed: member {bad[0]!r} "
                                 "lies outside jobs/<id>/")
            for jid in sorted({PurePosixPath(n).parts[1] for n in names}):
                target = out / "jobs" / jid
                if job_state(target)["status"] == "done" or (target / "run" / "restart" / "state.json").exists():
                    kept.append(jid)
                    continue
                # state.json last, so a half-unpacked job has no restart to resume from
                mine = sorted((m for m in tar.getmembers() if PurePosixPath(m.name).parts[1] == jid),
                              key=lambda m: m.name.endswith("state.json"))
                for m in mine:
                    path = out / m.name
                    path.parent.mkdir(parents=True, exist_ok=True)
                    with atomic_path(path) as tmp:
                        with tar.extractfile(m) as f, open(tmp, "wb") as g:
                            shutil.copyfileobj(f, g)
                resumable.append(jid)
    return {"shipped": done, "resumable": resumable, "kept": kept}
