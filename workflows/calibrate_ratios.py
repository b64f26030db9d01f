"""The wall-to-bulk ratios r_h, r_U, r_C over a campaign, at a target channel.

Each ratio is fitted against width with the saturating law of workflows/ratio_law.py,
r(W) = r_inf + b1 d/W [+ b2 (d/W)^2], plus h/d and wall-friction terms where the campaign
varied them: a law that levels off as W grows, so r_inf (W -> infinity) and the value at
the target are meaningful even beyond the widest run. The value at the target carries a
Student-t confidence interval (the law's mean there) and a prediction interval (one more
run there) with the fit's dof, and passes the quality gate or is marked not fitted. A
target outside the sampled widths (or depths) is flagged as an extrapolation, with how far.
"""
from __future__ import annotations

import numpy as np

from workflows import ratio_law
from workflows.fits import mean_spread
from workflows.quality_gate import check

LAW = "r(W) = r_inf + b1 d/W + b2 (d/W)^2 (b2 with >= 5 widths) [+ b_h (h/d - target) + b_mu (mu_w - mode)]"


def _column(runs, name):
    return runs[name].to_numpy(dtype=float) if name in runs else None


def _sigma(runs, r):
    e = _column(runs, f"{r}_stderr")
    return e if e is not None and np.all(np.isfinite(e)) and np.all(e > 0) else None


def ratio_trends(runs, d: float, target_w_d: float, target_h_d: float) -> dict:
    w_d = _column(runs, "scene.channel.width")
    h_d = _column(runs, "h_mean") / d
    out = {"target": {"width_over_d": target_w_d, "h_over_d": target_h_d, "width_m": target_w_d * d},
           "sampled": {"width_over_d": [float(w_d.min()), float(w_d.max())],
                       "h_over_d": [float(h_d.min()), float(h_d.max())]},
           "law": LAW}
    for r in ("r_h", "r_U", "r_C"):
        y = _column(runs, r)
        fit = ratio_law.fit_ratio(y, _sigma(runs, r), w_d, h_d, _column(runs, "scene.walls.friction"),
                                  target_width_over_d=target_w_d, target_h_over_d=target_h_d)
        entry = {"fit": fit, "mean": mean_spread(y)}
        ext = fit["extrapolation"]
        if fit["converged"]:
            at = fit["at_target"]
            reason = check(r, at["value"], at["stderr"], fit["dof"], allowed=lambda v: v > 0, allowed_text="> 0")
            entry["r_inf"] = fit["r_inf"]
            entry["extrapolation"] = {"value": at["value"], "stderr": at["stderr"], "dof": fit["dof"],
                                      "ci95": at["confidence_interval"],
                                      "confidence_interval": at["confidence_interval"],
                                      "prediction_interval": at["prediction_interval"],
                                      "fitted": reason is None, "reason": reason, "constrained": True,
                                      "outside": ext["outside"], "note": _ratio_note(ext)}
        else:
            entry["extrapolation"] = {"value": None, "stderr": None, "constrained": False, "fitted": False,
                                      "outside": ext["outside"], "reason": fit["reason"], "note": fit["reason"]}
        out[r] = entry
    out["terms"] = out["r_U"]["fit"]["terms"]
    out["extrapolation_factor"] = out["r_U"]["fit"]["extrapolation"]["factor"]
    return out


def _ratio_note(ext: dict) -> str:
    far = {k: f for k, f in ext["factor"].items() if f > 1.0}
    if far:
        return ("extrapolated " + ", ".join(f"{f:.1f}x beyond the sampled {k}" for k, f in far.items())
                + ": the interval covers the fit, not the law's form that far out")
    return "within the campaign's range"
