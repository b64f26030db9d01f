"""The granular model's step with each cell's recovery, flux and eigenvalue bounds computed once.

``scheme.advance`` asks the model for every quantity where it needs it, and the granular model
recovers its depth again each time (8 to 27 recoveries per cell and step) and solves the
eigenvalue cubic 3 to 6 times. ``advance_granular`` is the same step (the same solvers, orders,
limiters, sources, geometry and erosion law) arranged so that each state is recovered once:

- a table of cell rows (``granular_cells.cell_row``: h, W, regime, flux, eigenvalue bounds, |U|)
  for the state q; the step writes the rows of the new state, which the next step reads (the
  solver swaps the tables with q and q_new), so the new state's a posteriori speed check and the
  next step's signal speeds are one computation. Ghost rows are recomputed every step (the
  boundary rewrites the ghost cells);
- at second order each face state gets its row once, for its flux, its signal speeds and the
  face test;
- the interfaces take fluxes, depths and bounds from the rows (``_interface``); an interface
  between cells of different geometry goes through the generic ``fluctuations_fluxes``.

With ``newton`` False the rows' bounds are the cubic's roots, the closure depths the power's,
and the second-order friction recovers the half-step state: the results are those of
``scheme.advance`` to the bit (tests/continuum/core/test_granular_step.py). With ``newton`` True
(what ``solve`` uses) each of these starts from what the step already knows: the bounds are
Newton steps off the previous rows' bounds, provably outside the spectrum (``granular_cells``;
the cubic only where that fails), the closure depths Halley steps from the cell's previous depth
(``granular.closure_depth``; the power where that is more than 1 % off), and the friction's
layer at t + dt/2 is the mean of the predicted faces' rows (no recovery).
"""
from __future__ import annotations

import math

import numba as nb
# (the kernels divide by no quantity that can be 0, and take error_model="numpy": see the
# docstring of continuum.models.granular)

from continuum.core.reconstruction import limited_slope
from continuum.core.riemann import (OSHER, RUSANOV, fluctuations_fluxes, hllem_of, osher_of, path_jump_fluxes,
                                    rusanov_of)
from continuum.core.scheme import (EVOLVING_FIELD, FIELD_FLOOR, NO_JUMP, _load, _seen_from, _store,
                                   conservative_update)
from continuum.models import granular_cells as gc
from continuum.models import granular_erosion as ge
from continuum.models import granular_friction as gf
from continuum.models import granular_waves as gw
from continuum.models.geometry import P_GEOMETRY, P_WIDTH, with_geometry
from continuum.models.granular import (CREEP_SPEED, P_CSTAR, P_G, P_WEPS, _inv_w, admissible, alpha_of_c,
                                       face_speed_admissible, flux_of, from_reconstruction, layer_speed,
                                       ncp_integral_of, recover_near, to_reconstruction)
from continuum.models.model_table import GRANULAR


