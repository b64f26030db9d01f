"""Campaigns: a base scene and sweeps, expanded into scenes, run as resumable jobs.

A campaign is data (TOML)::

    [campaign]
    name  = "slopes"
    base  = "../scenes/scaled-small.toml"   # a scene file, relative to this file (optional)
    mode  = "grid"                          # grid: every combination; zip: the i-th values together
    ranks = 1                               # MPI ranks per job (LAMMPS domain decomposition)
    verdicts_done = ["arrested"]            # optional: run verdicts that are the job's result
    search = "channel.slope"                # optional (grid): bisect this field for the verdict's
                                            # threshold instead of running every value

    [base]                                  # optional overrides of the base scene (scene layout)
    run = { flow_time = 2.0 }

    [sweep]                                 # scene fields (section.field) -> values
    "channel.slope" = [23.0, 25.0, 27.0]

    [analysis]                              # optional: options of `granflow dem analyze`
    blocks = 10
    velocity_threshold = 1e-3

Layout on disk (signac-like: a job is its parameters, the folder is the provenance)::

    OUT/campaign.json           the expanded campaign (job ids, sweep values)
    OUT/jobs/<scene id>/scene.toml
    OUT/jobs/<scene id>/run/    run.json, particles.h5, log.lammps, restart/
    OUT/jobs/<scene id>/analysis/   fields.h5, coefficients.json, PNGs
    OUT/jobs/<scene id>/job.json    written last: status "done" or "failed" (+ reason)
    OUT/results.csv, results.h5     one row per job, every coefficient and its stderr

A job's state is read from its files only: ``job.json`` (written to a temporary
name and renamed) says done or failed; without it the job is pending, even if a
killed attempt left a run folder behind (a killed run resumes from its restart
files). Jobs go to any ``concurrent.futures.Executor``: a local process pool by
default, ``dask.distributed`` or ``mpi4py.futures`` on a cluster.
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import itertools
import json
import math
import os
import socket
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from dem.simulation.scene import _SECTIONS, Scene, SceneError
from granflow_io import write_text
from workflows import bracket_search
from workflows.executors import EXECUTORS, is_pool_broken, make_executor
from workflows.jobs import analysis_key, job_state, run_job
from workflows.results import CAMPAIGNS, flatten, read_results, results_table, write_results

__all__ = ["Campaign", "CampaignError", "CampaignRun", "EXECUTORS", "job_state", "make_executor", "prepare",
           "read_results", "results_table", "run_campaign", "run_job", "scene_fields", "write_results"]

FORMAT = "granflow.campaign/1"
MODES = ("grid", "zip")
# run verdicts a campaign may take as a job's result (the others are failures to measure)
VERDICTS_DONE = ("arrested", "accelerating", "decelerating", "not_steady")
RUN_OPTIONS = {"max_wall_time": float}          # [run] of a campaign file: per-job limits
ANALYSIS_OPTIONS = {"blocks": int, "velocity_threshold": float, "surface_fraction": float,
                    "plateau_tolerance": float, "bin_width": float, "c_star": float}


class CampaignError(ValueError):
    """A campaign file that cannot be expanded; the message names the key and what is allowed."""


def scene_fields() -> list[str]:
    """Every sweepable scene field as ``section.field`` (and ``name``)."""
    out = ["name"]
    for section, klass in _SECTIONS.items():
        out += [f"{section}.{f.name}" for f in dataclasses.fields(klass)]
    return out


def _set(tree: dict, dotted: str, value: Any) -> None:
    *parents, leaf = dotted.split(".")
    for p in parents:
        tree = tree.setdefault(p, {})
    tree[leaf] = value


def _merge(base: dict, over: dict) -> dict:
    out = json.loads(json.dumps(base))
    for k, v in flatten(over).items():
        _set(out, k, v)
    return out


@dataclass(frozen=True)
class Campaign:
    """A base scene (as a dict) and sweeps over its fields; ``scenes()`` expands it."""

    name: str
    base: dict
    sweep: dict                     # "section.field" -> tuple of values
    mode: str = "grid"
    ranks: int = 1
    analysis: dict = field(default_factory=dict)
    max_wall_time: float | None = None   # s per job ([run] max_wall_time); None: no limit
    # run verdicts besides "steady" that finish a job as done: the verdict is the measurement (a
    # slope scan's arrested layers) and there is no flow to sample or analyse
    verdicts_done: tuple[str, ...] = ()
    # a swept field to bisect for the verdict's threshold (workflows.bracket_search); None: run all
    search: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise CampaignError(f"campaign.name = {self.name!r} is not allowed: expected a non-empty string")
        if self.mode not in MODES:
            raise CampaignError(f"campaign.mode = {self.mode!r} is not a valid option. Please choose one of "
                                + ", ".join(MODES))
        if not isinstance(self.ranks, int) or self.ranks < 1:
            raise CampaignError(f"campaign.ranks = {self.ranks!r} is not allowed: expected a positive integer")
        if not self.sweep:
            raise CampaignError("[sweep] is empty: give at least one scene field with a list of values, "
                                'e.g. "channel.slope" = [23.0, 25.0]')
        valid = scene_fields()
        for key, values in self.sweep.items():
            if key not in valid:
                raise CampaignError(f"sweep key {key!r} is not a scene field: expected one of " + ", ".join(valid))
            if not isinstance(values, (list, tuple)):
                raise CampaignError(f"sweep {key!r} = {values!r} is not allowed: expected a list of values")
            if len(values) == 0:
                raise CampaignError(f"sweep {key!r} is empty: give at least one value")
        if self.mode == "zip" and len({len(v) for v in self.sweep.values()}) > 1:
            lengths = ", ".join(f"{k}: {len(v)}" for k, v in self.sweep.items())
            raise CampaignError(f"campaign.mode = 'zip' needs sweeps of equal length, got {lengths}")
        for key, value in self.analysis.items():
            if key not in ANALYSIS_OPTIONS:
                raise CampaignError(f"analysis.{key} is not a valid option. Please choose one of "
                                    + ", ".join(ANALYSIS_OPTIONS))
        bad = [v for v in self.verdicts_done if v not in VERDICTS_DONE]
        if not isinstance(self.verdicts_done, tuple) or bad:
            raise CampaignError(f"campaign.verdicts_done = {list(self.verdicts_done)!r} is not allowed: expected a "
                                "list of run verdicts among " + ", ".join(VERDICTS_DONE))
        if self.max_wall_time is not None and (isinstance(self.max_wall_time, bool) or not
                                               isinstance(self.max_wall_time, (int, float)) or
                                               not self.max_wall_time > 0):
            raise CampaignError(f"run.max_wall_time = {self.max_wall_time!r} is not allowed: expected a positive "
                                "number of seconds")
        if self.search is not None:
            if self.search not in self.sweep or self.mode != "grid":
                raise CampaignError(f"campaign.search = {self.search!r} is not allowed: expected a field of [sweep] "
                                    "(" + ", ".join(self.sweep) + ") in a grid campaign")
            values = self.sweep[self.search]
            if len(values) < 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                raise CampaignError(f"campaign.search = {self.search!r} is not allowed: its sweep needs at least two "
                                    f"numbers, got {list(values)!r}")
            if not set(self.verdicts_done) & {"arrested"}:
                raise CampaignError(f"campaign.search = {self.search!r} needs 'arrested' in campaign.verdicts_done "
                                    "(an arrested run is the search's result below the threshold)")
        Scene.from_dict(self.base)  # the base alone must be a valid scene

    # -- construction ------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> "Campaign":
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise CampaignError(f"{path}: not valid TOML ({exc})") from None
        unknown = set(data) - {"campaign", "base", "sweep", "analysis", "run"}
        if unknown:
            raise CampaignError(f"unknown table(s) {sorted(unknown)} in {path}: expected campaign, base, sweep, "
                                "analysis, run")
        run_opts = dict(data.get("run", {}))
        bad = set(run_opts) - set(RUN_OPTIONS)
        if bad:
            raise CampaignError(f"run.{sorted(bad)[0]} is not a valid option. Please choose one of "
                                + ", ".join(RUN_OPTIONS))
        head = dict(data.get("campaign", {}))
        base: dict = {}
        if "base" in head:
            base_path = (path.parent / head.pop("base")).resolve()
            if not base_path.exists():
                raise CampaignError(f"campaign.base = {str(base_path)!r}: no such scene file")
            base = Scene.from_toml(base_path).to_dict()
        base = _merge(base, data.get("base", {}))
        extra = set(head) - {"name", "mode", "ranks", "verdicts_done", "search"}
        if extra:
            raise CampaignError(f"unknown key(s) {sorted(extra)} in [campaign]: expected name, base, mode, ranks, "
                                "verdicts_done, search")
        done = head.get("verdicts_done", [])
        sweep = {k: tuple(v) if isinstance(v, list) else v for k, v in flatten(data.get("sweep", {})).items()}
        return cls(name=head.get("name", path.stem), base=base, sweep=sweep, mode=head.get("mode", "grid"),
                   ranks=head.get("ranks", 1), analysis=dict(data.get("analysis", {})),
                   verdicts_done=tuple(done) if isinstance(done, list) else done,
                   max_wall_time=run_opts.get("max_wall_time"), search=head.get("search"))

    def points(self) -> list[dict]:
        """The sweep's state points: one {field: value} per job."""
        keys = list(self.sweep)
        if self.mode == "zip":
            combos = zip(*(self.sweep[k] for k in keys))
        else:
            combos = itertools.product(*(self.sweep[k] for k in keys))
        return [dict(zip(keys, c)) for c in combos]

    def scenes(self) -> list[Scene]:
        """Every job's Scene (validated: a bad value raises SceneError naming the field)."""
        out, seen = [], set()
        for point in self.points():
            data = json.loads(json.dumps(self.base))
            for k, v in point.items():
                _set(data, k, v)
            try:
                scene = Scene.from_dict(data)
            except SceneError as exc:
                raise SceneError(f"sweep point {point}: {exc}") from None
            if scene.id not in seen:
                seen.add(scene.id)
                out.append(scene)
        return out


