"""The wall-to-bulk ratios r_h, r_U, r_C over a campaign, extrapolated to a target channel.

r = b0 + b1 ln(W/d) + b2 ln(h/d), with a term only for what the campaign varied by more
than ``VARIES`` and at least ``MIN_DOF`` degrees of freedom kept; the value at the target
carries a prediction stderr (parameter covariance plus the residual variance SSR/dof) and
a Student-t 95 % interval with the fit's dof, and passes the quality gate or is marked not
fitted. When the target lies along a direction the campaign did not vary, the value is
flagged "not constrained".
"""
from __future__ import annotations

import math

import numpy as np

from workflows.fits import linear_fit, mean_spread, prediction
from workflows.quality_gate import MIN_DOF, check

VARIES = 0.05                  # a regressor "varies" when its log range exceeds this (5 %)


def ratio_trends(runs, d: float, target_w_d: float, target_h_d: float) -> dict:
    w_d = runs["scene.channel.width"].to_numpy(dtype=float)
    h_d = runs["h_mean"].to_numpy(dtype=float) / d
    regressors = {"ln_width_over_d": (np.log(w_d), math.log(target_w_d)),
                  "ln_h_over_d": (np.log(h_d), math.log(target_h_d))}
    used = [k for k, (x, _) in regressors.items() if np.ptp(x) > VARIES]
    out = {"target": {"width_over_d": target_w_d, "h_over_d": target_h_d, "width_m": target_w_d * d},
           "sampled": {"width_over_d": [float(w_d.min()), float(w_d.max())],
                       "h_over_d": [float(h_d.min()), float(h_d.max())]},
           "terms": used}
    unconstrained = [k for k in regressors if k not in used and abs(regressors[k][1] - float(np.mean(regressors[k][0])))
                     > VARIES]
    n = len(runs)
    while used and n - (len(used) + 1) < MIN_DOF:       # keep MIN_DOF degrees of freedom for the interval
        unconstrained.append(used.pop())
    # How far beyond the sampled range the target lies, per variable (1 = inside it).
    factors = {}
    for key, (x, xt) in regressors.items():
        lo, hi = float(np.exp(x.min())), float(np.exp(x.max()))
        t = math.exp(xt)
        factors[key.replace("ln_", "")] = t / hi if t > hi else (lo / t if t < lo else 1.0)
    out["extrapolation_factor"] = factors
    far = {k: f for k, f in factors.items() if f > 1.5 and f"ln_{k}" in used}
    for r in ("r_h", "r_U", "r_C"):
        y = runs[r].to_numpy(dtype=float)
        col = f"{r}_stderr"
        e = runs[col].to_numpy(dtype=float) if col in runs else None
        sigma = e if e is not None and np.all(np.isfinite(e)) and np.all(e > 0) else None
        X = np.column_stack([np.ones(n)] + [regressors[k][0] for k in used])
        fit = linear_fit(X, y, sigma, names=["b0"] + [f"b_{k}" for k in used])
        entry = {"fit": fit, "mean": mean_spread(y)}
        if fit["converged"]:
            xt = np.array([1.0] + [regressors[k][1] for k in used])
            val, se, se_par = prediction(fit, xt)
            tq = fit["t95"]
            reason = check(r, val, se, fit["dof"], allowed=lambda v: v > 0, allowed_text="> 0")
            entry["extrapolation"] = {"value": val, "stderr": se, "stderr_parameters": se_par, "dof": fit["dof"],
                                      "ci95": [val - tq * se, val + tq * se], "fitted": reason is None,
                                      "reason": reason, "constrained": not unconstrained,
                                      "note": _ratio_note(unconstrained, far)}
        else:
            entry["extrapolation"] = {"value": None, "stderr": None, "constrained": False, "fitted": False,
                                      "reason": fit["reason"], "note": fit["reason"]}
        out[r] = entry
    return out


def _ratio_note(unconstrained, far) -> str:
    if unconstrained:
        return ("not constrained: the campaign did not vary " + ", ".join(k.replace("ln_", "") for k in unconstrained)
                + " enough to fit its term; the value assumes no dependence on it")
    if far:
        return ("extrapolated " + ", ".join(f"{f:.1f}x beyond the sampled {k}" for k, f in far.items())
                + ": the log-linear trend is an assumption that far out; the stderr covers only the fit")
    return "within the campaign's range"
