"""One explicit finite volume step of a path-conservative scheme (numba kernels).

    Q_i^{n+1} = Q_i^n - dt/dx (D+_{i-1/2} + D-_{i+1/2} + internal_i) + dt S_i

First order: piecewise-constant states, no internal term. Second order:
MUSCL-Hancock. Cells are reconstructed linearly in the model's reconstruction
variables (for shallow water the free surface, so the lake at rest stays
exact), the boundary values are advanced half a step with the cell's own
path-conservative jump, and the internal term is the same jump between the
evolved boundary values. A cell whose reconstruction or predictor leaves the
admissible set (negative depth) falls back to first order.

State arrays are (cells + 2 ng, 3) with ``ng`` ghost cells on each side,
filled by ``fill_ghosts`` before each step. ``geometry`` (cells + 2 ng, 2) holds each cell's
width and model-defined geometry field (ghosts included, fixed in time); every kernel gets the
parameter tuple with its own cell's geometry (``model_table.with_geometry``), and the
interfaces between cells of different geometry are the model's ``hydrostatic_states``. Values are loaded into float64
tuples, so float32 storage only rounds what is stored.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import literally

from continuum.models import model_table as mt
from continuum.core.reconstruction import limited_slope
from continuum.core.riemann import fluctuations_fluxes, path_jump, path_jump_fluxes

N_GHOST = 2
PRECISIONS = {"float64": np.float64, "float32": np.float32}  # the working arrays' float type

TRANSMISSIVE = 0
WALL = 1
PERIODIC = 2
INFLOW = 3
INFLOW_LINEAR = 4   # inflow whose outer ghost layers extend the line interior -> prescribed value
# Columns of a geometry array with an evolving field (4 columns; otherwise 2: width, field):
FIELD_FLOOR = 2      # the field's fixed floor (the rigid base under the erosion law's static bed)
EVOLVING_FIELD = 3   # the field after the step being computed


@nb.njit(cache=True, error_model="numpy")
def _load(a, i):
    # np.float64, not float(): numba's float() keeps a float32 a float32, and the kernels then
    # did part of their arithmetic in single precision on float32 storage
    return (np.float64(a[i, 0]), np.float64(a[i, 1]), np.float64(a[i, 2]))


@nb.njit(cache=True, error_model="numpy")
def _store(a, i, q):
    a[i, 0] = q[0]
    a[i, 1] = q[1]
    a[i, 2] = q[2]


NO_JUMP = (0.0, 0.0, 0.0)   # a first-order cell: constant, no jump across itself


@nb.njit(cache=True, error_model="numpy")
def conservative_update(q0, r, dp_prev, dm, a):
    """The cell's state after the step's fluctuations, before its sources: q0 - (dt/dx) (D+ of
    its left interface + D- of its right one + a, the path jump across the cell's own
    reconstruction at second order; NO_JUMP at first, which leaves the sums as they were)."""
    return (q0[0] - r * (dp_prev[0] + dm[0] + a[0]),
            q0[1] - r * (dp_prev[1] + dm[1] + a[1]),
            q0[2] - r * (dp_prev[2] + dm[2] + a[2]))


@nb.njit(cache=True, error_model="numpy")
def fill_ghosts(q, ng, kind_left, kind_right, value_left, mask_left, value_right, mask_right, momentum):
    """Fill ghost cells for transmissive, wall, periodic or inflow boundaries.

    Inflow prescribes the components with mask = 1 (values given for this time)
    and extrapolates the others from the first interior cell. INFLOW_LINEAR puts
    the prescribed value in the first ghost layer and continues the line from the
    first interior cell through it in the outer ones (a uniform flow on a slope is
    then exact at second order too).
    """
    n_total, nv = q.shape
    n = n_total - 2 * ng
    for g in range(ng):
        il = ng - 1 - g
        ir = ng + n + g
        if kind_left == PERIODIC:
            src = ng + n - 1 - g
        elif kind_left == WALL:
            src = ng + g
        else:
            src = ng
        for k in range(nv):
            q[il, k] = q[src, k]
        if kind_left == WALL:
            q[il, momentum] = -q[src, momentum]
        elif kind_left == INFLOW or kind_left == INFLOW_LINEAR:
            step = g if kind_left == INFLOW_LINEAR else 0
            for k in range(nv):
                if mask_left[k]:
                    q[il, k] = value_left[k] + step * (value_left[k] - q[ng, k])
        if kind_right == PERIODIC:
            src = ng + g
        elif kind_right == WALL:
            src = ng + n - 1 - g
        else:
            src = ng + n - 1
        for k in range(nv):
            q[ir, k] = q[src, k]
        if kind_right == WALL:
            q[ir, momentum] = -q[src, momentum]
        elif kind_right == INFLOW or kind_right == INFLOW_LINEAR:
            step = g if kind_right == INFLOW_LINEAR else 0
            for k in range(nv):
                if mask_right[k]:
                    q[ir, k] = value_right[k] + step * (value_right[k] - q[ng + n - 1, k])


# The Python-facing kernels below branch once on the model id and call their
# worker with the id as a compile-time constant (numba ``literally``): each
# model then gets its own machine code, and one model's kernels never bloat
# another's loop (with the granular model in the table, an unspecialised step
# ran shallow water at half speed). One line per registered model id.


@nb.njit(cache=True, error_model="numpy")
def max_speed(model, q, p, geometry, ng):
    """Largest |eigenvalue| over the interior cells (for choosing dt)."""
    if model == 0:
        return _max_speed(0, q, p, geometry, ng)
    return _max_speed(1, q, p, geometry, ng)


@nb.njit(cache=True, error_model="numpy")
def _max_speed(model, q, p, geometry, ng):
    literally(model)
    s = 0.0
    for i in range(ng, q.shape[0] - ng):
        a = mt.max_abs_speed(model, _load(q, i), mt.with_geometry(p, geometry[i, 0], geometry[i, 1]))
        if a > s:
            s = a
    return s


@nb.njit(cache=True, error_model="numpy")
def _seen_from(model, w, q, p_from, p_to):
    """A neighbour's reconstruction variables as the cell of ``p_to`` takes its slopes: its own
    ``w`` where the geometry is the same, else its state moved onto that cell's geometry."""
    if p_from[mt.P_WIDTH] == p_to[mt.P_WIDTH]:
        return w
    moved, qm = mt.on_neighbour_geometry(model, q, p_from, p_to)
    if not moved:
        return w
    return mt.to_reconstruction(model, qm, p_to)