@nb.njit(cache=True, error_model="numpy")
def _row(rows, i):
    """Row i of the table (the matrix columns as 0 where the table has none: ``store_row``)."""
    if rows.shape[1] > gc.ROW_JAC:
        return (rows[i, 0], rows[i, 1], rows[i, 2], rows[i, 3], rows[i, 4], rows[i, 5], rows[i, 6], rows[i, 7],
                rows[i, 8], rows[i, 9], rows[i, 10], rows[i, 11], rows[i, 12], rows[i, 13], rows[i, 14])
    return (rows[i, 0], rows[i, 1], rows[i, 2], rows[i, 3], rows[i, 4], rows[i, 5], rows[i, 6], rows[i, 7],
            rows[i, 8], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@nb.njit(cache=True, error_model="numpy")
def _flux(r):
    return (r[gc.ROW_FLUX], r[gc.ROW_FLUX + 1], r[gc.ROW_FLUX + 2])


@nb.njit(cache=True, error_model="numpy")
def _path_jump(ql, qr, rl, rr, p):
    """``riemann.path_jump_fluxes`` of the granular model from the two states' rows (the closed
    form where their regimes agree, ``granular.ncp_integral``)."""
    if rl[gc.ROW_REGIME] != rr[gc.ROW_REGIME]:
        return path_jump_fluxes(GRANULAR, ql, qr, _flux(rl), _flux(rr), p)
    b = ncp_integral_of(rl[gc.ROW_H], rl[gc.ROW_W], ql[1], rr[gc.ROW_H], rr[gc.ROW_W], qr[1], p[P_G])
    return (rr[gc.ROW_FLUX] - rl[gc.ROW_FLUX], rr[gc.ROW_FLUX + 1] - rl[gc.ROW_FLUX + 1],
            (rr[gc.ROW_FLUX + 2] - rl[gc.ROW_FLUX + 2]) + b)


@nb.njit(cache=True, error_model="numpy")
def _interface(solver, ql, qr, rl, rr, pl, pr, newton):
    """(D-, D+, s) of the interface (ql, qr) whose rows are rl, rr: ``fluctuations_fluxes`` with
    the fluxes, depths and eigenvalue bounds taken from the rows."""
    fl = _flux(rl)
    fr = _flux(rr)
    if pl[P_WIDTH] != pr[P_WIDTH] or pl[P_GEOMETRY] != pr[P_GEOMETRY]:
        # a rigid-base, static-bed or width step: the states the solver sees are not these
        return fluctuations_fluxes(solver, GRANULAR, ql, qr, fl, fr, pl, pr)
    a = _path_jump(ql, qr, rl, rr, pl)
    sl = min(rl[gc.ROW_LO], rr[gc.ROW_LO])
    sr = max(rl[gc.ROW_HI], rr[gc.ROW_HI])
    if solver == RUSANOV or (solver == OSHER and ql[2] * qr[2] < 0.0):
        # (Osher where the momentum changes sign: Rusanov, as riemann._osher)
        return rusanov_of(a, max(abs(sl), abs(sr)),
                          gw.dissipation_jump_of(ql, qr, rl[gc.ROW_H], rr[gc.ROW_H], pl))
    if solver == OSHER:
        return osher_of(GRANULAR, ql, qr, a, gw.bed_jump_of(ql, qr, rl[gc.ROW_H], rr[gc.ROW_H]),
                        max(abs(sl), abs(sr)), pl)
    return hllem_of(ql, qr, a, sl, sr, _intermediate_field(ql, qr, rl, rr, pl, newton))


@nb.njit(cache=True, error_model="numpy")
def _intermediate_field(ql, qr, rl, rr, p, newton):
    """``granular_waves.intermediate_field`` from the rows: their matrices, and the middle
    eigenvalue by Newton from the one their bounds imply (tr - lo - hi) where ``newton``."""
    if ql[2] == 0.0 and qr[2] == 0.0:
        return True, 0.0, (p[P_CSTAR], 1.0, 0.0), gw.bed_jump_of(ql, qr, rl[gc.ROW_H], rr[gc.ROW_H])
    if rl[gc.ROW_REGIME] == rr[gc.ROW_REGIME]:
        j = gw.mean_jac(gc.row_matrix(rl), gc.row_matrix(rr))
    else:
        # across a regime change the mean state's matrix (granular_waves.mean_jac says why)
        j = gw._jac(gw.mean_state(ql, qr), p)
    guess = j[4] + j[8] - 0.5 * (rl[gc.ROW_LO] + rr[gc.ROW_LO] + rl[gc.ROW_HI] + rr[gc.ROW_HI])
    real, l1 = gc.middle_eigenvalue(j, guess, newton)
    if not real:
        return False, 0.0, (0.0, 0.0, 0.0), 0.0
    return gw.middle_field(ql, qr, j, l1)


@nb.njit(cache=True, error_model="numpy")
def fill_rows(q, rows, p, geometry, first, last):
    """Cubic-bound rows of the cells first..last-1 of q (ghosts, or every cell at the start)."""
    for i in range(first, last):
        gc.store_row(rows, i, gc.fresh_row(_load(q, i), with_geometry(p, geometry[i, 0], geometry[i, 1])))


@nb.njit(cache=True, error_model="numpy")
def _face_state(qf, p, h_near):
    """(h, W, regime, 1/W, alpha, |U|) of a reconstructed face state, recovered once (from the
    depth h_near, ``granular.recover_near``)."""
    h, w, regime = recover_near(qf, p, h_near)
    iw = _inv_w(w, p[P_WEPS])
    a = alpha_of_c(w / h, p)
    return h, w, regime, iw, a, layer_speed(qf[2], iw, a)


@nb.njit(cache=True, error_model="numpy")
def _face_rows(limiter, wm, w0, wp, q0, r0, p, half, half_dt, newton):
    """``scheme._faces`` of one cell, and the rows of its two faces (bounds from the cell's row):
    the same reconstruction, predictor and face tests (``granular.face_admissible``), with the
    cell's recovery from its row and each face state recovered once."""
    u0 = r0[gc.ROW_SPEED]
    if q0[2] == 0.0 or u0 < CREEP_SPEED:
        return q0, q0, r0, r0          # a cell at rest is not reconstructed (face_admissible)
    h0 = r0[gc.ROW_H]
    regime0 = int(r0[gc.ROW_REGIME])
    s0 = 0.5 * limited_slope(limiter, w0[0] - wm[0], wp[0] - w0[0])
    s1 = 0.5 * limited_slope(limiter, w0[1] - wm[1], wp[1] - w0[1])
    s2 = 0.5 * limited_slope(limiter, w0[2] - wm[2], wp[2] - w0[2])
    ql = from_reconstruction((w0[0] - s0, w0[1] - s1, w0[2] - s2), p)
    qr = from_reconstruction((w0[0] + s0, w0[1] + s1, w0[2] + s2), p)
    if not (admissible(ql, p) and admissible(qr, p)):
        return q0, q0, r0, r0
    # the faces' depths by Halley's iteration from the cell's (where ``newton``)
    h_near = h0 if newton else 0.0
    hl, wl, regime_l, iwl, al, ul = _face_state(ql, p, h_near)
    hr, wr, regime_r, iwr, ar, ur = _face_state(qr, p, h_near)
    if not (face_speed_admissible(hl, ul, h0, regime0, u0, ql[1] - q0[1], p)
            and face_speed_admissible(hr, ur, h0, regime0, u0, qr[1] - q0[1], p)):
        return q0, q0, r0, r0
    # Hancock predictor: both faces move by the cell's own jump over dt/2, with the friction
    # over dt/2 (scheme._faces)
    fl = flux_of(ql[2], hl, iwl, al, p)
    fr = flux_of(qr[2], hr, iwr, ar, p)
    if regime_l == regime_r:
        a = (fr[0] - fl[0], fr[1] - fl[1], (fr[2] - fl[2]) + ncp_integral_of(hl, wl, ql[1], hr, wr, qr[1], p[P_G]))
    else:
        a = path_jump_fluxes(GRANULAR, ql, qr, fl, fr, p)
    ql = gf.predictor_source_known(ql, wl, (ql[0] - half * a[0], ql[1] - half * a[1], ql[2] - half * a[2]),
                                   p, half_dt)
    qr = gf.predictor_source_known(qr, wr, (qr[0] - half * a[0], qr[1] - half * a[1], qr[2] - half * a[2]),
                                   p, half_dt)
    if not (admissible(ql, p) and admissible(qr, p)):
        return q0, q0, r0, r0
    rl = gc.cell_row(ql, p, r0[gc.ROW_LO], r0[gc.ROW_HI], hl if newton else 0.0, newton)
    rr = gc.cell_row(qr, p, r0[gc.ROW_LO], r0[gc.ROW_HI], hr if newton else 0.0, newton)
    if not (face_speed_admissible(rl[gc.ROW_H], rl[gc.ROW_SPEED], h0, regime0, u0, ql[1] - q0[1], p)
            and face_speed_admissible(rr[gc.ROW_H], rr[gc.ROW_SPEED], h0, regime0, u0, qr[1] - q0[1], p)):
        return q0, q0, r0, r0
    return ql, qr, rl, rr


@nb.njit(cache=True, error_model="numpy")
def advance_granular(solver, order, limiter, q, q_new, p, geometry, dt, dx, ng, boundary_flux, rows, rows_new,
                     fresh, newton):
    """``scheme.advance`` for the granular model (same arguments and returns), reading the rows of
    q from ``rows`` (every row recomputed if ``fresh``, the ghost rows always) and writing those
    of the new state into ``rows_new``."""
    n = q.shape[0] - 2 * ng
    n_total = q.shape[0]
    if fresh:
        fill_rows(q, rows, p, geometry, 0, n_total)
    else:
        fill_rows(q, rows, p, geometry, 0, ng)
        fill_rows(q, rows, p, geometry, ng + n, n_total)
    r = dt / dx
    half = 0.5 * r
    half_dt = 0.5 * dt
    second = order == 2
    evolving = geometry.shape[1] > EVOLVING_FIELD
    p_prev = with_geometry(p, geometry[ng - 1, 0], geometry[ng - 1, 1])
    p_i = with_geometry(p, geometry[ng, 0], geometry[ng, 1])
    p_next = with_geometry(p, geometry[ng + 1, 0], geometry[ng + 1, 1])
    if second:
        p_first = with_geometry(p, geometry[ng - 2, 0], geometry[ng - 2, 1])
        wa = to_reconstruction(_load(q, ng - 2), p_first)
        wb = to_reconstruction(_load(q, ng - 1), p_prev)
        wc = to_reconstruction(_load(q, ng), p_i)
        _, qr_prev, _, rr_prev = _face_rows(limiter, _seen_from(GRANULAR, wa, _load(q, ng - 2), p_first, p_prev),
                                            wb, _seen_from(GRANULAR, wc, _load(q, ng), p_i, p_prev),
                                            _load(q, ng - 1), _row(rows, ng - 1), p_prev, half, half_dt, newton)
        wd = to_reconstruction(_load(q, ng + 1), p_next)
        ql_next, qr_next, rl_next, rr_next = _face_rows(
            limiter, _seen_from(GRANULAR, wb, _load(q, ng - 1), p_prev, p_i), wc,
            _seen_from(GRANULAR, wd, _load(q, ng + 1), p_next, p_i), _load(q, ng), _row(rows, ng), p_i,
            half, half_dt, newton)
        wb, wc = wc, wd
    else:
        qr_prev = _load(q, ng - 1)
        rr_prev = _row(rows, ng - 1)
        ql_next = _load(q, ng)
        rl_next = _row(rows, ng)
        qr_next = ql_next
        rr_next = rl_next
    dm, dp_prev, smax = _interface(solver, qr_prev, ql_next, rr_prev, rl_next, p_prev, p_i, newton)
    f_prev = _flux(rr_prev)
    b_prev = p_prev[P_WIDTH]
    for k in range(3):
        boundary_flux[0, k] = b_prev * (f_prev[k] + dm[k])
    removed = 0.0
    s_new = 0.0
    bad = -1
    b_last = b_prev
    for i in range(ng, ng + n):
        p_i = with_geometry(p, geometry[i, 0], geometry[i, 1])
        p_next = with_geometry(p, geometry[i + 1, 0], geometry[i + 1, 1])
        q0 = _load(q, i)
        r0 = _row(rows, i)
        ql_i = ql_next
        qr_i = qr_next
        rl_i = rl_next
        rr_i = rr_next
        if second:
            p_far = with_geometry(p, geometry[i + 2, 0], geometry[i + 2, 1])
            wd = to_reconstruction(_load(q, i + 2), p_far)
            ql_next, qr_next, rl_next, rr_next = _face_rows(
                limiter, _seen_from(GRANULAR, wb, q0, p_i, p_next), wc,
                _seen_from(GRANULAR, wd, _load(q, i + 2), p_far, p_next), _load(q, i + 1), _row(rows, i + 1),
                p_next, half, half_dt, newton)
            wb, wc = wc, wd
        else:
            ql_next = _load(q, i + 1)
            rl_next = _row(rows, i + 1)
            qr_next = ql_next
            rr_next = rl_next
        dm, dp, s = _interface(solver, qr_i, ql_next, rr_i, rl_next, p_i, p_next, newton)
        if s > smax:
            smax = s
        qn = conservative_update(q0, r, dp_prev, dm, _path_jump(ql_i, qr_i, rl_i, rr_i, p_i) if second else NO_JUMP)
        q_half = (0.5 * (ql_i[0] + qr_i[0]), 0.5 * (ql_i[1] + qr_i[1]), 0.5 * (ql_i[2] + qr_i[2]))
        # the friction weighs the layer of the cell's row (its W and regime before the step) and
        # hands back the new state's recovery where it made it
        # (and its depth: the recoveries' Halley steps start there where ``newton``); at second
        # order the layer at t + dt/2 is the mean of the predicted faces' rows where ``newton``
        # (the generic step recovers their mean state: the two differ by O(dx^2) where the flow is
        # smooth, and are the same where the cell is not reconstructed)
        h_near = r0[gc.ROW_H] if newton else 0.0
        layer_half = (-1.0, -1.0, -1)
        p_src = p_i
        if second and evolving:
            # the source acts on the layer above the static bed at t + dt/2 (scheme.advance)
            p_src = with_geometry(p, geometry[i, 0], ge.half_step_bed(
                q0, q_half, _load(q, i - 1), _load(q, i + 1), p_i, dt, dx, geometry[i, FIELD_FLOOR],
                geometry[i - 1, 1], geometry[i + 1, 1]))
        if second and newton and p_src[P_GEOMETRY] == p_i[P_GEOMETRY]:
            layer_half = (0.5 * (rl_i[gc.ROW_H] + rr_i[gc.ROW_H]), 0.5 * (rl_i[gc.ROW_W] + rr_i[gc.ROW_W]),
                          int(rl_i[gc.ROW_REGIME]) if rl_i[gc.ROW_REGIME] == rr_i[gc.ROW_REGIME] else -1)
        qn, lost, known, h, w, regime = gf.source_step_known(qn, q0, r0[gc.ROW_W], int(r0[gc.ROW_REGIME]),
                                                             h_near, q_half, layer_half, p_src, dt, second)
        removed += lost * p_i[P_WIDTH]
        p_new = p_i
        if evolving:
            # the erosion law's static bed; grains its deposition rate buries stop (Q3 may drop)
            z_new, q3_new = ge.bed_update(qn, _load(q, i - 1), _load(q, i + 1), p_i, dt, dx,
                                          geometry[i, FIELD_FLOOR], geometry[i - 1, 1], geometry[i + 1, 1])
            known = known and z_new == p_src[P_GEOMETRY] and q3_new == qn[2]
            qn = (qn[0], qn[1], q3_new)
            geometry[i, EVOLVING_FIELD] = z_new
            p_new = with_geometry(p, geometry[i, 0], z_new)
        _store(q_new, i, qn)
        if known:
            row_new = gc.row_of(qn, p_new, h, w, regime, r0[gc.ROW_LO], r0[gc.ROW_HI], newton)
        else:
            row_new = gc.cell_row(qn, p_new, r0[gc.ROW_LO], r0[gc.ROW_HI], h_near, newton)
        stored = _load(q_new, i)
        if stored[0] == qn[0] and stored[1] == qn[1] and stored[2] == qn[2]:
            gc.store_row(rows_new, i, row_new)
        else:
            # float32 storage rounded the state: the next step reads the rounded one (the new
            # state's speed check below stays on qn, as in scheme.advance)
            gc.store_row(rows_new, i, gc.cell_row(stored, p_new, r0[gc.ROW_LO], r0[gc.ROW_HI], h_near, newton))
        if bad < 0:
            if not (math.isfinite(qn[0]) and math.isfinite(qn[1]) and math.isfinite(qn[2])
                    and math.isfinite(p_new[P_GEOMETRY])) \
                    or not admissible(qn, p_new):
                bad = i - ng
            else:
                a_new = max(abs(row_new[gc.ROW_LO]), abs(row_new[gc.ROW_HI]))
                if a_new > s_new:
                    s_new = a_new
        dp_prev = dp
        b_last = geometry[i, 0]
        f_r = _flux(rr_i)
    for k in range(3):
        boundary_flux[1, k] = b_last * (f_r[k] + dm[k])
    return smax, s_new, bad, removed