# --------------------------------------------------------------------------- running

@dataclass
class CampaignRun:
    """What ``run_campaign`` did: job ids by final status, counts, wall time."""

    out: Path
    jobs: list
    done: list
    failed: dict          # job id -> reason
    skipped: list         # already finished before this call
    wall_time: float
    results: Path | None = None
    elsewhere: list = field(default_factory=list)   # claimed by another driver, or stopped, while this one ran


def prepare(campaign: Campaign, out: Path) -> list[Path]:
    """Create the job folders (scene.toml in each), OUT/campaigns/<name>.json and campaign.json
    (the campaign run last); returns the job folders. Several campaign files may share OUT."""
    out = Path(out)
    (out / "jobs").mkdir(parents=True, exist_ok=True)
    scenes = campaign.scenes()
    dirs = []
    for scene in scenes:
        job = out / "jobs" / scene.id
        job.mkdir(exist_ok=True)
        if not (job / "scene.toml").exists():
            write_text(job / "scene.toml", scene.to_toml())
        dirs.append(job)
    points = {s.id: p for s, p in zip(scenes, campaign.points())} if len(scenes) == len(campaign.points()) else {}
    meta = {"format": FORMAT, "name": campaign.name, "mode": campaign.mode, "ranks": campaign.ranks,
            "sweep": {k: list(v) for k, v in campaign.sweep.items()}, "analysis": campaign.analysis,
            "analysis_key": analysis_key(campaign.analysis, campaign.verdicts_done),
            "verdicts_done": list(campaign.verdicts_done), "max_wall_time": campaign.max_wall_time,
            "search": campaign.search,
            "jobs": [s.id for s in scenes], "points": points}
    (out / CAMPAIGNS).mkdir(exist_ok=True)
    write_text(out / CAMPAIGNS / f"{_file_name(campaign.name)}.json", json.dumps(meta, indent=1))
    write_text(out / "campaign.json", json.dumps(meta, indent=1))
    return dirs