@nb.njit(cache=True, error_model="numpy")
def _faces(model, limiter, wm, w0, wp, q0, p, half, half_dt):
    """Boundary-extrapolated, half-step-evolved (left, right) face states of one cell."""
    s0 = 0.5 * limited_slope(limiter, w0[0] - wm[0], wp[0] - w0[0])
    s1 = 0.5 * limited_slope(limiter, w0[1] - wm[1], wp[1] - w0[1])
    s2 = 0.5 * limited_slope(limiter, w0[2] - wm[2], wp[2] - w0[2])
    ql = mt.from_reconstruction(model, (w0[0] - s0, w0[1] - s1, w0[2] - s2), p)
    qr = mt.from_reconstruction(model, (w0[0] + s0, w0[1] + s1, w0[2] + s2), p)
    if not (mt.face_admissible(model, ql, q0, p) and mt.face_admissible(model, qr, q0, p)):
        return q0, q0
    # Hancock predictor: both faces move by the cell's own jump over dt/2, with the
    # stiff source (friction) over dt/2, so a friction-held flow stays held.
    a = path_jump(model, ql, qr, p)
    ql = mt.predictor_source(model, ql, (ql[0] - half * a[0], ql[1] - half * a[1], ql[2] - half * a[2]),
                             p, half_dt)
    qr = mt.predictor_source(model, qr, (qr[0] - half * a[0], qr[1] - half * a[1], qr[2] - half * a[2]),
                             p, half_dt)
    if not (mt.face_admissible(model, ql, q0, p) and mt.face_admissible(model, qr, q0, p)):
        return q0, q0
    return ql, qr


