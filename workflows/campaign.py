"""Campaigns: a base scene and sweeps, expanded into scenes, run as resumable jobs.

A campaign is data (TOML)::

    [campaign]
    name  = "slopes"
    base  = "../scenes/scaled-small.toml"   # a scene file, relative to this file (optional)
    mode  = "grid"                          # grid: every combination; zip: the i-th values together
    ranks = 1                               # MPI ranks per job (LAMMPS domain decomposition)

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
import multiprocessing
import os
import shutil
import sys
import time
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from dem.simulation.scene import _SECTIONS, Scene, SceneError
from granflow_io import atomic_path, temporary_path, write_csv, write_text

FORMAT = "granflow.campaign/1"
EXECUTORS = ("local", "dask", "mpi")
MODES = ("grid", "zip")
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


def _flatten(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _set(tree: dict, dotted: str, value: Any) -> None:
    *parents, leaf = dotted.split(".")
    for p in parents:
        tree = tree.setdefault(p, {})
    tree[leaf] = value


def _merge(base: dict, over: dict) -> dict:
    out = json.loads(json.dumps(base))
    for k, v in _flatten(over).items():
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
        Scene.from_dict(self.base)  # the base alone must be a valid scene

    # -- construction ------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> "Campaign":
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise CampaignError(f"{path}: not valid TOML ({exc})") from None
        unknown = set(data) - {"campaign", "base", "sweep", "analysis"}
        if unknown:
            raise CampaignError(f"unknown table(s) {sorted(unknown)} in {path}: expected campaign, base, sweep, "
                                "analysis")
        head = dict(data.get("campaign", {}))
        base: dict = {}
        if "base" in head:
            base_path = (path.parent / head.pop("base")).resolve()
            if not base_path.exists():
                raise CampaignError(f"campaign.base = {str(base_path)!r}: no such scene file")
            base = Scene.from_toml(base_path).to_dict()
        base = _merge(base, data.get("base", {}))
        extra = set(head) - {"name", "mode", "ranks"}
        if extra:
            raise CampaignError(f"unknown key(s) {sorted(extra)} in [campaign]: expected name, base, mode, ranks")
        sweep = {k: tuple(v) if isinstance(v, list) else v for k, v in _flatten(data.get("sweep", {})).items()}
        return cls(name=head.get("name", path.stem), base=base, sweep=sweep, mode=head.get("mode", "grid"),
                   ranks=head.get("ranks", 1), analysis=dict(data.get("analysis", {})))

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


# --------------------------------------------------------------------------- job state

def job_state(job_dir: Path) -> dict:
    """{"status": "done" | "failed" | "pending", ...} from the job's files only."""
    marker = Path(job_dir) / "job.json"
    if not marker.exists():
        return {"status": "pending"}
    try:
        return json.loads(marker.read_text())
    except ValueError:
        return {"status": "pending"}


def run_job(job_dir: str, ranks: int = 1, analysis: dict | None = None) -> dict:
    """Run one job to its products (in a worker process). Never raises for a failing scene:
    the failure is recorded in job.json and returned."""
    job = Path(job_dir)
    t0 = time.time()
    attempt = {"start": t0, "pid": os.getpid(), "host": os.uname().nodename}
    with (job / "attempts.jsonl").open("a") as fh:     # the audit trail of "no job run twice"
        fh.write(json.dumps(attempt) + "\n")
    try:
        state = _run_and_analyse(job, ranks, analysis or {})
    except Exception as exc:  # noqa: BLE001 -- any failure of one job is recorded, the campaign goes on
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        state = {"status": "failed", "reason": f"{type(exc).__name__}: {message}",
                 "traceback": traceback.format_exc(limit=5)}
    state.update(job=job.name, wall_time=time.time() - t0, finished=time.time())
    write_text(job / "job.json", json.dumps(state, indent=1, sort_keys=True))
    return state


