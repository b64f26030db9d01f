"""The erosion and deposition rates v_e, v_d calibrated on DEM collapses through their continuum twins.

Each DEM collapse (``workflows.collapse.collapse_from_campaign``, one entry per job, any aspect
ratio and bed depth) has a twin in the depth-averaged model (``continuum_twin``) whose measures
(``twin_measures``: eroded depth, runout, deposit slope, time to rest, kinetic energy) depend on
the two rates. The calibration is a nonlinear regression of the DEM's measures on the twin's:

    ln y_jo = ln m_jo(v_e, v_d) + eps,   eps ~ N(0, s^2),

over jobs j and observables o (logarithms: the observables have different units and the
twin's errors, of the grid and of the model, are relative). One common s^2 is estimated from
the residuals (s^2 = SSR / (n - 2)); the observables' own scatters differ, so the residuals per
observable are reported beside the fit.

The twin is a full continuum run (about 0.4 s at 240 cells), and its measures are quantised by
its cells, so it is tabulated once on a grid of (ln v_e, ln v_d) (``twin_table``) and the fit
runs on a smoothing bicubic spline of each ln m_jo over that grid (``fit_rates``): the
Jacobian is the spline's, the covariance s^2 (J^T J)^-1, the intervals Student t with n - 2
degrees of freedom, mapped to v_e and v_d through exp. Their coverage is measured on synthetic
tables (tests/workflows/test_collapse_calibration.py). The spline is checked against direct
twin runs at the fitted rates (``twin_values``, in the CLI), and a fit on the grid's edge says so.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from workflows.fits import t_quantile

# observable: (the DEM's value in a collapse_from_campaign entry, the twin's key in twin_measures, unit)
OBSERVABLES = {
    "erosion": (lambda j: j["erosion"]["largest_m"], "largest_erosion_m", "m"),
    "runout": (lambda j: j["runout"]["final_m"], "runout_m", "m"),
    "deposit": (lambda j: j["deposit"]["slope_deg"] if j.get("deposit") else None, "deposit_slope_deg", "deg"),
    "rest": (lambda j: j.get("kinetic_rest_after_s"), "kinetic_rest_after_s", "s"),
    "energy": (lambda j: j.get("peak_kinetic_energy_along_J_per_m"), "peak_kinetic_energy_J_per_m", "J/m"),
}
FITTED = ("erosion", "runout", "deposit")   # the default: what the collapse's shape decides


def _positive(value) -> float:
    return float(value) if value is not None and np.isfinite(value) and value > 0 else math.nan


def dem_values(jobs: Sequence[dict], observables: Sequence[str] = tuple(OBSERVABLES)) -> np.ndarray:
    """(jobs, observables) array of the DEM's measures, NaN where a job has none (or not > 0)."""
    _check_observables(observables)
    return np.array([[_positive(OBSERVABLES[o][0](job)) for o in observables] for job in jobs])


def _check_observables(observables):
    for o in observables:
        if o not in OBSERVABLES:
            raise ValueError(f"observables: {o!r} is not one of {', '.join(OBSERVABLES)}")


def twin_table(jobs: Sequence[dict], erosion_speeds: Sequence[float], deposition_speeds: Sequence[float],
               parameters: dict, closure: dict, cells: int = 240, observables: Sequence[str] = tuple(OBSERVABLES),
               progress: Callable[[str], None] = print) -> np.ndarray:
    """The twins' measures on the grid: an array (jobs, observables, erosion speeds, deposition
    speeds), NaN where a twin has no value (no deposit, never at rest) or failed numerically
    (the failure is reported through ``progress``). ``parameters`` are the case's other
    parameters (phi_start, rest_layer, ...), ``closure`` its closure (phi, ...)."""
    _check_observables(observables)
    ve, vd = np.asarray(erosion_speeds, float), np.asarray(deposition_speeds, float)
    for name, v in (("erosion_speeds", ve), ("deposition_speeds", vd)):
        if v.size < 4 or np.any(v <= 0) or np.any(np.diff(v) <= 0):
            raise ValueError(f"{name}: {v.tolist()} must be at least 4 increasing speeds > 0 m/s (a bicubic grid)")
    table = np.full((len(jobs), len(observables), ve.size, vd.size), np.nan)
    for j, job in enumerate(jobs):
        for a, v_e in enumerate(ve):
            for b, v_d in enumerate(vd):
                table[j, :, a, b] = twin_values(job, v_e, v_d, parameters, closure, cells, observables, progress)
            progress(f"twin table: job {job['job']} ({j + 1}/{len(jobs)}), v_e {v_e:g} m/s done "
                     f"({a + 1}/{ve.size})")
    return table