@nb.njit(cache=True, error_model="numpy")
def advance(model, solver, order, limiter, q, q_new, p, geometry, dt, dx, ng, boundary_flux):
    """See ``_advance``; specialised on the model id."""
    if model == 0:
        return _advance(0, solver, order, limiter, q, q_new, p, geometry, dt, dx, ng, boundary_flux)
    return _advance(1, solver, order, limiter, q, q_new, p, geometry, dt, dx, ng, boundary_flux)


@nb.njit(cache=True, error_model="numpy")
def _advance(model, solver, order, limiter, q, q_new, p, geometry, dt, dx, ng, boundary_flux):
    """One step from q (ghosts filled) into q_new (interior cells), in one pass.

    The second-order face states are computed on the fly from a sliding window
    of three cells, so no face arrays go through memory. Returns

        (largest signal speed the Riemann solvers used,
         largest |eigenvalue| of the new state,
         first inadmissible or non-finite new cell (interior index) or -1,
         mixture volume removed by the source)

    boundary_flux[0] and [1] receive the numerical fluxes B (F(ql) + D-) through
    the left and right boundary faces (per unit length of channel; meaningful for the
    conservative components), so that a run can close its conservation budget.
    The volume removed is per unit length too (the source's per-width volume times B).
    """
    literally(model)
    n = q.shape[0] - 2 * ng
    r = dt / dx
    half = 0.5 * r
    half_dt = 0.5 * dt
    second = order == 2
    # parameter tuples with the geometry of cells ng - 1 (p_prev), ng (p_i) and ng + 1
    p_prev = mt.with_geometry(p, geometry[ng - 1, 0], geometry[ng - 1, 1])
    p_i = mt.with_geometry(p, geometry[ng, 0], geometry[ng, 1])
    p_next = mt.with_geometry(p, geometry[ng + 1, 0], geometry[ng + 1, 1])
    if second:
        p_first = mt.with_geometry(p, geometry[ng - 2, 0], geometry[ng - 2, 1])
        wa = mt.to_reconstruction(model, _load(q, ng - 2), p_first)
        wb = mt.to_reconstruction(model, _load(q, ng - 1), p_prev)
        wc = mt.to_reconstruction(model, _load(q, ng), p_i)
        _, qr_prev = _faces(model, limiter, _seen_from(model, wa, _load(q, ng - 2), p_first, p_prev), wb,
                            _seen_from(model, wc, _load(q, ng), p_i, p_prev), _load(q, ng - 1), p_prev, half, half_dt)
        wd = mt.to_reconstruction(model, _load(q, ng + 1), p_next)
        ql_next, qr_next = _faces(model, limiter, _seen_from(model, wb, _load(q, ng - 1), p_prev, p_i), wc,
                                  _seen_from(model, wd, _load(q, ng + 1), p_next, p_i), _load(q, ng), p_i,
                                  half, half_dt)
        wb, wc = wc, wd  # window now centred on cell ng + 1 (wb = w_ng, wc = w_{ng+1})
    else:
        qr_prev = _load(q, ng - 1)
        ql_next = _load(q, ng)
        qr_next = ql_next
    f_prev = mt.flux(model, qr_prev, p_prev)
    f_next = mt.flux(model, ql_next, p_i)
    dm, dp_prev, smax = fluctuations_fluxes(solver, model, qr_prev, ql_next, f_prev, f_next, p_prev, p_i)
    b_prev = p_prev[mt.P_WIDTH]
    for k in range(3):
        boundary_flux[0, k] = b_prev * (f_prev[k] + dm[k])
    removed = 0.0
    s_new = 0.0
    bad = -1
    b_last = b_prev
    # Each state's flux is computed once: f_l / f_r are the fluxes of cell i's
    # faces, f_next that of the left face of cell i + 1.
    f_l = f_next
    for i in range(ng, ng + n):
        # built afresh from the loop-invariant p (not carried from the previous cell): only the
        # two geometry values change, and LLVM keeps the rest of the tuple out of the loop
        p_i = mt.with_geometry(p, geometry[i, 0], geometry[i, 1])
        p_next = mt.with_geometry(p, geometry[i + 1, 0], geometry[i + 1, 1])
        q0 = _load(q, i)
        ql_i = ql_next
        qr_i = qr_next
        if second:
            p_far = mt.with_geometry(p, geometry[i + 2, 0], geometry[i + 2, 1])
            wd = mt.to_reconstruction(model, _load(q, i + 2), p_far)
            ql_next, qr_next = _faces(model, limiter, _seen_from(model, wb, q0, p_i, p_next), wc,
                                      _seen_from(model, wd, _load(q, i + 2), p_far, p_next),
                                      _load(q, i + 1), p_next, half, half_dt)
            wb, wc = wc, wd
            f_r = mt.flux(model, qr_i, p_i)
        else:
            ql_next = _load(q, i + 1)
            qr_next = ql_next
            f_r = f_l
        f_next = mt.flux(model, ql_next, p_next)
        dm, dp, s = fluctuations_fluxes(solver, model, qr_i, ql_next, f_r, f_next, p_i, p_next)
        if s > smax:
            smax = s
        qn = conservative_update(q0, r, dp_prev, dm, path_jump_fluxes(model, ql_i, qr_i, f_l, f_r, p_i) if second
                                 else NO_JUMP)
        # the stiff source at second order in time: friction from the cell at t + dt/2
        # (the mean of its predicted faces), see the model's source_step
        q_half = (0.5 * (ql_i[0] + qr_i[0]), 0.5 * (ql_i[1] + qr_i[1]), 0.5 * (ql_i[2] + qr_i[2]))
        evolving = model == mt.GRANULAR and geometry.shape[1] > EVOLVING_FIELD
        p_src = p_i
        if second and evolving:
            # the source acts on the layer above the static bed at t + dt/2 (granular_erosion.
            # half_step_bed: with the start's bed, an eroding flow is first order in time)
            p_src = mt.with_geometry(p, geometry[i, 0], mt.half_step_bed(
                model, q0, q_half, _load(q, i - 1), _load(q, i + 1), p_i, dt, dx, geometry[i, FIELD_FLOOR],
                geometry[i - 1, 1], geometry[i + 1, 1]))
        qn, lost = mt.source_step(model, qn, q0, q_half, p_src, dt, second)
        removed += lost * p_i[mt.P_WIDTH]
        p_new = p_i
        if evolving:
            # an evolving geometry field (the erosion law's static bed): column 2 its floor,
            # column 3 its new value (the solver copies it to column 1 when it accepts the step);
            # grains it buries stop, so it may lower Q3
            z_new, q3_new = mt.bed_update(model, qn, _load(q, i - 1), _load(q, i + 1), p_i, dt, dx,
                                          geometry[i, FIELD_FLOOR], geometry[i - 1, 1], geometry[i + 1, 1])
            qn = (qn[0], qn[1], q3_new)
            geometry[i, EVOLVING_FIELD] = z_new
            p_new = mt.with_geometry(p, geometry[i, 0], z_new)
        _store(q_new, i, qn)
        if bad < 0:
            if not (math.isfinite(qn[0]) and math.isfinite(qn[1]) and math.isfinite(qn[2])
                    and math.isfinite(p_new[mt.P_GEOMETRY])) \
                    or not mt.admissible(model, qn, p_new):
                bad = i - ng
            else:
                a_new = mt.max_abs_speed(model, qn, p_new)
                if a_new > s_new:
                    s_new = a_new
        dp_prev = dp
        f_l = f_next
        b_last = geometry[i, 0]
    for k in range(3):
        boundary_flux[1, k] = b_last * (f_r[k] + dm[k])
    return smax, s_new, bad, removed


@nb.njit(cache=True, error_model="numpy")
def first_bad_cell(model, q, p, ng):
    """Index (interior numbering) of the first non-finite or inadmissible cell, or -1."""
    for i in range(ng, q.shape[0] - ng):
        qi = _load(q, i)
        if not (math.isfinite(qi[0]) and math.isfinite(qi[1]) and math.isfinite(qi[2])):
            return i - ng
        if not mt.admissible(model, qi, p):
            return i - ng
    return -1
