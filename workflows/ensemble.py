"""The closure's uncertainty carried into a continuum run: N closures drawn from the calibrated
distribution, each run, and the spread written.

    run_ensemble("cases/granular_dam_break.toml", "closure.json", "runs/dam", samples=40, seed=1)

The draws: the fitted values of closure.json (``covariance``: E1 and C* jointly, the others
independent) from a multivariate normal with that covariance, clipped to the closure's
physical ranges (how many were clipped is recorded); values the case pins inline and values
not fitted (given inline, as a continuum run requires) are not drawn. The nominal run (the
calibrated values) goes to DIR/solution.h5 as a plain run would; sample i to DIR/samples/i/.
All runs go through the campaign executors (workflows.executors).

Written: DIR/ensemble.h5 (x, t and, per snapshot and cell, the mean and the 5 % and 95 %
quantiles over the samples of the free surface eta and the velocity U) and DIR/ensemble.json
(the draws, and the mean, 5 % and 95 % of the deposit summary's run-out, deposit slope and
time to rest).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from continuum.models.closures import C_STAR_MAX
from granflow_io import atomic_path, write_text
from workflows.executors import make_executor

# (low, high) kept strictly inside the Closure's ranges; a draw outside is clipped to them
LIMITS = {"c_star": (1e-6, C_STAR_MAX), "e1": (1e-12, math.inf), "alpha_cu": (1e-6, 1.5),
          "beta_cu": (1e-6, 2.0), "phi": (1e-6, 60.0 - 1e-6)}
DEPOSIT = {"run_out_m": "moved_to_m", "deposit_slope_deg": "deposit_slope_deg", "time_to_rest_s": "at_rest_from_s"}
FIELDS = ("eta", "U")
QUANTILES = (5.0, 95.0)


def draw_closures(closure: dict, samples: int, seed: int, pinned=()) -> tuple[list[dict], dict]:
    """``samples`` value tables drawn from closure.json's distribution; and what was drawn/clipped."""
    cov = closure.get("covariance") or {}
    names = [k for k in cov.get("names", []) if k not in pinned and closure["values"].get(k) is not None]
    idx = [cov["names"].index(k) for k in names]
    mean = np.array([closure["values"][k] for k in names], float)
    matrix = np.asarray(cov.get("matrix", []), float)[np.ix_(idx, idx)] if names else np.zeros((0, 0))
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(mean, matrix, size=samples, method="eigh") if names else \
        np.zeros((samples, 0))
    clipped = {}
    for j, k in enumerate(names):
        lo, hi = LIMITS[k]
        clipped[k] = int(np.sum((draws[:, j] < lo) | (draws[:, j] > hi)))
        draws[:, j] = np.clip(draws[:, j], lo, hi)
    tables = [{**closure["values"], **{k: float(draws[i, j]) for j, k in enumerate(names)}} for i in range(samples)]
    return tables, {"drawn": names, "pinned": sorted(pinned), "clipped": clipped, "seed": seed, "samples": samples}