def _file_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name.strip())


def _select(dirs, key: str, retry_failed: bool):
    """(to run, finished) job folders: done with the same analysis options, or failed unless retried."""
    todo, skipped = [], []
    for job in dirs:
        state = job_state(job)
        st = state["status"]
        same = state.get("analysis_key", key) == key      # job.json of older versions: no key, taken as same
        if (st == "done" and same) or (st == "failed" and not retry_failed and same):
            skipped.append(job.name)
        else:
            if st == "failed":
                (job / "job.json").unlink()
            todo.append(job)                               # done with other options: the analysis again
    return todo, skipped


def run_campaign(campaign: Campaign, out: Path, *, workers: int = 2, executor: str = "local",
                 address: str | None = None, retry_failed: bool = False,
                 log: Callable[[str], None] | None = None, report_every: float = 30.0) -> CampaignRun:
    """Run every pending job of ``campaign`` in ``out``; finished jobs are skipped (resume).

    Workers get absolute job paths. A job whose process dies fails alone (workflows.jobs); an
    executor that loses a worker process anyway is rebuilt and its unfinished jobs resubmitted
    (once: a job that breaks the pool twice is failed)."""
    log = log or (lambda m: print(m, file=sys.stderr, flush=True))
    t0 = time.time()
    out = Path(out).resolve()
    dirs = prepare(campaign, out)
    key = analysis_key(campaign.analysis, campaign.verdicts_done)
    todo, skipped = _select(dirs, key, retry_failed)
    searched: set = set()
    if campaign.search:
        # bisection: each round runs one job per unresolved group (workflows.bracket_search)
        todo = _next_round(campaign, dirs, searched)
    log(f"campaign {campaign.name}: {len(dirs)} jobs, {len(skipped)} already finished, {len(todo)} to run "
        f"({executor} executor, {workers} workers, {campaign.ranks} rank(s) per job"
        + (f", at most {campaign.max_wall_time:g} s each" if campaign.max_wall_time else "") + ")")
    done, failed, elsewhere = [], {}, []
    lost: dict[str, int] = {}
    durations: list[float] = []
    while todo:
        ex, close = make_executor(executor, workers, address=address)
        broken = []
        try:
            driver = (socket.gethostname(), os.getpid())   # queued jobs do not start once it is gone
            def submit(job):
                return ex.submit(run_job, str(job), campaign.ranks, campaign.analysis, campaign.max_wall_time,
                                 driver, campaign.verdicts_done)

            futures = {submit(job): job for job in todo}
            pending, last = set(futures), 0.0
            while pending:
                finished, pending = cf.wait(pending, timeout=min(report_every, 5.0), return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    job = futures[fut]
                    try:
                        state = fut.result()
                    except Exception as exc:  # noqa: BLE001 -- a worker that died: rebuild, or record it
                        if is_pool_broken(exc) and job_state(job)["status"] == "pending" and lost.get(job.name, 0) < 1:
                            lost[job.name] = lost.get(job.name, 0) + 1
                            broken.append(job)
                            continue
                        state = {"status": "failed", "reason": f"worker lost: {type(exc).__name__}: {exc}",
                                 "analysis_key": key}
                        write_text(job / "job.json", json.dumps(state, indent=1))
                    _record(job, state, done, failed, elsewhere, durations, log, t0)
                if finished and campaign.search and not broken:
                    # a group whose job finished goes on at once (the others' jobs still run)
                    for job in _next_round(campaign, dirs, searched):
                        fut = submit(job)
                        futures[fut] = job
                        pending.add(fut)
                if finished or time.time() - last >= report_every:
                    last = time.time()
                    log(_progress_line(len(dirs), len(skipped) + len(done), len(failed), pending, futures,
                                       durations, workers, t0))
        finally:
            close()
        if broken:
            log(f"  executor lost a worker: rebuilt, {len(broken)} unfinished job(s) resubmitted")
        todo = broken
        if not todo and campaign.search:
            todo = _next_round(campaign, dirs, searched)
    if campaign.search:
        left = sum(1 for d in dirs if job_state(d)["status"] == "pending" and d not in searched)
        log(f"  search on {campaign.search}: {left} job(s) left out (their verdicts follow from their neighbours')")
    results = write_results(out)
    run = CampaignRun(out=out, jobs=[d.name for d in dirs], done=done, failed=failed, skipped=skipped,
                      wall_time=time.time() - t0, results=results, elsewhere=elsewhere)
    log(f"campaign {campaign.name}: {len(done)} done, {len(failed)} failed, {len(skipped)} skipped"
        + (f", {len(elsewhere)} not finished here (another driver, or stopped)" if elsewhere else "")
        + f" in {run.wall_time:.0f} s; results in {results}")
    return run


def _next_round(campaign: Campaign, dirs: list, searched: set) -> list:
    """The search's next jobs, none that this driver already ran (a job stopped or claimed by
    another driver is not chosen again here)."""
    if len(dirs) != len(campaign.points()):
        raise CampaignError("campaign.search needs one job per sweep point (two points give the same scene)")
    todo = [j for j in bracket_search.search_round(campaign.points(), dirs, campaign.search) if j not in searched]
    searched.update(todo)
    return todo


def _record(job, state, done, failed, elsewhere, durations, log, t0) -> None:
    if state["status"] in ("claimed", "pending"):     # held by another driver, or stopped: not finished here
        elsewhere.append(job.name)
        log(f"  job {job.name} {'skipped' if state['status'] == 'claimed' else 'not finished'}: {state['reason']}")
        return
    durations.append(state.get("wall_time") or (time.time() - t0))
    if state["status"] == "done":
        done.append(job.name)
        log(f"  job {job.name} done ({state.get('verdict')}, {state.get('wall_time', 0):.1f} s)")
    else:
        failed[job.name] = state.get("reason", "")
        log(f"  job {job.name} FAILED: {failed[job.name]}")


def _progress_line(total, finished, n_failed, pending, futures, durations, workers, t0) -> str:
    # A process pool marks one queued job beyond its workers as running: cap at the workers.
    running = min(sum(1 for f in pending if f.running()), workers)
    waiting = len(pending) - running
    eta = "?"
    if durations and pending:
        mean = sum(durations) / len(durations)
        eta = f"{math.ceil(len(pending) / max(workers, 1)) * mean:.0f} s"
    elif not pending:
        eta = "0 s"
    return (f"[campaign] {finished}/{total} done, {running} running, {waiting} waiting, {n_failed} failed; "
            f"elapsed {time.time() - t0:.0f} s, time left ~{eta}")


