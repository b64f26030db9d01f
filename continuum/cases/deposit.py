"""What a granular run left behind: when it came to rest, the deposit's surface slope, how far
the material moved, how deep the bed was eroded. Computed from the Solution's snapshots alone.

    summary = deposit_summary(solution, phi_deg=20.0)

Lengths in m, angles in degrees, times in s. The slope is a least-squares line through the
surface where it changed by more than ``tolerance`` (the ramp of a collapse, the flank of a
failed pile); its uncertainty is the fit's standard error.
"""
from __future__ import annotations

import math

import numpy as np

from continuum.cases.solution import Solution


def _at_rest_from(t: np.ndarray, speed: np.ndarray, rest_speed: float) -> float | None:
    """Earliest snapshot time from which every later snapshot is slower than rest_speed."""
    moving = np.nonzero(speed >= rest_speed)[0]
    if moving.size == 0:
        return float(t[0])
    last = moving[-1]
    return float(t[last + 1]) if last + 1 < t.size else None


def _line_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(slope, its standard error) of the least-squares line."""
    a = np.vstack([x, np.ones_like(x)]).T
    coef, res, *_ = np.linalg.lstsq(a, y, rcond=None)
    dof = x.size - 2
    if dof <= 0:
        return float(coef[0]), float("nan")
    resid = y - a @ coef
    s2 = float(resid @ resid) / dof
    return float(coef[0]), math.sqrt(s2 / float(((x - x.mean()) ** 2).sum()))


def deposit_summary(solution: Solution, phi_deg: float, rest_speed: float = 1e-6,
                    tolerance: float = 1e-3) -> dict:
    f, x, t = solution.fields, solution.x, solution.t
    eta0, eta = f["eta"][0], f["eta"][-1]
    speed = np.abs(f["U"]).max(axis=1)
    changed = np.abs(eta - eta0) > tolerance
    out = {
        "friction_angle_deg": phi_deg,
        "at_rest_from_s": _at_rest_from(t, speed, rest_speed),
        "rest_speed_m_s": rest_speed,
        "largest_final_speed_m_s": float(speed[-1]),
        "largest_speed_m_s": float(speed.max()),
        "largest_erosion_m": float((f["z_b"][0] - f["z_b"]).max()),
        "largest_flowing_depth_m": float(f["h"].max()),
        "mixture_volume_removed_m3": float(solution.removed_volume),
        "solid_mass_relative_error": float(solution.conservation_error.get("Q1", float("nan"))),
    }
    if changed.sum() >= 3:
        xs = x[changed]
        out["moved_from_m"], out["moved_to_m"] = float(xs.min()), float(xs.max())
        # the surface where it changed: one side of a ramp or each flank of a pile, fitted apart
        slopes = []
        for side in (xs <= np.median(xs), xs > np.median(xs)):
            sel = np.zeros_like(changed)
            sel[np.nonzero(changed)[0][side]] = True
            if sel.sum() >= 3:
                s, se = _line_fit(x[sel], eta[sel])
                slopes.append((abs(s), se))
        if slopes:
            s = float(np.mean([v for v, _ in slopes]))
            se = float(math.sqrt(sum(e * e for _, e in slopes)) / len(slopes))
            out["deposit_slope_deg"] = math.degrees(math.atan(s))
            out["deposit_slope_stderr_deg"] = math.degrees(se / (1.0 + s * s))
            out["deposit_slope_over_friction"] = out["deposit_slope_deg"] / phi_deg
    return out