def twin_values(job: dict, erosion_speed: float, deposition_speed: float, parameters: dict, closure: dict,
                cells: int = 240, observables: Sequence[str] = tuple(OBSERVABLES),
                progress: Callable[[str], None] = print) -> list[float]:
    """One job's twin at one pair of rates: its measures in the order of ``observables`` (NaN
    where it has none, all NaN if it failed numerically, which ``progress`` reports)."""
    from continuum.core.solver import solve
    from continuum.errors import NumericalFailure
    from workflows.collapse import continuum_twin, twin_measures

    t_end = max(0.5, 2.0 * (job.get("kinetic_rest_after_s") or 0.5))
    case = continuum_twin(job, {**parameters, "erosion_speed": float(erosion_speed),
                                "deposition_speed": float(deposition_speed)}, closure, cells=cells, t_end=t_end)
    try:
        m = twin_measures(solve(case), job["diameter"], closure.get("phi", 16.7), case.closure.rho_s)
    except NumericalFailure as exc:
        progress(f"twin of {job['job']} at v_e {erosion_speed:g}, v_d {deposition_speed:g} m/s failed: {exc}")
        return [math.nan] * len(observables)
    return [_positive(m[OBSERVABLES[o][1]]) for o in observables]


class _Surrogate:
    """ln m_jo over (ln v_e, ln v_d) for the usable (job, observable) pairs: smoothing bicubic
    splines through the tabulated twin (its measures are quantised by the twin's cells)."""

    def __init__(self, table, ve, vd, usable, smoothing):
        from scipy.interpolate import RectBivariateSpline

        self.x, self.y = np.log(ve), np.log(vd)
        self.splines = []
        for j, o in usable:
            z = np.log(table[j, o])
            # s: the squared residual the spline may leave, smoothing * (its points) * a relative
            # 1e-2 squared (about a cell of the twin's runout); the default 0.1 leaves at most
            # about 0.3 % rms, enough to step over the cells' quantisation without bending the law
            self.splines.append(RectBivariateSpline(self.x, self.y, z, kx=3, ky=3,
                                                    s=smoothing * z.size * 1e-4))

    def values(self, p):
        return np.array([float(s.ev(p[0], p[1])) for s in self.splines])

    def jacobian(self, p):
        return np.array([[float(s.ev(p[0], p[1], dx=1)), float(s.ev(p[0], p[1], dy=1))] for s in self.splines])


