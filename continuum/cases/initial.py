"""Initial conditions a case can name, per model: ``kind -> f(x, table, params) -> primitive arrays``.

Each function reads its own keys from the case's ``[initial]`` table and
returns primitive fields on the cell centres x.
"""
from __future__ import annotations

import math
from typing import Callable, Mapping

import numpy as np

from continuum.errors import CaseError


def _number(table: Mapping, key: str, default=None) -> float:
    if key not in table:
        if default is None:
            raise CaseError(f"initial.{key} is missing; it is required for kind = {table.get('kind')!r}")
        return float(default)
    value = table[key]
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise CaseError(f"initial.{key} = {value!r} must be a finite number")
    return float(value)


def _state(table: Mapping, side: str, names: tuple[str, ...]) -> dict:
    if side not in table or not isinstance(table[side], Mapping):
        raise CaseError(f"initial.{side} is missing; give a table with {', '.join(names)}")
    state = table[side]
    unknown = set(state) - set(names)
    if unknown:
        raise CaseError(
            f"initial.{side}.{sorted(unknown)[0]} is not a state variable; allowed: {', '.join(names)}"
        )
    return {n: _number(state, n, 0.0 if n != names[0] else None) for n in names}


def sw_riemann(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    names = ("h", "u", "b")
    x0 = _number(table, "x0", 0.0)
    left = _state(table, "left", names)
    right = _state(table, "right", names)
    side = x < x0
    return {n: np.where(side, left[n], right[n]) for n in names}


def leveque_bed(x: np.ndarray) -> np.ndarray:
    """The smooth bump of LeVeque (1998) on [0, 2]: 0.25 (cos(10 pi (x - 1.5)) + 1) on [1.4, 1.6]."""
    return np.where(np.abs(x - 1.5) <= 0.1, 0.25 * (np.cos(10 * np.pi * (x - 1.5)) + 1.0), 0.0)


def sw_leveque(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    eps = _number(table, "epsilon", 0.2)
    eta0 = _number(table, "eta", 1.0)
    b = leveque_bed(x)
    eta = np.where((x >= 1.1) & (x <= 1.2), eta0 + eps, eta0)
    return {"h": eta - b, "u": np.zeros_like(x), "b": b}


def simple_wave_initial(x: np.ndarray, h0: float, amplitude: float, length: float, g: float):
    """A right-going simple wave: u - 2 sqrt(g h) is uniform, so the solution stays
    smooth (and exactly computable by characteristics) until it breaks."""
    h = h0 * (1.0 + amplitude * np.sin(2 * np.pi * x / length))
    u = 2.0 * (np.sqrt(g * h) - np.sqrt(g * h0))
    return h, u


def sw_simple_wave(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    h0 = _number(table, "h0", 1.0)
    amp = _number(table, "amplitude", 0.1)
    length = _number(table, "length", 1.0)
    h, u = simple_wave_initial(x, h0, amp, length, params["g"])
    return {"h": h, "u": u, "b": np.zeros_like(x)}


def swashes_bump_bed(x: np.ndarray) -> np.ndarray:
    """The bump of the SWASHES bump cases (Delestre et al. 2013) on [0, 25] m: max(0, 0.2 - 0.05 (x - 10)^2)."""
    return np.maximum(0.0, 0.2 - 0.05 * (x - 10.0) ** 2)


def sw_lake_bump(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    """A lake at rest at level eta over the SWASHES bump (eta = 0.1 m: the bump emerges)."""
    eta = _number(table, "eta", 0.1)
    b = swashes_bump_bed(x)
    return {"h": np.maximum(eta - b, 0.0), "u": np.zeros_like(x), "b": b}


def thacker_state(x: np.ndarray, t: float, g: float, h0: float = 0.5, a: float = 1.0, length: float = 4.0,
                  amplitude: float = 0.5):
    """Thacker's (1981) planar free surface oscillating in the parabolic bowl
    b = h0 ((x - L/2)^2 / a^2 - 1): the water body keeps its shape and slides as a whole,
    its centre at X_c(t) = -amplitude cos(omega t) from the bowl's axis, omega = sqrt(2 g h0) / a,
    with the uniform velocity dX_c/dt where wet. Returns (h, u, b); the defaults are SWASHES's."""
    omega = math.sqrt(2.0 * g * h0) / a
    xs = x - 0.5 * length
    centre = -amplitude * math.cos(omega * t)
    b = h0 * (xs * xs / (a * a) - 1.0)
    h = np.maximum(h0 * (1.0 - (xs - centre) ** 2 / (a * a)), 0.0)
    u = np.where(h > 0.0, amplitude * omega * math.sin(omega * t), 0.0)
    return h, u, b


def sw_thacker(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    h, u, b = thacker_state(x, 0.0, params["g"], _number(table, "h0", 0.5), _number(table, "a", 1.0),
                            _number(table, "length", 4.0), _number(table, "amplitude", 0.5))
    return {"h": h, "u": u, "b": b}


def sw_profile(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    """h, u (or the discharge Q = B h u through the whole section) and b as numbers or
    piecewise-linear [[x, value], ...] tables (continuum.cases.geometry), sampled at the cell
    centres; with ``eta`` instead of h, h = max(eta - b, 0)."""
    from continuum.cases.geometry import Profile

    lo, hi = float(x[0]), float(x[-1])

    def field(name, default=None):
        if name not in table:
            if default is None:
                raise CaseError(f"initial.{name} is missing; it is required for kind = 'profile'")
            return np.full_like(x, default)
        return Profile.parse(table[name], f"initial.{name}", lo, hi).at(x)

    if ("h" in table) == ("eta" in table):
        raise CaseError("initial: give exactly one of h and eta for kind = 'profile'")
    if "u" in table and "discharge" in table:
        raise CaseError("initial: give u or discharge for kind = 'profile', not both")
    b = field("b", 0.0)
    h = field("h") if "h" in table else np.maximum(field("eta") - b, 0.0)
    if "discharge" in table:
        width = np.asarray(params.get("width", 1.0), dtype=np.float64) * np.ones_like(x)
        u = np.where(h > 0, field("discharge") / (width * np.where(h > 0, h, 1.0)), 0.0)
    else:
        u = field("u", 0.0)
    return {"h": h, "u": u, "b": b}


INITIAL_KINDS: dict[str, dict[str, Callable]] = {
    "shallow_water": {"riemann": sw_riemann, "leveque": sw_leveque, "simple_wave": sw_simple_wave,
                      "lake_bump": sw_lake_bump, "thacker": sw_thacker, "profile": sw_profile},
}


# --- granular mobile bed ------------------------------------------------------
# Primitive states (h, U, z_b, optional C). A state with U = 0 is at rest and is
# stored as the resting layer under the same free surface (models._gr_to_conserved).
# Without C the closure gives it: C = C* E1 / (E1 + alpha(C) Fr d / h).

_GR_NAMES = ("h", "U", "z_b", "C")


def _gr_state(table: Mapping, side: str) -> dict:
    if side not in table or not isinstance(table[side], Mapping):
        raise CaseError(f"initial.{side} is missing; give a table with h, U, z_b (and optionally C)")
    state = table[side]
    unknown = set(state) - set(_GR_NAMES)
    if unknown:
        raise CaseError(f"initial.{side}.{sorted(unknown)[0]} is not a state variable; "
                        f"allowed: {', '.join(_GR_NAMES)}")
    out = {n: _number(state, n, 0.0 if n != "h" else None) for n in ("h", "U", "z_b")}
    out["C"] = _number(state, "C") if "C" in state else None
    return out


def _gr_closure_c(h, u, params) -> np.ndarray:
    from continuum.models.closures import Closure

    cl = Closure.from_model_values(params)
    return cl.concentration(np.maximum(h, 1e-300), u)


def _gr_finish(x, h, u, zb, c, params, where: str) -> dict:
    """Validate a granular initial state and fill C from the closure where not given."""
    cs = params["c_star"]
    h = np.asarray(h, dtype=np.float64) * np.ones_like(x)
    u = np.asarray(u, dtype=np.float64) * np.ones_like(x)
    zb = np.asarray(zb, dtype=np.float64) * np.ones_like(x)
    if np.any(h < 0):
        raise CaseError(f"{where}.h = {float(h.min())!r} m is negative; allowed: h >= 0")
    closure_c = _gr_closure_c(h, u, params)
    if c is None:
        c = closure_c
    c = np.asarray(c, dtype=np.float64) * np.ones_like(x)
    if np.any(c > cs) or np.any(c < 0):
        bad = float(c.max()) if np.any(c > cs) else float(c.min())
        raise CaseError(f"{where}.C = {bad!r} is outside the allowed range [0, C*] = [0, {cs}]")
    h_r = params["rest_layer"] * params["d"]
    moving = u != 0.0
    if np.any(moving & (h < h_r)):
        raise CaseError(f"{where}.h = {float(h[moving].min())!r} m is below the resting layer h_r = {h_r:.3g} m "
                        f"for a moving state; allowed: h >= h_r or U = 0")
    h_max = params["max_flow_depth"]
    if np.any(moving & (h > h_max)):
        raise CaseError(f"{where}.h = {float(h[moving].max())!r} m exceeds parameters.max_flow_depth = {h_max} m")
    # the rigid base: a number or its point values at x (a [geometry] table)
    z_rigid = np.asarray(params.get("rigid_base", -1e30), dtype=np.float64) * np.ones_like(x)
    eta = h + zb
    tol = 1e-12 * np.maximum(1.0, np.abs(z_rigid))
    below = (eta < z_rigid) | (moving & (zb < z_rigid - tol))
    if np.any(below):
        k = int(np.argmax(below))
        name = "free surface" if eta[k] < z_rigid[k] else "bed under a moving layer"
        low = float(eta[k]) if eta[k] < z_rigid[k] else float(zb[k])
        raise CaseError(f"{where}: the {name} at {low!r} m lies below the rigid base z_rigid = {float(z_rigid[k])} m "
                        f"at x = {float(x[k]):.6g} m (parameters.rigid_base or geometry.rigid_base); "
                        "allowed: material above the rigid base only")
    return {"h": h, "U": u, "z_b": zb, "C": c}


def gr_riemann(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    x0 = _number(table, "x0", 0.0)
    left = _gr_state(table, "left")
    right = _gr_state(table, "right")
    side = x < x0
    h = np.where(side, left["h"], right["h"])
    u = np.where(side, left["U"], right["U"])
    zb = np.where(side, left["z_b"], right["z_b"])
    c = None
    if left["C"] is not None or right["C"] is not None:
        cl = _gr_closure_c(h, u, params)
        c = np.where(side, left["C"] if left["C"] is not None else cl,
                     right["C"] if right["C"] is not None else cl)
    return _gr_finish(x, h, u, zb, c, params, "initial")


def gr_dam_break(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    """Material at rest with a free-surface step (thesis 7.4.1): eta_left | eta_right at x0."""
    x0 = _number(table, "x0", 0.0)
    eta_l = _number(table, "eta_left", 1.2)
    eta_r = _number(table, "eta_right", 1.0)
    eta = np.where(x < x0, eta_l, eta_r)
    return _gr_finish(x, np.zeros_like(x), 0.0, eta, None, params, "initial")


def gr_pile(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    """A resting pile (a trapezoid with flanks at `flank_angle` degrees) on a bed inclined
    at `slope_angle` degrees (positive: the bed falls towards +x)."""
    slope = math.radians(_number(table, "slope_angle", 0.0))
    flank = math.radians(_number(table, "flank_angle", 30.0))
    height = _number(table, "height", 0.1)
    top = _number(table, "top_width", 0.1)
    xc = _number(table, "x_centre", 0.0)
    if not 0.0 < flank < math.pi / 2:
        raise CaseError(f"initial.flank_angle = {math.degrees(flank)!r} is outside the allowed range (0, 90) deg")
    if height <= 0:
        raise CaseError(f"initial.height = {height!r} m must be positive")
    bed = -math.tan(slope) * (x - xc)
    thick = np.clip(height - np.maximum(np.abs(x - xc) - 0.5 * top, 0.0) * math.tan(flank), 0.0, None)
    return _gr_finish(x, np.zeros_like(x), 0.0, bed + thick, None, params, "initial")


def gr_uniform(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    """Uniform flow h, U on the bed slope the friction sets, dz_b/dx = -sin(phi) (thesis 7.4.2),
    or on dz_b/dx = -sin(slope_angle) when given."""
    h0 = _number(table, "h", 0.05)
    u0 = _number(table, "U", 0.5)
    z0 = _number(table, "z_b0", 0.0)
    x_ref = _number(table, "x_ref", float(x[0]) if x.size else 0.0)
    slope = _number(table, "slope_angle", params["phi"])   # deg; default: the friction angle
    zb = z0 - math.sin(math.radians(slope)) * (x - x_ref)
    return _gr_finish(x, h0, u0, zb, None, params, "initial")


def gr_sine(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    """A flow at speed U on a flat bed z_b = 0 whose depth is h (1 + amplitude sin(2 pi x / length)):
    smooth, periodic over `length` (a convergence test of the frictional flow)."""
    h0 = _number(table, "h", 0.05)
    u0 = _number(table, "U", 0.5)
    amp = _number(table, "amplitude", 0.05)
    length = _number(table, "length", 1.0)
    if not 0.0 <= amp < 1.0:
        raise CaseError(f"initial.amplitude = {amp!r} is outside the allowed range [0, 1)")
    h = h0 * (1.0 + amp * np.sin(2.0 * np.pi * x / length))
    return _gr_finish(x, h, u0, 0.0, None, params, "initial")


INITIAL_KINDS["granular"] = {"riemann": gr_riemann, "dam_break": gr_dam_break, "pile": gr_pile,
                             "uniform": gr_uniform, "sine": gr_sine}
