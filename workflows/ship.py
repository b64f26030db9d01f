"""Ship a campaign's finished products into the repository, with their provenance.

``granflow campaign ship DIR --to data/reference-width`` copies, per finished job,
``scene.toml``, ``job.json``, ``run.json``, ``coefficients.json`` and ``fields.h5``
(not the particle files), writes the campaign's ``results.csv`` and a
``PROVENANCE.md`` that says how the data were made: the command, the commit, the
LAMMPS and library versions, each job's wall and simulated time, and the machine.
Running it again adds the jobs finished since; files are written to a temporary
name and renamed, so an interrupted copy leaves nothing that looks complete.
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

from granflow_io import atomic_path, write_csv, write_text
from workflows.campaign import job_state, results_table

PRODUCTS = (("scene.toml", "scene.toml"), ("job.json", "job.json"), ("run/run.json", "run.json"),
            ("analysis/coefficients.json", "coefficients.json"), ("analysis/fields.h5", "fields.h5"))
SIZE_LIMIT = 30e6   # bytes: the repository carries products, not trajectories


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=Path(__file__).resolve().parents[1], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("numpy", "scipy", "numba", "h5py", "lammps", "mpich"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def ship(campaign_dir, dest, *, command: str | None = None) -> dict:
    """Copy the finished jobs of ``campaign_dir`` to ``dest``; returns a summary dict."""
    src, dest = Path(campaign_dir).resolve(), Path(dest)
    if not (src / "campaign.json").exists():
        raise ValueError(f"campaign_dir = {str(src)!r} is not allowed: it holds no campaign.json "
                         "(a folder written by `granflow campaign run`)")
    meta = json.loads((src / "campaign.json").read_text())
    shipped, pending = [], []
    for jid in meta.get("jobs", []):
        job = src / "jobs" / jid
        if job_state(job)["status"] != "done":
            pending.append(jid)
            continue
        # a job done by its verdict alone (Campaign.verdicts_done: an arrested layer), or whose
        # frames hold a pile at rest (job_worker: not analysed), has no analysis
        state = job_state(job)
        products = PRODUCTS if state.get("sampled", True) and state.get("analysed", True) else PRODUCTS[:3]
        for rel, name in products:
            if not (job / rel).exists():
                raise ValueError(f"job {jid}: {rel} is missing although job.json says done")
        out = dest / "jobs" / jid
        out.mkdir(parents=True, exist_ok=True)
        for rel, name in products:
            with atomic_path(out / name) as tmp:
                shutil.copyfile(job / rel, tmp)
        shipped.append(jid)
    table = results_table(src)
    table = table[table["job"].isin(shipped)].reset_index(drop=True)
    write_csv(table, dest / "results.csv", index=False)
    size = sum(p.stat().st_size for p in dest.rglob("*") if p.is_file())
    summary = {"campaign": meta.get("name"), "shipped": shipped, "pending": pending, "bytes": size,
               "over_size_limit": size > SIZE_LIMIT}
    write_text(dest / "PROVENANCE.md", _provenance(src, meta, table, command, summary))
    return summary


def _provenance(src: Path, meta: dict, table, command: str | None, summary: dict) -> str:
    versions = _versions()
    lammps = sorted({json.loads((src / "jobs" / j / "run" / "run.json").read_text()).get("lammps_version", "?")
                     for j in summary["shipped"]})
    rows = ["| job | sweep values | verdict | particles | simulated time (s) | wall time (s) | run by commit |",
            "|---|---|---|---|---|---|---|"]
    points = meta.get("points", {})      # the sweep values of each job
    for _, r in table.iterrows():
        values = points.get(r["job"]) or {}
        rows.append(f"| {r['job']} | {_fmt_values(values)} | {r.get('verdict')} | {r.get('n_particles')} | "
                    f"{_num(r.get('simulated_time'))} | {_num(r.get('wall_time'))} | {_run_commit(src, r['job'])} |")
    # the code's state, not the data being shipped (this very folder is rewritten as we go)
    dirty = _git("status", "--porcelain", "--", ".", ":(exclude)data")
    uname = platform.uname()
    return "\n".join([
        f"# Provenance of the shipped campaign `{meta.get('name')}`",
        "",
        f"- Written by: `{command or 'granflow campaign ship'}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        f"- Campaign folder: `{src}`; sweep: `{json.dumps(meta.get('sweep', {}))}`",
        f"- Commit of the shipping code: `{_git('rev-parse', 'HEAD')}`" + (" (with uncommitted changes)" if dirty and dirty != "unknown"
                                                      else ""),
        f"- LAMMPS: {', '.join(lammps) or 'n/a'}; versions: "
        + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"- Machine: {uname.system} {uname.release} {uname.machine}, {os.cpu_count()} cores, "
        f"Python at {sys.executable}",
        f"- Jobs shipped: {len(summary['shipped'])}; not finished yet: {len(summary['pending'])} "
        + (f"({', '.join(summary['pending'])})" if summary["pending"] else ""),
        f"- Size: {summary['bytes'] / 1e6:.2f} MB" + (" (over the 30 MB the repository allows!)"
                                                      if summary["over_size_limit"] else ""),
        "",
        "Per job: `scene.toml` (the scene; its hash is the job id), `run.json` (steps, times, verdict, "
        "LAMMPS version), `coefficients.json`, `fields.h5`, `job.json`. The particle files are not shipped: "
        "rerun a job with `granflow dem run jobs/<id>/scene.toml --out DIR` to regenerate them.",
        "",
        *rows,
        "",
    ])


def _run_commit(src: Path, jid: str) -> str:
    """The commit of the code that ran a job (job.json's ``code``; jobs of older versions: unknown)."""
    code = job_state(src / "jobs" / jid).get("code") or {}
    commit = code.get("commit", "unknown")
    return f"`{commit[:12]}`" + (" (uncommitted changes)" if code.get("dirty") else "") if commit != "unknown" \
        else "not recorded"


def _fmt_values(values: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in values.items()) if isinstance(values, dict) else str(values)


def _num(x) -> str:
    try:
        return f"{float(x):.4g}"
    except (TypeError, ValueError):
        return "n/a"
