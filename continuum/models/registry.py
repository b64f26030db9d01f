"""Registry of the continuum models the finite volume core can solve.

A model is described here in Python (names of its variables, its parameters,
primitive <-> conserved maps on whole arrays, which components are conserved
exactly) and computed in numba kernels dispatched by ``model_table``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from continuum.models import model_table as mt
from continuum.models.geometry import N_PARAMS, P_WIDTH
from continuum.errors import CaseError


@dataclass(frozen=True)
class ModelSpec:
    name: str
    model_id: int
    conserved: tuple[str, ...]          # names of the components of Q
    primitive: tuple[str, ...]          # names a case declares states with
    momentum_index: int                 # component negated by a reflective wall
    budget_components: tuple[int, ...]  # components with a pure flux: conserved to round-off
    defaults: Mapping[str, float]       # model parameters and their defaults
    to_conserved: Callable[[Mapping[str, np.ndarray], np.ndarray], np.ndarray]
    to_primitive: Callable[[np.ndarray, np.ndarray, np.ndarray], dict]   # (q, p, geometry rows)
    param_vector: Callable[[Mapping[str, float]], np.ndarray]
    check_primitive: Callable[[Mapping[str, np.ndarray]], None]
    check_params: Callable[[Mapping[str, float]], None] = None
    uses_closure: bool = False          # parameters include a continuum.closures.Closure's values
    # geometry fields a case may give as tables of x ([geometry]), in the order of the kernels'
    # geometry slots (continuum.models.geometry), with their values where the case gives none
    geometry: Mapping[str, float] = None
    # (interior q, p, geometry rows) -> the initial values of an evolving geometry field per
    # interior cell, or None where the case's parameters leave the field fixed
    evolving_geometry: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray | None] = None

    @property
    def n_vars(self) -> int:
        return len(self.conserved)


# --- shallow water ---------------------------------------------------------

def _sw_params(values: Mapping[str, float]) -> np.ndarray:
    from continuum.models import shallow_water as sw

    p = np.zeros(N_PARAMS)
    p[sw.P_GRAVITY] = values["g"]
    p[sw.P_H_DRY] = values["h_dry"]
    p[sw.P_MANNING] = values["manning"]
    p[sw.P_WALLS] = values["side_walls"]
    p[P_WIDTH] = 1.0
    return p


def _sw_check_params(values: Mapping[str, float]) -> None:
    if not values["manning"] >= 0.0:
        raise CaseError(f"parameters.manning = {values['manning']!r} s m^-1/3 must be >= 0")
    if values["side_walls"] not in (0.0, 1.0):
        raise CaseError(f"parameters.side_walls = {values['side_walls']!r} is not allowed; choose 0 (hydraulic "
                        "radius R = h) or 1 (R = B h / (B + 2 h), rectangular section of width B)")


def _sw_to_conserved(prim: Mapping[str, np.ndarray], p: np.ndarray) -> np.ndarray:
    h = np.asarray(prim["h"], dtype=np.float64)
    q = np.empty(h.shape + (3,))
    q[..., 0] = h
    q[..., 1] = h * np.asarray(prim["u"], dtype=np.float64)
    q[..., 2] = prim["b"]
    return q


def _sw_to_primitive(q: np.ndarray, p: np.ndarray, geometry: np.ndarray | None = None) -> dict:
    from continuum.models import shallow_water as sw

    rows = np.ascontiguousarray(q).reshape(-1, 3)
    out = np.empty((4, rows.shape[0]))
    sw.primitives(rows, float(p[sw.P_H_DRY]), out)
    shape = np.shape(q)[:-1]
    return {name: out[k].reshape(shape) for k, name in enumerate(("h", "u", "b", "eta"))}


def _check_depth(prim: Mapping[str, np.ndarray]) -> None:
    """Shared by every model: a declared depth must be non-negative."""
    h = np.asarray(prim["h"])
    if np.any(h < 0):
        raise CaseError(f"initial: depth h = {float(h.min())!r} m is negative; allowed: h >= 0")


def _sw_check(prim: Mapping[str, np.ndarray]) -> None:
    _check_depth(prim)


SHALLOW_WATER = ModelSpec(
    name="shallow_water",
    model_id=mt.SHALLOW_WATER,
    conserved=("h", "hu", "b"),
    primitive=("h", "u", "b"),
    momentum_index=1,
    budget_components=(0,),
    # manning: Manning's n of the bed friction [s m^-1/3] (0: none); side_walls: 1 if the walls
    # of the rectangular section of width B count in the wetted perimeter (R = B h / (B + 2 h))
    defaults={"g": 9.81, "h_dry": 1e-10, "manning": 0.0, "side_walls": 0.0},
    to_conserved=_sw_to_conserved,
    to_primitive=_sw_to_primitive,
    param_vector=_sw_params,
    check_primitive=_sw_check,
    check_params=_sw_check_params,
    geometry={"width": 1.0},
)

# --- granular mobile bed (continuum.models.granular) -------------------------------

# Rest representation and regularisation (docs/granular-model.md); the closure's
# own values (c_star, e1, alpha_cu, beta_cu, phi, d, rho_s, g) come from the
# Closure the case names, not from [parameters].
GRANULAR_DEFAULTS = {
    "rest_layer": 1.0,        # resting-layer depth h_r in grain diameters
    "rest_dilation": 1e-6,    # eps_r: the resting layer's concentration is C* (1 - eps_r): compact
    "max_flow_depth": 10.0,   # m, a safety bound on the flowing depth (not reached in the shipped cases)
    # m, elevation of the non-erodible base where [geometry] rigid_base gives no table (the
    # constant-table shorthand); -1e30: none
    "rigid_base": -1e30,
    "phi_start": 0.0,         # deg, static (start) friction angle >= the closure's phi; 0: equal to phi
    "plane_angle": 0.0,       # deg, inclination theta of the plane x runs along (0: x horizontal)
    # m/s, velocity scale v_e of the erosion law at the static/flowing interface
    # (continuum.models.granular_erosion); 0: no law, the flowing depth is capped by the rigid base
    "erosion_speed": 0.0,
    # m/s, velocity scale v_d of its deposition rate where a moving layer's drive is below its
    # dynamic friction (needs the erosion law); 0: deposition only where the closure's layer ends
    "deposition_speed": 0.0,
    # grain diameters, depth scale L of the dynamic friction's thickness dependence
    # mu(h) = sin(phi) + (sin(phi_start) - sin(phi)) L / (L + h) (continuum.models.granular_friction);
    # 0: constant sin(phi)
    "stop_depth": 0.0,
}
EROSION_SPEED_MAX = 100.0   # m/s: beyond any granular flow's speed, a typo


def _gr_params(values: Mapping[str, float]) -> np.ndarray:
    from continuum.models import granular as gr
    from continuum.models import granular_erosion as ge

    p = np.zeros(N_PARAMS)
    g = values["g"]
    theta = np.radians(values.get("plane_angle", 0.0))
    p[gr.P_G] = g * np.cos(theta)     # the normal gravity: pressure, waves, friction
    p[gr.P_GX] = g * np.sin(theta)    # the driving gravity along the plane
    p[gr.P_CSTAR] = values["c_star"]
    p[gr.P_E1] = values["e1"]
    # the shape factor alpha(C) (Closure.model_values; without them the constant alpha_cu)
    p[gr.P_ALPHA] = values.get("alpha_flow", values["alpha_cu"])
    p[gr.P_ALPHA_SCALE] = values.get("alpha_dilation_scale", 0.0)
    p[gr.P_BETA] = values["beta_cu"]
    p[gr.P_SINPHI] = np.sin(np.radians(values["phi"]))
    p[gr.P_SINPHI_S] = np.sin(np.radians(max(values.get("phi_start", 0.0), values["phi"])))
    p[gr.P_D] = values["d"]
    h_r = values["rest_layer"] * values["d"]
    p[gr.P_HREST] = h_r
    p[gr.P_CREST] = values["c_star"] * (1.0 - values["rest_dilation"])
    p[gr.P_HMAX] = values["max_flow_depth"]
    p[gr.P_KAPPA] = values["d"] / (values["e1"] * np.sqrt(g))
    p[gr.P_RELATION] = 0.0
    p[ge.P_EROSION_SPEED] = values.get("erosion_speed", 0.0)
    p[ge.P_DEPOSITION_SPEED] = values.get("deposition_speed", 0.0)
    p[gr.P_STOP_DEPTH] = values.get("stop_depth", 0.0) * values["d"]
    # the plane along which a static face fails as one wedge (Rankine's active plane, 45 deg plus
    # half the friction angle; the model's static friction coefficient is sin(phi_start))
    p[gr.P_FAILURE_SLOPE] = np.tan(0.25 * np.pi + 0.5 * np.arctan(p[gr.P_SINPHI_S]))
    p[gr.P_ZRIGID] = values["rigid_base"]   # the geometry slots: per cell in a run
    p[gr.P_WIDTH] = 1.0
    # a layer holding less solids than half the resting layer counts as empty (arrest limit 2)
    p[gr.P_WEPS] = 0.5 * p[gr.P_CREST] * h_r
    return p


def _gr_check_params(values: Mapping[str, float]) -> None:
    if not values["rest_layer"] > 0:
        raise CaseError(f"parameters.rest_layer = {values['rest_layer']!r} must be positive (grain diameters)")
    if not 0.0 < values["rest_dilation"] < 1.0:
        raise CaseError(f"parameters.rest_dilation = {values['rest_dilation']!r} is outside the allowed range (0, 1)")
    if not np.isfinite(values["rigid_base"]):
        raise CaseError(f"parameters.rigid_base = {values['rigid_base']!r} m must be a finite elevation")
    theta = values.get("plane_angle", 0.0)
    if not -60.0 < theta < 60.0:
        raise CaseError(f"parameters.plane_angle = {theta!r} deg is outside the allowed range (-60, 60)")
    phi_s = values.get("phi_start", 0.0)
    if phi_s != 0.0 and not values["phi"] <= phi_s < 90.0:
        raise CaseError(f"parameters.phi_start = {phi_s!r} deg must lie in [phi, 90) with phi = "
                        f"{values['phi']!r} deg (the closure's dynamic angle), or be 0 (= phi)")
    v_e = values.get("erosion_speed", 0.0)
    if not 0.0 <= v_e < EROSION_SPEED_MAX:
        raise CaseError(f"parameters.erosion_speed = {v_e!r} m/s is outside the allowed range "
                        f"[0, {EROSION_SPEED_MAX:g}) (0: no erosion law)")
    v_d = values.get("deposition_speed", 0.0)
    if not 0.0 <= v_d < EROSION_SPEED_MAX:
        raise CaseError(f"parameters.deposition_speed = {v_d!r} m/s is outside the allowed range "
                        f"[0, {EROSION_SPEED_MAX:g}) (0: no deposition rate)")
    if v_d > 0.0 and not v_e > 0.0:
        raise CaseError(f"parameters.deposition_speed = {v_d!r} m/s needs the erosion law "
                        "(parameters.erosion_speed > 0): the rate moves its static bed")
    depth = values.get("stop_depth", 0.0)
    if not 0.0 <= depth < 1e6:
        raise CaseError(f"parameters.stop_depth = {depth!r} grain diameters is outside the allowed range "
                        "[0, 1e6) (0: a dynamic friction independent of the depth)")
    h_r = values["rest_layer"] * values["d"]
    if not values["max_flow_depth"] > h_r:
        raise CaseError(f"parameters.max_flow_depth = {values['max_flow_depth']!r} m must exceed the resting "
                        f"layer h_r = {h_r:.3g} m")


def _gr_to_conserved(prim: Mapping[str, np.ndarray], p: np.ndarray) -> np.ndarray:
    """(h, U, z_b, C) -> Q. A cell with U = 0 is at rest: it becomes the resting layer
    under the same free surface eta = h + z_b (the closure cannot say how deep a resting
    layer is)."""
    from continuum.models import granular as gr

    h = np.asarray(prim["h"], dtype=np.float64)
    u = np.asarray(prim["U"], dtype=np.float64) * np.ones_like(h)
    zb = np.asarray(prim["z_b"], dtype=np.float64) * np.ones_like(h)
    c = np.asarray(prim["C"], dtype=np.float64) * np.ones_like(h)
    cs, h_r, c_r = p[gr.P_CSTAR], p[gr.P_HREST], p[gr.P_CREST]
    eta = h + zb
    rest = u == 0.0
    q = np.empty(h.shape + (3,))
    w = np.where(rest, c_r * h_r, c * h)
    zb_eff = np.where(rest, eta - h_r, zb)
    q[..., 0] = w + cs * zb_eff
    q[..., 1] = eta
    q[..., 2] = np.where(rest, 0.0, shape_factor(c, p) * c * h * u)
    return q


def shape_factor(c, p: np.ndarray) -> np.ndarray:
    """alpha(C) of the parameter vector p on arrays (the kernels' ``granular.alpha_of_c``)."""
    from continuum.models import granular as gr
    from continuum.models.shape_factor import AlphaLaw

    c = np.asarray(c, dtype=np.float64)
    if p[gr.P_ALPHA_SCALE] <= 0.0:
        return np.full(c.shape, p[gr.P_ALPHA])
    return AlphaLaw(float(p[gr.P_ALPHA]), float(p[gr.P_ALPHA_SCALE])).alpha(c, p[gr.P_CSTAR])


def _gr_to_primitive(q: np.ndarray, p: np.ndarray, geometry: np.ndarray | None = None) -> dict:
    """Primitive fields of the rows of q; ``geometry`` rows (width, rigid base) per row, or the
    geometry slots of p for every row."""
    from continuum.models import granular as gr

    q = np.ascontiguousarray(q, dtype=np.float64)
    if geometry is None:
        geometry = np.tile([p[gr.P_WIDTH], p[gr.P_ZRIGID]], (q.shape[0], 1))
    out = np.empty((q.shape[0], 5))
    gr.primitives(q, tuple(float(v) for v in p), np.ascontiguousarray(geometry, dtype=np.float64), out)
    return {"h": out[:, 0], "U": out[:, 1], "z_b": out[:, 2], "C": out[:, 3], "eta": out[:, 4]}


def _gr_static_bed(q: np.ndarray, p: np.ndarray, geometry: np.ndarray) -> np.ndarray | None:
    """Initial static-bed surface z_s of the interior cells q (geometry rows: width, rigid base)
    when the case has the erosion law (``erosion_speed`` > 0); None otherwise."""
    from continuum.models import granular_erosion as ge

    if not p[ge.P_EROSION_SPEED] > 0.0:
        return None
    out = np.empty(q.shape[0])
    ge.initial_bed(np.ascontiguousarray(q, dtype=np.float64), tuple(float(v) for v in p),
                   np.ascontiguousarray(geometry, dtype=np.float64), out)
    return out


def _gr_check(prim: Mapping[str, np.ndarray]) -> None:
    _check_depth(prim)
    c = np.asarray(prim["C"])
    if np.any(c < 0):
        raise CaseError(f"initial: concentration C = {float(c.min())!r} is negative; allowed: 0 <= C <= C*")


GRANULAR = ModelSpec(
    name="granular",
    model_id=mt.GRANULAR,
    conserved=("Q1", "Q2", "Q3"),
    primitive=("h", "U", "z_b", "C"),
    momentum_index=2,
    budget_components=(0, 1),   # solids; mixture (minus the volume deposition removes)
    defaults=GRANULAR_DEFAULTS,
    to_conserved=_gr_to_conserved,
    to_primitive=_gr_to_primitive,
    param_vector=_gr_params,
    check_primitive=_gr_check,
    check_params=_gr_check_params,
    uses_closure=True,
    geometry={"width": 1.0, "rigid_base": -1e30},
    evolving_geometry=_gr_static_bed,
)

MODELS: dict[str, ModelSpec] = {SHALLOW_WATER.name: SHALLOW_WATER, GRANULAR.name: GRANULAR}


def get_model(name: str) -> ModelSpec:
    try:
        return MODELS[name]
    except KeyError:
        raise CaseError(
            f"model = {name!r} is not a valid option; choose one of {', '.join(sorted(MODELS))}"
        ) from None