def fit_rates(table: np.ndarray, observed: np.ndarray, erosion_speeds, deposition_speeds,
              observables: Sequence[str], fitted: Sequence[str] = FITTED, smoothing: float = 0.1,
              confidence: float = 0.95) -> dict:
    """v_e and v_d (m/s) from the DEM's measures ``observed`` (jobs, observables) and the twin's
    ``table`` (jobs, observables, erosion speeds, deposition speeds) over the ``fitted``
    observables. Pairs with a missing DEM value or a twin value missing anywhere on the grid are
    left out and listed. Returns the rates with their intervals, the covariance of
    (ln v_e, ln v_d), s, the residuals per observable and the prediction of the others."""
    from scipy.optimize import least_squares

    ve, vd = np.asarray(erosion_speeds, float), np.asarray(deposition_speeds, float)
    observables = list(observables)
    for o in fitted:
        if o not in observables:
            raise ValueError(f"fitted: {o!r} is not among the tabulated observables {observables}")
    fit_idx = [observables.index(o) for o in fitted]
    usable, left_out = [], []
    for j in range(table.shape[0]):
        for o in range(table.shape[1]):
            if not np.isfinite(observed[j, o]):
                left_out.append((j, observables[o], "no DEM value"))
            elif not np.all(np.isfinite(table[j, o])):
                left_out.append((j, observables[o], "the twin has no value somewhere on the grid"))
            else:
                usable.append((j, o))
    surrogate = _Surrogate(table, ve, vd, usable, smoothing)
    y = np.log(np.array([observed[j, o] for j, o in usable]))
    in_fit = np.array([o in fit_idx for _, o in usable])
    n, p = int(in_fit.sum()), 2
    dof = n - p
    if dof < 1:
        return {"converged": False, "reason": f"{n} usable measures for 2 rates: need at least 3",
                "left_out": left_out}

    def residuals(q):
        return (surrogate.values(q) - y)[in_fit]

    def jac(q):
        return surrogate.jacobian(q)[in_fit]

    lo, hi = np.array([surrogate.x[0], surrogate.y[0]]), np.array([surrogate.x[-1], surrogate.y[-1]])
    # start from the grid's best node (the twin's measures may have several local minima)
    nodes = [(a, b) for a in range(ve.size) for b in range(vd.size)]
    best = min(nodes, key=lambda ab: np.sum((surrogate.values((surrogate.x[ab[0]], surrogate.y[ab[1]])) - y)[in_fit] ** 2))
    start = np.array([surrogate.x[best[0]], surrogate.y[best[1]]])
    sol = least_squares(residuals, start, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0)
    q = sol.x
    r = residuals(q)
    ssr = float(r @ r)
    s2 = ssr / dof
    J = jac(q)
    on_edge = [name for name, v, a, b in (("v_e", q[0], lo[0], hi[0]), ("v_d", q[1], lo[1], hi[1]))
               if min(v - a, b - v) < 1e-3 * (b - a)]
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return {"converged": False, "reason": "the twin's measures do not depend on both rates here "
                "(singular J^T J)", "left_out": left_out}
    tq = t_quantile(dof, confidence)
    se = np.sqrt(np.diag(cov))
    rates = {}
    for k, name in enumerate(("erosion_speed", "deposition_speed")):
        rates[name] = {"value_m_s": float(math.exp(q[k])), "ln_value": float(q[k]), "ln_stderr": float(se[k]),
                       "interval_m_s": [float(math.exp(q[k] - tq * se[k])), float(math.exp(q[k] + tq * se[k]))],
                       "grid_m_s": [float(math.exp(lo[k])), float(math.exp(hi[k]))]}
    predicted = surrogate.values(q)
    per_observable = {}
    for o_name in observables:
        o = observables.index(o_name)
        sel = np.array([oo == o for _, oo in usable])
        if sel.any():
            lr = predicted[sel] - y[sel]
            per_observable[o_name] = {"fitted": o_name in fitted, "n": int(sel.sum()),
                                      "mean_log_ratio": float(lr.mean()),
                                      "twin_over_dem_mean": float(math.exp(lr.mean())),
                                      "rms_log_ratio": float(math.sqrt(np.mean(lr ** 2)))}
    return {"converged": bool(sol.success), "n": n, "dof": dof, "t_quantile": tq, "confidence": confidence,
            "rates": rates, "covariance_ln": cov.tolist(),
            "correlation": float(cov[0, 1] / (se[0] * se[1])) if se[0] > 0 and se[1] > 0 else None,
            "residual_std_log": float(math.sqrt(s2)), "on_grid_edge": on_edge,
            "per_observable": per_observable,
            "pairs": [{"job": j, "observable": observables[o], "dem": float(observed[j, o]),
                       "twin": float(math.exp(v)), "fitted": bool(f)}
                      for (j, o), v, f in zip(usable, predicted, in_fit)],
            "left_out": [{"job": j, "observable": o, "reason": why} for j, o, why in left_out]}


def leave_one_out(table: np.ndarray, observed: np.ndarray, erosion_speeds, deposition_speeds,
                  observables: Sequence[str], fitted: Sequence[str] = FITTED) -> list[dict]:
    """The calibration's test on data it has not seen: per job, the rates fitted to the other
    jobs and the twin's measures of the left-out job at those rates against the DEM's (the
    interpolated table's), {"job", "rates_m_s", "twin_over_dem": {observable: ratio}}."""
    from scipy.interpolate import RectBivariateSpline

    x, y = np.log(erosion_speeds), np.log(deposition_speeds)
    rows = []
    for j in range(table.shape[0]):
        keep = [k for k in range(table.shape[0]) if k != j]
        fit = fit_rates(table[keep], observed[keep], erosion_speeds, deposition_speeds, observables, fitted)
        if not fit.get("converged"):
            rows.append({"job": j, "reason": fit.get("reason")})
            continue
        q = [fit["rates"][k]["ln_value"] for k in ("erosion_speed", "deposition_speed")]
        ratios = {}
        for o, name in enumerate(observables):
            if np.isfinite(observed[j, o]) and np.all(np.isfinite(table[j, o])):
                spline = RectBivariateSpline(x, y, np.log(table[j, o]), kx=3, ky=3)
                ratios[name] = float(math.exp(float(spline.ev(*q))) / observed[j, o])
        rows.append({"job": j, "rates_m_s": [float(math.exp(v)) for v in q],
                     "intervals_m_s": [fit["rates"][k]["interval_m_s"] for k in ("erosion_speed", "deposition_speed")],
                     "twin_over_dem": ratios})
    return rows