def _run_one(case: str, closure: str, out: str) -> dict:
    """One continuum run in a worker: the plain ``continuum run`` handler (exit code and summary)."""
    import argparse
    import contextlib
    import io

    from continuum import cli as continuum_cli

    parser = argparse.ArgumentParser(prog="granflow")
    continuum_cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["continuum", "run", case, "--closure", closure, "--out", out, "--no-plots"])
    error = []
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            code = int(args.handler(args) or 0)
        except (ValueError, OSError, RuntimeError) as exc:    # the failures `granflow` reports in one line
            code, error = 2, [f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"]
    summary = Path(out) / "summary.json"
    return {"out": out, "code": code, "error": error,
            "summary": json.loads(summary.read_text()) if code == 0 and summary.exists() else None}


def run_ensemble(case, closure_path, out, *, samples: int, seed: int = 0, workers: int = 2,
                 executor: str = "local", address: str | None = None, log=print) -> dict:
    from continuum.cases.case import Case

    case, closure_path, out = Path(case).resolve(), Path(closure_path).resolve(), Path(out).resolve()
    base = Case.from_toml(case)
    checked = base.with_closure(closure_path)
    checked.initial_primitive()                     # bad closure or case: one line, before any run
    closure = json.loads(closure_path.read_text())
    pinned = {k for k in base.closure_table if k != "file"}
    tables, meta = draw_closures(closure, samples, seed, pinned)
    log(f"ensemble: {samples} closures drawn (seed {seed}) over {', '.join(meta['drawn']) or 'nothing'}; "
        f"pinned by the case: {', '.join(sorted(pinned)) or 'none'}; clipped: {meta['clipped']}")
    jobs = [(str(closure_path), out)]
    for i, values in enumerate(tables):
        d = out / "samples" / f"{i:04d}"
        d.mkdir(parents=True, exist_ok=True)
        write_text(d / "closure.json", json.dumps({**closure, "values": values, "sample": {"index": i, "seed": seed}},
                                                  indent=1))
        jobs.append((str(d / "closure.json"), d))
    ex, close = make_executor(executor, workers, address=address)
    try:
        futures = [ex.submit(_run_one, str(case), cl, str(d)) for cl, d in jobs]
        results = [f.result() for f in futures]
    finally:
        close()
    nominal, runs = results[0], results[1:]
    if nominal["code"] != 0:
        raise RuntimeError(f"the nominal run of {case.name} failed: {' '.join(nominal['error'])}")
    failed = {r["out"]: " ".join(r["error"]) for r in runs if r["code"] != 0}
    ok = [r for r in runs if r["code"] == 0]
    log(f"ensemble: {len(ok)} of {samples} sample runs finished" + (f", {len(failed)} failed" if failed else ""))
    if len(ok) < 2:
        raise RuntimeError(f"fewer than 2 sample runs finished ({len(failed)} failed: {next(iter(failed.values()), '')})")
    result = _spread(out, ok, nominal, meta, failed, tables)
    return result


def _spread(out: Path, ok, nominal, meta, failed, tables) -> dict:
    import h5py

    stacks = {k: [] for k in FIELDS}
    x = t = None
    for r in ok:
        with h5py.File(Path(r["out"]) / "solution.h5", "r") as f:
            x, t = f["x"][...], f["t"][...]
            for k in FIELDS:
                stacks[k].append(f[k][...])
    with atomic_path(out / "ensemble.h5") as tmp, h5py.File(tmp, "w") as f:
        f["x"], f["t"] = x, t
        for k, arrs in stacks.items():
            a = np.stack(arrs)                       # (samples, snapshots, cells)
            f[f"{k}_mean"] = a.mean(axis=0)
            for q, v in zip(QUANTILES, np.percentile(a, QUANTILES, axis=0)):
                f[f"{k}_p{q:02.0f}"] = v
        f.attrs["samples"] = len(ok)
        f.attrs["units"] = "x m, t s, eta m, U m/s; quantiles over the samples at each snapshot and cell"
    deposit = {}
    for name, key in DEPOSIT.items():
        vals = [r["summary"]["deposit"].get(key) for r in ok]
        got = np.array([v for v in vals if v is not None], float)
        nom = nominal["summary"]["deposit"].get(key)
        entry = {"nominal": nom, "n": int(got.size), "missing": len(vals) - int(got.size)}
        if got.size:
            p5, p95 = np.percentile(got, QUANTILES)
            entry.update(mean=float(got.mean()), p05=float(p5), p95=float(p95), std=float(got.std(ddof=1))
                         if got.size > 1 else None)
        deposit[name] = entry
    units = {"run_out_m": "m", "deposit_slope_deg": "deg", "time_to_rest_s": "s"}
    result = {"format": "granflow.ensemble/1", **meta, "finished": len(ok), "failed": failed,
              "deposit": deposit, "units": units, "draws": tables,
              "files": {"nominal": str(out / "solution.h5"), "spread": str(out / "ensemble.h5")},
              "note": "missing: sample runs whose deposit summary has no such number (e.g. not at rest by t_end)"}
    write_text(out / "ensemble.json", json.dumps(result, indent=1, allow_nan=False))
    return result


def spread_lines(result: dict) -> list[str]:
    lines = [f"ensemble of {result['finished']} runs (seed {result['seed']}; drawn: {', '.join(result['drawn'])})"]
    for name, e in result["deposit"].items():
        unit = result["units"][name]
        if "mean" in e:
            lines.append(f"{name}: nominal {_f(e['nominal'])} {unit}, mean {e['mean']:.4g}, 5-95 % "
                         f"[{e['p05']:.4g}, {e['p95']:.4g}] {unit}" + (f" ({e['missing']} without)" if e["missing"]
                                                                       else ""))
    return lines


def _f(v):
    return "n/a" if v is None else f"{v:.4g}"