def _run_and_analyse(job: Path, ranks: int, analysis: dict) -> dict:
    from dem.simulation.run import RunRecord, run_scene  # LAMMPS only inside the worker

    scene = Scene.from_toml(job / "scene.toml")
    run_dir = job / "run"
    record_path = run_dir / "run.json"
    if record_path.exists() and (run_dir / "particles.h5").exists():
        record = RunRecord(**json.loads(record_path.read_text()))   # killed during the analysis: reuse
    else:
        resume = (run_dir / "restart" / "state.json").exists()
        record = run_scene(scene, run_dir, np=ranks, progress=False, resume=resume)
    state = {"status": "done", "verdict": record.verdict, "run_reason": record.reason,
             "run_wall_time": record.wall_time, "simulated_time": record.simulated_time,
             "steps": record.steps, "n_particles": record.n_particles, "n_frames": record.n_frames}
    if not record.particles:
        state.update(status="failed", reason=f"run verdict {record.verdict!r}: {record.reason}")
        return state
    _analyse(scene, run_dir, job / "analysis", analysis)
    return state


def _analyse(scene: Scene, run_dir: Path, out: Path, options: dict) -> None:
    from dem.analysis import fields as fields_mod
    from dem.analysis import measures, rheology
    from dem.analysis.commands import analyze

    d = scene.d
    bin_spec = fields_mod.BinSpec(n_blocks=options.get("blocks", 10),
                                  bin_width=options["bin_width"] * d if "bin_width" in options else None)
    mspec = measures.MeasureSpec(**{k: options[k] for k in ("velocity_threshold", "surface_fraction",
                                                             "plateau_tolerance") if k in options})
    rspec = rheology.RheologySpec(**({"c_star": options["c_star"]} if "c_star" in options else {}))
    # A whole folder, not one file: the old folder has to be removed before the rename and a
    # failed analysis leaves its temporary folder for the next attempt to clear, so this stays
    # outside granflow_io.atomic_path (which renames and unlinks single files).
    tmp = temporary_path(out)
    shutil.rmtree(tmp, ignore_errors=True)
    analyze(run_dir, tmp, bin_spec=bin_spec, measure_spec=mspec, rheology_spec=rspec, figures=True)
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)       # the analysis folder appears whole or not at all


# --------------------------------------------------------------------------- executors

def make_executor(kind: str, workers: int, *, address: str | None = None):
    """A ``concurrent.futures.Executor`` and a closer. ``dask`` and ``mpi`` are imported lazily."""
    if kind not in EXECUTORS:
        raise ValueError(f"--executor {kind!r} is not a valid option. Please choose one of " + ", ".join(EXECUTORS))
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers = {workers!r} is not allowed: expected a positive integer")
    if kind == "local":
        # spawn: a fresh interpreter per worker, so no LAMMPS/MPI or numba state is inherited through fork.
        ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)
    if kind == "dask":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise RuntimeError("--executor dask needs dask.distributed: pip install 'dask[distributed]'") from None
        if address:
            client, cluster = Client(address), None
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)

        def close():
            client.close()
            if cluster is not None:
                cluster.close()
        return client.get_executor(pure=False), close
    try:
        from mpi4py.futures import MPIPoolExecutor
    except ImportError:
        raise RuntimeError("--executor mpi needs mpi4py (pip install mpi4py) and an MPI launcher: "
                           "mpiexec -n N python -m mpi4py.futures -m workflows.cli campaign run ...") from None
    ex = MPIPoolExecutor(max_workers=workers)
    return ex, lambda: ex.shutdown(wait=True)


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


def prepare(campaign: Campaign, out: Path) -> list[Path]:
    """Create the job folders (scene.toml in each) and campaign.json; returns the job folders."""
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
            "jobs": [s.id for s in scenes], "points": points}
    write_text(out / "campaign.json", json.dumps(meta, indent=1))
    return dirs


