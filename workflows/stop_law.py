"""The stop law of thin layers from a DEM slope scan, in the continuum model's terms.

A layer of thickness h keeps flowing on a slope theta only above theta_stop(h), and thinner
layers need steeper slopes (Pouliquen 1999, on rough inclines):

    tan theta_stop(h) = mu_1 + (mu_2 - mu_1) L / (L + h)

with mu_1 the thick-layer limit, mu_2 the thin-layer limit and L a length of a few grains.
That is the continuum model's depth-dependent dynamic friction (``granular_friction.
sliding_friction``): mu(h) = sin(phi) + (sin(phi_s) - sin(phi)) L / (L + h), whose uniform
layers arrest where tan(slope) < mu(h) (the model's friction is written sin(angle) in its
small-slope form, docs/granular-model.md). So a fitted (mu_1, mu_2, L) gives the case
parameters directly: ``[closure] phi`` = asin(mu_1), ``[parameters] phi_start`` = asin(mu_2),
``[parameters] stop_depth`` = L in grain diameters. (Identifying the thin-layer limit mu_2
with the model's static friction, which also decides when resting material starts, is the
model's choice: one start angle for both.)

Data. A campaign runs layers of several settled depths (``channel.fill_height``, in grain
diameters: the deposit's thickness, Pouliquen's h_stop) on a grid of slopes, each launched
3 deg steeper and then judged at its slope (``dem.simulation.steady``). At each depth the
slopes where the layer arrested lie below theta_stop(h) and those where it kept flowing
(steady, accelerating, or moving without a verdict: not_steady) above it: theta_stop(h) is bracketed between the steepest
arrested slope and the gentlest flowing one. Runs still decelerating at their end decide
nothing and are left out (counted). A depth whose brackets cross (an arrest
steeper than a flow) is refused with its slopes named: the scan cannot tell, re-run it.

Fit. The bracket's mid-point in tan(theta), with the standard deviation of a uniform error
over the bracket, (tan hi - tan lo) / sqrt(12); weighted non-linear least squares
(scipy curve_fit), the covariance scaled by the reduced chi^2, and intervals at the Student-t
level with n - 3 degrees of freedom (at least 4 bracketed depths), taken from the profile of
the chi^2 (``_profile_interval``) rather than linearised: their coverage, measured on synthetic
scans (tests/workflows/test_stop_law.py), is 93-97 % for every parameter.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from scipy import optimize, stats

LEVEL = 0.95
ARRESTED = frozenset({"arrested"})
# still moving at the end of its flow time without a significant deceleration: above theta_stop on
# the protocol's time scale (not_steady: moving, but neither steady nor trending by the test)
FLOWING = frozenset({"steady", "flowing", "accelerating", "not_steady"})
PARAMETERS = ("mu_1", "mu_2", "L")


def stop_law(h, mu_1, mu_2, big_l):
    """tan(theta_stop) of a layer h grain diameters thick."""
    h = np.asarray(h, dtype=float)
    return mu_1 + (mu_2 - mu_1) * big_l / (big_l + h)


def brackets(runs: Iterable[tuple[float, float, str]]) -> dict:
    """{"brackets": [(depth, lo_deg, hi_deg)], "unbracketed": {depth: reason}, "undecided": n}
    from (depth in d, slope in deg, verdict) triples."""
    by_depth: dict[float, tuple[list[float], list[float]]] = {}
    undecided = 0
    for depth, slope, verdict in runs:
        if not (math.isfinite(depth) and depth > 0):
            raise ValueError(f"fill_height = {depth!r} d is not allowed: a layer depth must be positive")
        if not (math.isfinite(slope) and 0 < slope < 90):
            raise ValueError(f"slope = {slope!r} deg is not allowed: expected 0 < slope < 90")
        arrested, flowing = by_depth.setdefault(float(depth), ([], []))
        if verdict in ARRESTED:
            arrested.append(float(slope))
        elif verdict in FLOWING:
            flowing.append(float(slope))
        else:
            undecided += 1
    out, missing = [], {}
    for depth in sorted(by_depth):
        arrested, flowing = by_depth[depth]
        if not arrested or not flowing:
            missing[depth] = ("no arrested run" if not arrested else "no flowing run") + " at this depth"
            continue
        lo, hi = max(arrested), min(flowing)
        if lo >= hi:
            raise ValueError(f"depth {depth:g} d: the layer arrested at {lo:g} deg but flowed at {hi:g} deg; "
                             "the scan cannot bracket theta_stop there (re-run those slopes)")
        out.append((depth, lo, hi))
    return {"brackets": out, "unbracketed": missing, "undecided": undecided}


def fit_stop_law(depth, lo_deg, hi_deg, level: float = LEVEL) -> dict:
    """Fit tan(theta_stop(h)) = mu_1 + (mu_2 - mu_1) L / (L + h) to bracketed stop slopes.

    Returns the parameters, their covariance, intervals at the Student-t level (n - 3 degrees of
    freedom) from the chi^2 profile, and the continuum case parameters phi, phi_start (deg) and
    stop_depth (d) (the images of the parameters' intervals; standard errors by the delta
    method)."""
    h = np.asarray(depth, dtype=float)
    lo = np.tan(np.radians(np.asarray(lo_deg, dtype=float)))
    hi = np.tan(np.radians(np.asarray(hi_deg, dtype=float)))
    n = h.size
    if n < len(PARAMETERS) + 1:
        raise ValueError(f"{n} bracketed depth(s) is not enough: the stop law needs at least "
                         f"{len(PARAMETERS) + 1} (three parameters and one degree of freedom)")
    y = 0.5 * (lo + hi)
    w = 12.0 / (hi - lo) ** 2                      # 1 / sigma^2 of a uniform error over the bracket
    chi2, big_l, mu_1, mu_2 = _best(h, y, w, None, None)
    dof = n - len(PARAMETERS)
    t = float(stats.t.ppf(0.5 + level / 2.0, dof))
    scale = chi2 / dof
    # covariance of the linearised fit, scaled by the reduced chi^2
    g = big_l / (big_l + h)
    jac = np.column_stack([1.0 - g, g, (mu_2 - mu_1) * h / (big_l + h) ** 2])
    try:
        pcov = np.linalg.inv(jac.T @ (w[:, None] * jac)) * scale
    except np.linalg.LinAlgError:
        pcov = np.full((3, 3), np.nan)
    if not np.all(np.isfinite(pcov)):
        raise RuntimeError(f"the stop-law fit is degenerate on {n} depths (depths {h.tolist()}): "
                           "its covariance is not finite; add depths where the stop slope changes")
    best = (mu_1, mu_2, big_l)
    se = np.sqrt(np.diag(pcov))
    params = {k: {"value": float(best[i]), "stderr": float(se[i]),
                  "interval": _profile_interval(h, y, w, best, se, i, chi2, scale * t * t)}
              for i, k in enumerate(PARAMETERS)}
    model = {}
    for name, key in (("phi_deg", "mu_1"), ("phi_start_deg", "mu_2")):
        mu = params[key]["value"]
        if not 0.0 < mu < 1.0:
            model[name] = {"value": None, "reason": f"{key} = {mu:.4g} has no angle (asin needs 0 < mu < 1)"}
            continue
        value = math.degrees(math.asin(mu))
        s = math.degrees(params[key]["stderr"] / math.sqrt(1.0 - mu * mu))
        # asin is monotone: the angle's interval is the image of the parameter's interval
        a, b = (math.degrees(math.asin(min(max(v, 0.0), 1.0))) for v in params[key]["interval"])
        model[name] = {"value": value, "stderr": s, "interval": [a, b]}
    model["stop_depth_d"] = dict(params["L"])
    return {
        "law": "tan(theta_stop) = mu_1 + (mu_2 - mu_1) L / (L + h), h and L in grain diameters",
        "parameters": params,
        "covariance": {"names": list(PARAMETERS), "matrix": pcov.tolist()},
        "dof": dof, "level": level, "t": t, "reduced_chi2": scale,
        "depth_d": h.tolist(), "lo_deg": list(map(float, lo_deg)), "hi_deg": list(map(float, hi_deg)),
        "model_parameters": model,
    }


# L is searched on a log grid, then refined: for a given L the law is linear in (mu_1, mu_2),
# so every fit here is a one-dimensional search over L with weighted linear least squares
# inside (a global minimum, no starting guess).
L_RANGE = (1e-2, 1e3)
L_GRID = np.geomspace(*L_RANGE, 241)


def _chi2_over(h, y, w, big_l, fixed, value):
    """(chi^2, mu_1, mu_2) for each L of the array big_l, the mus by weighted linear least
    squares; fixed = None, 0 (mu_1 = value) or 1 (mu_2 = value)."""
    g = big_l[:, None] / (big_l[:, None] + h[None, :])      # (L, depth)
    a, b = 1.0 - g, g
    if fixed is None:
        saa, sab, sbb = (w * a * a).sum(1), (w * a * b).sum(1), (w * b * b).sum(1)
        say, sby = (w * a * y).sum(1), (w * b * y).sum(1)
        det = saa * sbb - sab * sab
        with np.errstate(divide="ignore", invalid="ignore"):
            m1 = (sbb * say - sab * sby) / det
            m2 = (saa * sby - sab * say) / det
    elif fixed == 0:
        m1 = np.full(big_l.size, value)
        m2 = (w * b * (y - value * a)).sum(1) / (w * b * b).sum(1)
    else:
        m2 = np.full(big_l.size, value)
        m1 = (w * a * (y - value * b)).sum(1) / (w * a * a).sum(1)
    r = y[None, :] - m1[:, None] * a - m2[:, None] * b
    chi2 = (w * r * r).sum(1)
    return np.where(np.isfinite(chi2), chi2, np.inf), m1, m2


def _best(h, y, w, fixed, value):
    """(chi^2, L, mu_1, mu_2) minimised over L (and the free mus)."""
    chi2, _, _ = _chi2_over(h, y, w, L_GRID, fixed, value)
    k = int(np.argmin(chi2))
    lo, hi = math.log(L_GRID[max(k - 1, 0)]), math.log(L_GRID[min(k + 1, L_GRID.size - 1)])
    res = optimize.minimize_scalar(lambda s: _chi2_over(h, y, w, np.array([math.exp(s)]), fixed, value)[0][0],
                                   bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    big_l = float(math.exp(res.x))
    c, m1, m2 = _chi2_over(h, y, w, np.array([big_l]), fixed, value)
    if c[0] > chi2[k]:
        big_l = float(L_GRID[k])
        c, m1, m2 = _chi2_over(h, y, w, np.array([big_l]), fixed, value)
    return float(c[0]), big_l, float(m1[0]), float(m2[0])


def _profile_interval(h, y, w, best, se, i, chi2, threshold) -> list[float]:
    """The profile interval of parameter i: where the chi^2 minimised over the other two
    parameters with parameter i fixed exceeds the best fit's by t^2 times the reduced chi^2
    (the F-test form of the Student-t interval, which it equals for a linear model). The
    thin-layer limit mu_2 is extrapolated from the thinnest depths through L, and its
    linearised (Wald) interval covered the truth in only 87-92 % of synthetic scans; the
    profile follows the fit's curvature (93-97 % for every parameter)."""
    if i == 2:
        def excess(v):
            if v <= 0.0:
                return math.inf
            return float(_chi2_over(h, y, w, np.array([v]), None, None)[0][0]) - chi2 - threshold
        limits = L_RANGE
    else:
        def excess(v):
            return _best(h, y, w, i, v)[0] - chi2 - threshold
        limits = (-math.inf, math.inf)
    ends = []
    if not excess(best[i]) < 0.0:
        return [float(best[i]), float(best[i])]     # a perfect fit (chi^2 = 0): nothing to widen
    for direction, limit in ((-1.0, limits[0]), (1.0, limits[1])):
        step = max(se[i], 1e-6 * max(abs(best[i]), 1.0))
        inner, outer = best[i], best[i] + direction * step
        while True:
            if (outer - limit) * direction >= 0.0:
                outer = None
                break
            if excess(outer) >= 0.0:
                break
            inner, step = outer, 2.0 * step
            outer = best[i] + direction * step
        if outer is None:
            ends.append(float(limit))        # the data do not bound it on this side
            continue
        ends.append(float(optimize.brentq(excess, inner, outer, xtol=1e-9 * max(abs(best[i]), 1.0))))
    return ends


