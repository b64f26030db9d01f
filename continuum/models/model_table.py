"""Compile-time table of the models' kernels.

numba cannot cache a kernel that receives another jitted function as an
argument (the function's type carries its address), so the generic scheme
dispatches on a small integer model id instead. Registering a model means one
branch per function here and an entry in ``continuum.models.registry``; the Riemann
solvers and the time stepping never change.

Kernel interface (all on 3-tuples of float64 ``q``, parameter vector ``p``):
flux(q, p) -> F; ncp(q, dq, p) -> B(q) dq; ncp_integral(ql, qr, p) -> (closed, the integral of
B along the model's path where it has a closed form); eigenvalues(q, p) -> 3-tuple;
max_abs_speed(q, p); signal_speeds(ql, qr, p) -> (s_left, s_right);
abs_matrix_times(q, dq, b, p) -> |A(q)| dq (b: the interface's bed-step strength,
bed_jump(ql, qr, p)); intermediate_field(ql, qr, p) -> (present, lambda, r,
strength) for at most one linearly degenerate field across an interface (HLLEM);
dissipation_jump(ql, qr, p); hydrostatic_states(ql, qr, pl, pr) -> (changed, ql*, qr*, B*,
field*, thrust_l, thrust_r), the interface states and geometry the Riemann solver sees (wet/dry fronts,
bed, width and rigid-base steps); to_reconstruction(q, p) / from_reconstruction(w, p);
admissible(q, p) -> bool; face_admissible(qf, q0, p) -> bool; source_step(q, q_old, q_half, p, dt, second) -> (q_new, volume removed);
predictor_source(q_before, q_after, p, dt) -> a predicted face state with the stiff source;
bed_update(q_new, q_minus, q_plus, p, dt, dx, floor, z_minus, z_plus) -> (the cell's evolving geometry field, its Q3) after a step
(granular erosion/deposition: the static-bed surface; only where the core carries the field);
jacobian(q, p, a) fills a 3x3 array (off the hot path).

Geometry: the last two slots of the parameter tuple hold the cell's own geometry
(``continuum.models.geometry``: width and one model-defined field). A one-state kernel sees
the geometry of the cell its state belongs to; ``hydrostatic_states`` receives both sides'
tuples and returns the one the Riemann solver uses at that interface.
"""
from __future__ import annotations

import numba as nb

from continuum.models import granular as gr
from continuum.models.geometry import P_GEOMETRY, P_WIDTH, with_geometry  # noqa: F401  (with_geometry: re-exported, the core calls mt.with_geometry)

from continuum.models import granular_waves as gw

from continuum.models import granular_erosion as ge
from continuum.models import granular_geometry as gg
from continuum.models import granular_friction as gf
from continuum.models import shallow_water as sw

SHALLOW_WATER = 0
GRANULAR = 1
N_VARS = 3  # every registered model has three conserved components
_ZERO = (0.0, 0.0, 0.0)


@nb.njit(cache=True, error_model="numpy")
def flux(model, q, p):
    if model == SHALLOW_WATER:
        return sw.flux(q, p)
    if model == GRANULAR:
        return gr.flux(q, p)
    return _ZERO


@nb.njit(cache=True, error_model="numpy")
def ncp(model, q, dq, p):
    if model == SHALLOW_WATER:
        return sw.ncp(q, dq, p)
    if model == GRANULAR:
        return gr.ncp(q, dq, p)
    return _ZERO


@nb.njit(cache=True, error_model="numpy")
def ncp_integral(model, ql, qr, p):
    """(closed, integral): the non-conservative product integrated along the model's own path
    from ql to qr where it has a closed form (granular: linear in (eta, h, C) between states of
    one recovery regime); closed is False where the path is the straight segment, integrated by
    the Riemann solvers' Gauss rule (every other interface and model)."""
    if model == GRANULAR:
        return gr.ncp_integral(ql, qr, p)
    return False, _ZERO


@nb.njit(cache=True, error_model="numpy")
def jacobian(model, q, p, a):
    if model == SHALLOW_WATER:
        sw.jacobian(q, p, a)
    if model == GRANULAR:
        gw.jacobian(q, p, a)


@nb.njit(cache=True, error_model="numpy")
def eigenvalues(model, q, p):
    if model == SHALLOW_WATER:
        return sw.eigenvalues(q, p)
    if model == GRANULAR:
        return gw.eigenvalues(q, p)
    return _ZERO


@nb.njit(cache=True, error_model="numpy")
def max_abs_speed(model, q, p):
    if model == SHALLOW_WATER:
        return sw.max_abs_speed(q, p)
    if model == GRANULAR:
        return gw.max_abs_speed(q, p)
    return 0.0


@nb.njit(cache=True, error_model="numpy")
def signal_speeds(model, ql, qr, p):
    if model == SHALLOW_WATER:
        return sw.signal_speeds(ql, qr, p)
    if model == GRANULAR:
        return gw.signal_speeds(ql, qr, p)
    return 0.0, 0.0


@nb.njit(cache=True, error_model="numpy")
def abs_matrix_times(model, q, dq, b, p):
    """|A(q)| dq; b is the interface's bed-step strength (``bed_jump``), used by the granular model."""
    if model == SHALLOW_WATER:
        return sw.abs_matrix_times(q, dq, p)
    if model == GRANULAR:
        return gw.abs_matrix_times(q, dq, b, p)
    return _ZERO


