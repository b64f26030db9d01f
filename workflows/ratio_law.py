"""The wall-to-bulk ratios r_h, r_U, r_C against channel width: a law that levels off.

Why this form. Across the width a wall slows and loosens the flow over a wall
layer of thickness l; beyond it the profile is flat (the bulk). If the profile
approaches its bulk value as u(x) = u_b (1 - a e^(-x/l)) from each wall, its
width average is u_b (1 - 2 a (l/W)(1 - e^(-W/2l))), and the ratio of the mean
to the wall value, r = U / U_wall, is

    r(W) = r_inf (1 - 2 a (l/W)(1 - e^(-W/2l)))    ->    r_inf + b d/W + O(e^(-W/2l))

for W >> l. So the ratio approaches a constant r_inf in d/W, and the finite
channels add a correction that is a power series in d/W as long as W is not
much smaller than l:

    r(W) = r_inf + b1 (d/W) + b2 (d/W)^2        (b2 only with five or more widths)

A term linear in h/d (and in the wall friction) joins when the campaign varies
them; their value at the target is the target's (h/d) or the campaign's most
common one (wall friction). A log law in W never levels off, so it cannot be
extrapolated towards W -> infinity; this one can, and at W -> infinity it gives
r_inf with its own interval.

Statistics. Weighted least squares with the runs' standard errors as weights;
the parameters' covariance is scaled by the reduced chi^2, so intervals use
Student t with the fit's degrees of freedom (n - p). The value at the target
has a confidence interval (the law's mean there) and a prediction interval
(one more run there: adds the residual scatter at a typical run's error).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

LEVEL = 0.95             # two-sided level of every interval
VARIES = 0.05            # a variable varies when its relative range exceeds 5 %
QUADRATIC_MIN_WIDTHS = 5  # distinct widths needed before the (d/W)^2 term is fitted
# the law is rejected by the data when its chi^2 (the runs' own standard errors as weights) is
# this improbable: its intervals, scaled by the reduced chi^2, would still be reported, but they
# describe a form the runs do not follow
REJECT_P = 1e-3


def _distinct(x: np.ndarray, rel: float = 1e-6) -> int:
    xs = np.sort(np.asarray(x, float))
    return int(1 + np.sum(np.diff(xs) > rel * np.maximum(np.abs(xs[1:]), 1e-300))) if xs.size else 0


def _varies(x: np.ndarray) -> bool:
    x = np.asarray(x, float)
    return x.size > 1 and np.ptp(x) > VARIES * max(float(np.mean(np.abs(x))), 1e-300)


def _mode(x: np.ndarray) -> float:
    vals, counts = np.unique(np.round(np.asarray(x, float), 12), return_counts=True)
    return float(vals[np.argmax(counts)])


# how the report writes each term of the law (its coefficient, then its regressor)
TERM_LABELS = {"b_d_over_W": "b1 d/W", "b_d_over_W_sq": "b2 (d/W)^2", "b_h_over_d": "b_h (h/d - h_t/d)",
               "b_wall_friction": "b_mu (mu_w - mu_t)", "b_Fr": "b_Fr (Fr - Fr_t)"}


def design(width_over_d, h_over_d=None, wall_friction=None, *, target_width_over_d: float,
           target_h_over_d: float | None = None, target_wall_friction: float | None = None,
           froude=None, target_froude: float | None = None):
    """Regressor columns, their names and the target row, for what the campaign varied."""
    w = np.asarray(width_over_d, float)
    cols, names, target = [np.ones(w.size)], ["r_inf"], [1.0]
    if _distinct(w) >= 2:
        cols.append(1.0 / w)
        names.append("b_d_over_W")
        target.append(1.0 / target_width_over_d)
        if _distinct(w) >= QUADRATIC_MIN_WIDTHS:
            cols.append(w ** -2.0)
            names.append("b_d_over_W_sq")
            target.append(target_width_over_d ** -2.0)
    if h_over_d is not None and _varies(h_over_d):
        h = np.asarray(h_over_d, float)
        href = float(np.mean(h)) if target_h_over_d is None else float(target_h_over_d)
        cols.append(h - href)       # centred at the target: r_inf is then the value at the target depth
        names.append("b_h_over_d")
        target.append(0.0)
    if wall_friction is not None and _varies(wall_friction):
        mw = np.asarray(wall_friction, float)
        mref = _mode(mw) if target_wall_friction is None else float(target_wall_friction)
        cols.append(mw - mref)
        names.append("b_wall_friction")
        target.append(0.0)
    if froude is not None and _varies(froude):
        # a series whose slope changes with the width (each width where it is steady) changes the
        # Froude number with it; a term linear in Fr, centred at the target's Fr, keeps the two
        # apart (the "fit the ratios against both W/d and Fr")
        fr = np.asarray(froude, float)
        fref = float(np.mean(fr)) if target_froude is None else float(target_froude)
        cols.append(fr - fref)
        names.append("b_Fr")
        target.append(0.0)
    return np.column_stack(cols), names, np.asarray(target)


def fit_ratio(ratio, ratio_stderr, width_over_d, h_over_d=None, wall_friction=None, *, froude=None,
              target_froude: float | None = None,
              target_width_over_d: float, target_h_over_d: float | None = None,
              target_wall_friction: float | None = None, level: float = LEVEL) -> dict:
    """Fit one ratio over the campaign's runs; its value at W -> infinity and at the target.

    Returns a JSON-ready dict: ``converged`` (False with a ``reason`` when the data
    cannot support the law), ``parameters`` (value, stderr, interval), ``covariance``,
    ``dof``, ``r_inf`` and ``at_target`` (value, stderr, confidence and prediction
    intervals), ``extrapolation`` (whether the target lies outside the sampled
    widths and depths, and by what factor), ``residuals``, ``reduced_chi2`` and, with
    standard errors, the chi^2's ``p_value`` and ``rejected`` (p below REJECT_P: the runs do
    not follow the law's form, whatever its scaled intervals say).
    """
    y = np.asarray(ratio, float)
    w = np.asarray(width_over_d, float)
    n = y.size
    sigma = None if ratio_stderr is None else np.asarray(ratio_stderr, float)
    if sigma is not None and not (np.all(np.isfinite(sigma)) and np.all(sigma > 0)):
        sigma = None
    X, names, x0 = design(w, h_over_d, wall_friction, target_width_over_d=target_width_over_d,
                          target_h_over_d=target_h_over_d, target_wall_friction=target_wall_friction,
                          froude=froude, target_froude=target_froude)
    p = X.shape[1]
    out: dict = {"law": " + ".join(["r_inf"] + [TERM_LABELS[k] for k in names[1:]]),
                 "terms": names, "n": int(n), "level": level,
                 "extrapolation": extrapolation(w, h_over_d, target_width_over_d, target_h_over_d)}
    if p < 2:
        return {**out, "converged": False, "reason": "the campaign has one channel width: the law in d/W needs "
                                                     "at least three distinct widths"}
    if n - p < 1:
        return {**out, "converged": False,
                "reason": f"{n} runs for {p} parameters ({', '.join(names)}): needs at least {p + 1}"}
    wt = np.ones(n) if sigma is None else 1.0 / sigma ** 2
    sw = np.sqrt(wt)
    A = X * sw[:, None]
    coef, *_ = np.linalg.lstsq(A, y * sw, rcond=None)
    resid = y - X @ coef
    dof = n - p
    chi2 = float(np.sum(wt * resid ** 2))
    s2 = chi2 / dof
    try:
        cov = np.linalg.inv(A.T @ A) * s2
    except np.linalg.LinAlgError:
        return {**out, "converged": False, "reason": "singular design: the regressors are not independent"}
    t = float(stats.t.ppf(0.5 + level / 2.0, dof))
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    params = {k: {"value": float(v), "stderr": float(s), "interval": [float(v - t * s), float(v + t * s)]}
              for k, v, s in zip(names, coef, se)}
    # The law at W -> infinity: every d/W term vanishes, the other terms are at their target.
    x_inf = x0.copy()
    for k, name in enumerate(names):
        if name.startswith("b_d_over_W"):
            x_inf[k] = 0.0
    typical_var = float(np.median(sigma ** 2)) * s2 if sigma is not None else s2
    p_fit = float(stats.chi2.sf(chi2, dof)) if sigma is not None else None
    out.update({"converged": True, "dof": int(dof), "t_quantile": t, "parameters": params,
                "covariance": cov.tolist(), "reduced_chi2": s2 if sigma is not None else None,
                "p_value": p_fit, "rejected": p_fit is not None and p_fit < REJECT_P,
                "residuals": resid.tolist(), "rms_residual": float(np.sqrt(np.mean(resid ** 2))),
                "r_inf": _at(x_inf, coef, cov, t, typical_var),
                "at_target": _at(x0, coef, cov, t, typical_var)})
    return out


def _at(x0, coef, cov, t, typical_var) -> dict:
    value = float(x0 @ coef)
    var = float(max(x0 @ cov @ x0, 0.0))
    se, pe = math.sqrt(var), math.sqrt(var + typical_var)
    return {"value": value, "stderr": se, "confidence_interval": [value - t * se, value + t * se],
            "prediction_interval": [value - t * pe, value + t * pe]}


def predict(fit: dict, width_over_d) -> np.ndarray:
    """The fitted law over widths (the other terms at their target values), for figures."""
    w = np.asarray(width_over_d, float)
    par = fit["parameters"]
    r = np.full(w.shape, par["r_inf"]["value"])
    if "b_d_over_W" in par:
        r = r + par["b_d_over_W"]["value"] / w
    if "b_d_over_W_sq" in par:
        r = r + par["b_d_over_W_sq"]["value"] / w ** 2
    return r


def confidence_band(fit: dict, width_over_d) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper confidence limits of the law over widths (Student t, the fit's dof)."""
    w = np.asarray(width_over_d, float)
    names = fit["terms"]
    cov = np.asarray(fit["covariance"])
    rows = np.zeros((w.size, len(names)))
    for k, name in enumerate(names):
        rows[:, k] = {"r_inf": 1.0, "b_d_over_W": 1.0 / w, "b_d_over_W_sq": w ** -2.0}.get(name, 0.0)
    half = fit["t_quantile"] * np.sqrt(np.clip(np.einsum("ij,jk,ik->i", rows, cov, rows), 0.0, None))
    mid = predict(fit, w)
    return mid - half, mid + half


def extrapolation(width_over_d, h_over_d, target_width_over_d: float, target_h_over_d: float | None) -> dict:
    """Whether the target lies outside the sampled widths (and depths), and how far (factor 1 = inside)."""
    w = np.asarray(width_over_d, float)
    factors = {"width_over_d": _factor(float(w.min()), float(w.max()), target_width_over_d)}
    if h_over_d is not None and target_h_over_d is not None:
        h = np.asarray(h_over_d, float)
        factors["h_over_d"] = _factor(float(h.min()), float(h.max()), target_h_over_d)
    return {"factor": factors, "outside": any(f > 1.0 for f in factors.values()),
            "sampled_width_over_d": [float(w.min()), float(w.max())]}


def _factor(lo: float, hi: float, target: float, slack: float = 0.02) -> float:
    # 2 % slack: a target at the widest sampled width (133.33 d against 133) is inside
    if target > hi * (1 + slack):
        return target / hi
    if target < lo * (1 - slack):
        return lo / target
    return 1.0