def stop_law_from_results(df) -> dict:
    """``fit_stop_law`` on a campaign's results table (``workflows.results.read_results``): each
    job's settled depth (scene.channel.fill_height), slope and run verdict. An arrested run has
    no flow to sample: the shipped scan lists its verdicts in ``[campaign] verdicts_done``, so such
    a job is done with its verdict; a campaign without that lists it as failed ("run verdict
    'arrested': ...") with the verdict kept, which counts here the same. Jobs without a verdict
    (killed, crashed) are counted and left out."""
    verdict = df["verdict"].fillna("").astype(str)
    judged = verdict.isin(ARRESTED | FLOWING | {"decelerating"})
    use = df[judged]
    runs = zip(use["scene.channel.fill_height"].astype(float), use["scene.channel.slope"].astype(float),
               verdict[judged])
    b = brackets(runs)
    if not b["brackets"]:
        raise ValueError(f"no depth of the campaign is bracketed ({int(judged.sum())} judged jobs of {len(df)}): "
                         + "; ".join(f"{d:g} d: {r}" for d, r in b["unbracketed"].items()))
    depth, lo, hi = (list(c) for c in zip(*b["brackets"]))
    fit = fit_stop_law(depth, lo, hi)
    fit["unbracketed"] = {f"{d:g}": r for d, r in b["unbracketed"].items()}
    fit["undecided_runs"] = b["undecided"]
    fit["jobs_without_verdict"] = int((~judged).sum())
    return fit


def stop_law_from_folders(folders) -> dict:
    """``stop_law_from_results`` over several folders fitted together: campaign folders (their
    results.h5) or shipped data folders (their results.csv), e.g. a scan and its extension that
    were shipped apart. A job id in more than one folder counts once (the first folder's row)."""
    import pandas as pd

    from workflows.results import read_results

    tables = []
    for folder in map(Path, folders):
        if (folder / "results.h5").is_file():
            tables.append(read_results(folder))
        elif (folder / "results.csv").is_file():
            tables.append(pd.read_csv(folder / "results.csv"))
        else:
            raise ValueError(f"DIR = {str(folder)!r} has neither results.h5 nor results.csv (a campaign or "
                             "shipped data folder)")
    df = pd.concat(tables, ignore_index=True)
    if "job" in df:
        df = df.drop_duplicates(subset="job", keep="first")
    fit = stop_law_from_results(df.reset_index(drop=True))
    fit["folders"] = [str(f) for f in folders]
    return fit