@nb.njit(cache=True, error_model="numpy")
def intermediate_field(model, ql, qr, p):
    """(present, lambda, r, strength) of the intermediate wave across (ql, qr)."""
    if model == SHALLOW_WATER:
        return sw.intermediate_field(ql, qr, p)
    if model == GRANULAR:
        return gw.intermediate_field(ql, qr, p)
    return False, 0.0, _ZERO, 0.0


@nb.njit(cache=True, error_model="numpy")
def momentum_reverses(model, ql, qr, p):
    """Whether the straight path from ql to qr crosses a singular rest state (granular: the
    momentum changes sign, as against a wall); the Osher solver then falls back to Rusanov."""
    if model == GRANULAR:
        return ql[2] * qr[2] < 0.0
    return False


@nb.njit(cache=True, error_model="numpy")
def bed_jump(model, ql, qr, p):
    """Bed-step strength across (ql, qr) for the Osher solver (granular model; 0 otherwise)."""
    if model == GRANULAR:
        return gw.bed_jump(ql, qr, p)
    return 0.0


@nb.njit(cache=True, error_model="numpy")
def hydrostatic_states(model, ql, qr, pl, pr):
    """(changed, ql*, qr*, B*, field*, thrust_l, thrust_r): the states and the one geometry (width,
    model field) the Riemann solver sees at an interface whose sides have the parameter tuples
    pl, pr, and the thrust of
    the geometry on each side, per unit length of channel (shallow water: hydrostatic
    reconstruction at bed and width steps; granular: rigid-base and width steps)."""
    if model == SHALLOW_WATER:
        return sw.hydrostatic_states(ql, qr, pl, pr)
    if model == GRANULAR:
        return gg.geometry_states(ql, qr, pl, pr)
    return False, ql, qr, pl[P_WIDTH], pl[P_GEOMETRY], _ZERO, _ZERO


@nb.njit(cache=True, error_model="numpy")
def dissipation_jump(model, ql, qr, p):
    if model == SHALLOW_WATER:
        return sw.dissipation_jump(ql, qr, p)
    if model == GRANULAR:
        return gw.dissipation_jump(ql, qr, p)
    return _ZERO


@nb.njit(cache=True, error_model="numpy")
def to_reconstruction(model, q, p):
    if model == SHALLOW_WATER:
        return sw.to_reconstruction(q, p)
    if model == GRANULAR:
        return gr.to_reconstruction(q, p)
    return q


@nb.njit(cache=True, error_model="numpy")
def from_reconstruction(model, w, p):
    if model == SHALLOW_WATER:
        return sw.from_reconstruction(w, p)
    if model == GRANULAR:
        return gr.from_reconstruction(w, p)
    return w


@nb.njit(cache=True, error_model="numpy")
def admissible(model, q, p):
    if model == SHALLOW_WATER:
        return sw.admissible(q, p)
    if model == GRANULAR:
        return gr.admissible(q, p)
    return True


@nb.njit(cache=True, error_model="numpy")
def predictor_source(model, q_before, q_after, p, dt):
    """A second-order face state after the predictor's jump, with the stiff source over dt
    (granular friction; none otherwise)."""
    if model == GRANULAR:
        return gf.predictor_source(q_before, q_after, p, dt)
    return q_after


@nb.njit(cache=True, error_model="numpy")
def face_admissible(model, qf, q0, p):
    """Whether a reconstructed or predicted face state qf of cell q0 may be used (else the cell
    falls back to first order)."""
    if model == GRANULAR:
        return gr.face_admissible(qf, q0, p)
    return admissible(model, qf, p)


@nb.njit(cache=True, error_model="numpy")
def source_step(model, q, q_old, q_half, p, dt, second):
    """Pointwise source update over dt of the hyperbolic update q of the cell q_old, whose
    state at t + dt/2 is q_half (second order): (new state, mixture volume removed)."""
    if model == SHALLOW_WATER:
        return sw.source_step(q, p, dt)
    if model == GRANULAR:
        return gf.source_step_split(q, q_old, q_half, p, dt, second)
    return q, 0.0


@nb.njit(cache=True, error_model="numpy")
def on_neighbour_geometry(model, q, p_from, p_to):
    """(moved, q'): a neighbour's state as seen from a cell of other geometry, for the slopes of
    the second-order reconstruction (shallow water: moved along a steady flow onto the width;
    other models: unchanged)."""
    if model == SHALLOW_WATER:
        return sw.on_width(q, p_from, p_to)
    return False, q


@nb.njit(cache=True, error_model="numpy")
def bed_update(model, q_new, q_minus, q_plus, p, dt, dx, floor, z_minus, z_plus):
    """(the cell's geometry field (P_GEOMETRY), its Q3) after a step whose new state is q_new,
    with the neighbours q_minus, q_plus at the start of the step (granular: the static-bed
    surface of the erosion law, never below floor, the rigid base, and the momentum the layer
    keeps where its deposition rate buries grains); other models keep both."""
    if model == GRANULAR:
        return ge.bed_update(q_new, q_minus, q_plus, p, dt, dx, floor, z_minus, z_plus)
    return p[P_GEOMETRY], q_new[2]


@nb.njit(cache=True, error_model="numpy")
def half_step_bed(model, q0, q_half, q_minus, q_plus, p, dt, dx, floor, z_minus, z_plus):
    """The geometry field at t + dt/2 the second-order source step weighs (granular:
    ``granular_erosion.half_step_bed``); other models keep theirs."""
    if model == GRANULAR:
        return ge.half_step_bed(q0, q_half, q_minus, q_plus, p, dt, dx, floor, z_minus, z_plus)
    return p[P_GEOMETRY]