def calibrate(collapse_files: Sequence, erosion_speeds, deposition_speeds, parameters: dict, closure: dict,
              cells: int = 240, fitted: Sequence[str] = FITTED, table: np.ndarray | None = None,
              exclude: Sequence[str] = (), progress: Callable[[str], None] = print) -> dict:
    """The whole calibration: the jobs of each ``collapse.json`` (of ``granflow campaign collapse``),
    their twins on the grid (or ``table`` from an earlier run on the same files and grid), the
    fit, and a direct twin run per job at the fitted rates against the spline's prediction.
    Jobs whose ids are in ``exclude`` are left out of the fit (and of a given table)."""
    import json
    from pathlib import Path

    jobs = []
    for f in collapse_files:
        entries = json.loads(Path(f).read_text())["jobs"]
        if not entries:
            raise ValueError(f"collapse file {f}: no analysed jobs")
        jobs += [{**e, "source": str(f)} for e in entries]
    unknown = sorted(set(exclude) - {job["job"] for job in jobs})
    if unknown:
        raise ValueError(f"exclude: {', '.join(unknown)} is not a job of {', '.join(map(str, collapse_files))}")
    observables = list(OBSERVABLES)
    ve, vd = np.asarray(erosion_speeds, float), np.asarray(deposition_speeds, float)
    if table is not None and table.shape != (len(jobs), len(observables), ve.size, vd.size):
        raise ValueError(f"table: shape {table.shape} is not (jobs, observables, erosion speeds, deposition "
                         f"speeds) = {(len(jobs), len(observables), ve.size, vd.size)}")
    kept = [k for k, job in enumerate(jobs) if job["job"] not in set(exclude)]
    jobs = [jobs[k] for k in kept]
    if table is None:
        table = twin_table(jobs, ve, vd, parameters, closure, cells, observables, progress)
    else:
        table = table[kept]
    observed = dem_values(jobs, observables)
    fit = fit_rates(table, observed, ve, vd, observables, fitted)
    loo = leave_one_out(table, observed, ve, vd, observables, fitted) if len(jobs) >= 3 else []
    out = {"jobs": [{key: job.get(key) for key in ("job", "source", "column_length", "column_bed", "fill_height",
                                                   "bed_depth_d")} |
                    {"height_above_bed_d": job["column"]["height_above_bed_d"],
                     "aspect_ratio": job["column"]["height_above_bed_d"] / (0.5 * job["column_length"])
                     if job.get("column_length") else None}
                    for job in jobs],
           "observables": {o: OBSERVABLES[o][2] for o in observables}, "fitted": list(fitted),
           "parameters": parameters, "closure": closure, "cells": cells, "excluded": list(exclude),
           "erosion_speeds_m_s": ve.tolist(), "deposition_speeds_m_s": vd.tolist(),
           "dem": np.where(np.isfinite(observed), observed, None).tolist(),
           "table": np.where(np.isfinite(table), table, None).tolist(), "fit": fit,
           "leave_one_out": loo}
    if fit.get("converged"):
        v_e, v_d = (fit["rates"][k]["value_m_s"] for k in ("erosion_speed", "deposition_speed"))
        spline = {(p["job"], p["observable"]): p["twin"] for p in fit["pairs"]}
        checks = []
        for j, job in enumerate(jobs):
            direct = twin_values(job, v_e, v_d, parameters, closure, cells, observables, progress)
            for o, value in zip(observables, direct):
                if (j, o) in spline and np.isfinite(value):
                    checks.append({"job": j, "observable": o, "direct": value, "spline": spline[(j, o)],
                                   "spline_over_direct": spline[(j, o)] / value})
        out["check_at_fit"] = checks
    return out


def speed_grid(text: str, name: str) -> np.ndarray:
    """LO:HI:N, geometric, from the command line: N speeds from LO to HI m/s."""
    try:
        lo, hi, n = text.split(":")
        lo, hi, n = float(lo), float(hi), int(n)
    except ValueError:
        raise ValueError(f"{name}: {text!r} is not LO:HI:N (speeds in m/s and a count)") from None
    from continuum.models.registry import EROSION_SPEED_MAX

    if not (0 < lo < hi < EROSION_SPEED_MAX and n >= 4):
        raise ValueError(f"{name}: {text!r} needs 0 < LO < HI < {EROSION_SPEED_MAX:g} m/s (the model's range) "
                         "and N >= 4")
    return np.geomspace(lo, hi, n)
