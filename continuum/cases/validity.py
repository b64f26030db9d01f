"""Did a granular run stay inside the range its closure was calibrated on?

A calibrated closure.json records the h/d, Fr, W/d and slope ranges of its DEM runs
(``validity``). A run's flowing states (cells deeper than one grain and moving faster than
``moving_speed``) over all snapshots are compared with them: h/d and Fr as factors beyond the
range (2.0 = twice the largest calibrated value, or half the smallest), the bed slope in
degrees beyond it. The 1D model has no width, so W/d is not checked.
"""
from __future__ import annotations

import math

import numpy as np

from continuum.cases.solution import Solution


def validity_check(solution: Solution, closure, moving_speed: float = 1e-3) -> dict | None:
    """The run's ranges against ``closure.validity``; None when the closure records none."""
    rng = dict(getattr(closure, "validity", {}) or {})
    if not rng:
        return None
    h, u, zb = (np.asarray(solution.fields[k]) for k in ("h", "U", "z_b"))
    flowing = (h > closure.d) & (np.abs(u) > moving_speed)
    out = {"moving_speed_m_s": moving_speed, "checked": {}, "outside": False}
    if not flowing.any():
        out["note"] = "no flowing state (deeper than d and faster than the moving speed) to check"
        return out
    dx = np.gradient(zb, solution.x, axis=1)
    run = {"h_over_d": (h / closure.d)[flowing],
           "Fr": (np.abs(u) / np.sqrt(closure.g * np.maximum(h, 1e-300)))[flowing],
           "slope_deg": np.degrees(np.arctan(np.abs(dx)))[flowing]}
    times = np.broadcast_to(solution.t[:, None], h.shape)[flowing]
    parts = []
    for key, vals in run.items():
        if key not in rng:
            continue
        lo, hi = rng[key]
        vmin, vmax = float(vals.min()), float(vals.max())
        entry = {"calibrated": [lo, hi], "run": [vmin, vmax]}
        if key == "slope_deg":
            beyond = max(lo - vmin, vmax - hi, 0.0)
            entry["beyond_deg"] = beyond
            text = f"bed slope {vmin:.3g}-{vmax:.3g} deg against {lo:.3g}-{hi:.3g} deg ({beyond:.3g} deg beyond)"
        else:
            low = lo / vmin if vmin < lo and vmin > 0 else (math.inf if vmin < lo else 1.0)
            high = vmax / hi if vmax > hi else 1.0
            beyond = max(low, high)
            entry["beyond_factor"] = beyond
            beyond = 0.0 if beyond == 1.0 else beyond
            text = (f"{key.replace('_over_', '/')} {vmin:.3g}-{vmax:.3g} against {lo:.3g}-{hi:.3g} "
                    f"({'x%.3g' % max(low, high)} beyond)")
        if beyond > 0:
            outside = (vals < lo) | (vals > hi)
            entry["first_time_s"] = float(times[outside].min())
            parts.append(text + f", from t = {entry['first_time_s']:.3g} s")
        entry["outside"] = bool(beyond > 0)
        out["checked"][key] = entry
    out["outside"] = bool(parts)
    if parts:
        out["message"] = ("the run left the closure's validity range (its DEM calibration runs): "
                          + "; ".join(parts))
    return out
