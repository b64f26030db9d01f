"""The results table of a campaign folder: one row per job of every campaign run into it.

``results.csv`` and ``results.h5`` (h5py, one dataset per column) hold each job's state, the
campaign(s) it belongs to, its scene's fields and every coefficient with its stderr.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from dem.simulation.scene import Scene
from granflow_io import atomic_path, write_csv
from workflows.jobs import job_state

CAMPAIGNS = "campaigns"        # OUT/campaigns/<name>.json: one per campaign file run into OUT


def flatten(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def campaign_membership(out: Path) -> dict[str, list[str]]:
    """job id -> names of the campaigns (OUT/campaigns/*.json, or the old single campaign.json) that hold it."""
    out = Path(out)
    metas = [json.loads(p.read_text()) for p in sorted((out / CAMPAIGNS).glob("*.json"))] \
        if (out / CAMPAIGNS).is_dir() else []
    if not metas and (out / "campaign.json").exists():
        metas = [json.loads((out / "campaign.json").read_text())]
    members: dict[str, list[str]] = {}
    for meta in metas:
        for jid in meta.get("jobs", []):
            members.setdefault(jid, []).append(meta.get("name", "?"))
    return members


def results_table(out: Path):
    """A pandas DataFrame, one row per job of ``out``: state, the scene's fields, every coefficient."""
    import pandas as pd

    out = Path(out)
    members = campaign_membership(out)
    ids = sorted(p.name for p in (out / "jobs").iterdir() if p.is_dir()) if (out / "jobs").is_dir() else []
    rows = []
    for jid in ids:
        job = out / "jobs" / jid
        row: dict[str, Any] = {"job": jid, "campaign": ",".join(members.get(jid, []))}
        state = job_state(job)
        row.update({k: state.get(k) for k in ("status", "reason", "verdict", "wall_time", "run_wall_time",
                                               "simulated_time", "n_particles", "n_frames")})
        if (job / "scene.toml").exists():
            scene = Scene.from_toml(job / "scene.toml")
            row.update({f"scene.{k}": v for k, v in flatten(scene.to_dict()).items()})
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


def finished_frames(folder, tag: str, left_out: dict, progress=print):
    """(row, particles.h5 path, run.json as a dict) of each finished job of a campaign folder that
    has frames, in the table's order (``results_table``: the job folders themselves, so it works
    while the campaign runs); a finished job without frames goes into ``left_out`` with the
    reason. ``tag`` names the analysis in the progress lines."""
    folder = Path(folder)
    table = results_table(folder)
    done = table[table["status"] == "done"]
    for k, (_, row) in enumerate(done.iterrows()):
        job = row["job"]
        path = folder / "jobs" / job / "run" / "particles.h5"
        if not path.exists():
            left_out[job] = "no particles.h5 (the run sampled nothing)"
            continue
        progress(f"[{tag}] {k + 1}/{len(done)} job {job}: reading {path.stat().st_size / 1e6:.0f} MB of frames")
        record = path.parent / "run.json"
        yield row, path, (json.loads(record.read_text()) if record.exists() else {})