def run_campaign(campaign: Campaign, out: Path, *, workers: int = 2, executor: str = "local",
                 address: str | None = None, retry_failed: bool = False,
                 log: Callable[[str], None] | None = None, report_every: float = 30.0) -> CampaignRun:
    """Run every pending job of ``campaign`` in ``out``; finished jobs are skipped (resume)."""
    log = log or (lambda m: print(m, file=sys.stderr, flush=True))
    t0 = time.time()
    out = Path(out)
    dirs = prepare(campaign, out)
    todo, skipped = [], []
    for job in dirs:
        st = job_state(job)["status"]
        if st == "done" or (st == "failed" and not retry_failed):
            skipped.append(job.name)
        else:
            if st == "failed":
                (job / "job.json").unlink()
            todo.append(job)
    log(f"campaign {campaign.name}: {len(dirs)} jobs, {len(skipped)} already finished, {len(todo)} to run "
        f"({executor} executor, {workers} workers, {campaign.ranks} rank(s) per job)")
    done, failed = [], {}
    if todo:
        ex, close = make_executor(executor, workers, address=address)
        try:
            futures = {ex.submit(run_job, str(job), campaign.ranks, campaign.analysis): job for job in todo}
            pending, durations, last = set(futures), [], 0.0
            while pending:
                finished, pending = cf.wait(pending, timeout=min(report_every, 5.0),
                                            return_when=cf.FIRST_COMPLETED)
                for fut in finished:
                    job = futures[fut]
                    try:
                        state = fut.result()
                    except Exception as exc:  # noqa: BLE001 -- a worker that died: record it, go on
                        state = {"status": "failed", "reason": f"worker lost: {type(exc).__name__}: {exc}"}
                        write_text(job / "job.json", json.dumps(state, indent=1))
                    durations.append(state.get("wall_time") or (time.time() - t0))
                    if state["status"] == "done":
                        done.append(job.name)
                        log(f"  job {job.name} done ({state.get('verdict')}, {state.get('wall_time', 0):.1f} s)")
                    else:
                        failed[job.name] = state.get("reason", "")
                        log(f"  job {job.name} FAILED: {failed[job.name]}")
                if finished or time.time() - last >= report_every:
                    last = time.time()
                    log(_progress_line(len(dirs), len(skipped) + len(done), len(failed), pending, futures,
                                       durations, workers, t0))
        finally:
            close()
    results = write_results(out)
    run = CampaignRun(out=out, jobs=[d.name for d in dirs], done=done, failed=failed, skipped=skipped,
                      wall_time=time.time() - t0, results=results)
    log(f"campaign {campaign.name}: {len(done)} done, {len(failed)} failed, {len(skipped)} skipped in "
        f"{run.wall_time:.0f} s; results in {results}")
    return run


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


# --------------------------------------------------------------------------- results table

def results_table(out: Path):
    """A pandas DataFrame, one row per job of ``out``: state, the scene's fields, every coefficient."""
    import pandas as pd

    out = Path(out)
    meta = json.loads((out / "campaign.json").read_text()) if (out / "campaign.json").exists() else {}
    ids = meta.get("jobs") or sorted(p.name for p in (out / "jobs").iterdir() if p.is_dir())
    rows = []
    for jid in ids:
        job = out / "jobs" / jid
        row: dict[str, Any] = {"job": jid}
        state = job_state(job)
        row.update({k: state.get(k) for k in ("status", "reason", "verdict", "wall_time", "run_wall_time",
                                               "simulated_time", "n_particles", "n_frames")})
        if (job / "scene.toml").exists():
            scene = Scene.from_toml(job / "scene.toml")
            row.update({f"scene.{k}": v for k, v in _flatten(scene.to_dict()).items()})
        coef = job / "analysis" / "coefficients.json"
        if row["status"] == "done" and coef.exists():
            data = json.loads(coef.read_text())
            for name, entry in data["coefficients"].items():
                row[name] = entry.get("value")
                row[f"{name}_stderr"] = entry.get("stderr")
        rows.append(row)
    return pd.DataFrame(rows)


def write_results(out: Path) -> Path:
    """results.csv and results.h5 (one dataset per column, via h5py) beside campaign.json."""
    import h5py
    import numpy as np

    out = Path(out)
    df = results_table(out)
    csv = write_csv(df, out / "results.csv", index=False)
    with atomic_path(out / "results.h5") as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = "granflow.results/1"
        f.attrs["columns"] = json.dumps(list(df.columns))
        for col in df.columns:
            series = df[col]
            if series.dtype.kind in "biuf":
                f[col] = series.to_numpy(dtype=float)
            else:
                f[col] = np.array(["" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)
                                   for v in series], dtype=h5py.string_dtype())
    return csv


def read_results(out: Path):
    """The results table back from results.h5 (strings as str, numbers as float)."""
    import h5py
    import pandas as pd

    with h5py.File(Path(out) / "results.h5", "r") as f:
        cols = json.loads(f.attrs["columns"])
        data = {c: (f[c].asstr()[()] if f[c].dtype.kind == "O" else f[c][()]) for c in cols}
    return pd.DataFrame(data)[cols]
