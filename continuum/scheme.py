"""One explicit finite volume step of a path-conservative scheme (numba kernels).

    Q_i^{n+1} = Q_i^n - dt/dx (D+_{i-1/2} + D-_{i+1/2} + internal_i) + dt S_i

First order: piecewise-constant states, no internal term. Second order:
MUSCL-Hancock. Cells are reconstructed linearly in the model's reconstruction
variables (for shallow water the free surface, so the lake at rest stays
exact), the boundary values are advanced half a step with the cell's own
path-conservative jump, and the internal term is the same jump between the
evolved boundary values. A cell whose reconstruction or predictor leaves the
admissible set (negative depth) falls back to first order.

Arrays hold ``ng`` ghost cells on each side; the ghosts are filled by
``fill_ghosts`` before each step.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from continuum import model_table as mt
from continuum.reconstruction import limited_slope
from continuum.riemann import N_SCRATCH, fluctuations, path_jump

N_GHOST = 2

TRANSMISSIVE = 0
WALL = 1
PERIODIC = 2
INFLOW = 3


def scratch(n_vars: int) -> np.ndarray:
    return np.zeros((N_SCRATCH, mt.MAX_VARS), dtype=np.float64)


@nb.njit(cache=True)
def fill_ghosts(q, ng, kind_left, kind_right, value_left, mask_left, value_right, mask_right, momentum):
    """Fill ghost cells for transmissive, wall, periodic or inflow boundaries.

    Inflow prescribes the components with mask = 1 (values given for this time)
    and extrapolates the others from the first interior cell.
    """
    n_total, nv = q.shape
    n = n_total - 2 * ng
    for g in range(ng):
        il = ng - 1 - g          # ghost index on the left
        ir = ng + n + g          # ghost index on the right
        # left
        if kind_left == PERIODIC:
            src = ng + n - 1 - g
            for k in range(nv):
                q[il, k] = q[src, k]
        elif kind_left == WALL:
            src = ng + g
            for k in range(nv):
                q[il, k] = q[src, k]
            q[il, momentum] = -q[src, momentum]
        else:
            for k in range(nv):
                q[il, k] = q[ng, k]
            if kind_left == INFLOW:
                for k in range(nv):
                    if mask_left[k]:
                        q[il, k] = value_left[k]
        # right
        if kind_right == PERIODIC:
            src = ng + g
            for k in range(nv):
                q[ir, k] = q[src, k]
        elif kind_right == WALL:
            src = ng + n - 1 - g
            for k in range(nv):
                q[ir, k] = q[src, k]
            q[ir, momentum] = -q[src, momentum]
        else:
            for k in range(nv):
                q[ir, k] = q[ng + n - 1, k]
            if kind_right == INFLOW:
                for k in range(nv):
                    if mask_right[k]:
                        q[ir, k] = value_right[k]


@nb.njit(cache=True)
def max_speed(model, q, p, ng, lam):
    """Largest |eigenvalue| over the interior cells (for choosing dt)."""
    n_total, nv = q.shape
    s = 0.0
    for i in range(ng, n_total - ng):
        mt.eigenvalues(model, q[i], p, lam)
        for k in range(nv):
            a = abs(lam[k])
            if a > s:
                s = a
    return s


@nb.njit(cache=True)
def _reconstruct(model, limiter, q, p, dt, dx, ng, face_l, face_r, work, wbuf):
    """Boundary-extrapolated, half-step-evolved states of cells ng-1 .. ng+n."""
    n_total, nv = q.shape
    wm = wbuf[0, :nv]
    w0 = wbuf[1, :nv]
    wp = wbuf[2, :nv]
    wl = wbuf[3, :nv]
    wr = wbuf[4, :nv]
    adq = wbuf[5, :nv]
    half = 0.5 * dt / dx
    for i in range(ng - 1, n_total - ng + 1):
        mt.to_reconstruction(model, q[i - 1], p, wm)
        mt.to_reconstruction(model, q[i], p, w0)
        mt.to_reconstruction(model, q[i + 1], p, wp)
        for k in range(nv):
            slope = limited_slope(limiter, w0[k] - wm[k], wp[k] - w0[k])
            wl[k] = w0[k] - 0.5 * slope
            wr[k] = w0[k] + 0.5 * slope
        ql = face_l[i]
        qr = face_r[i]
        mt.from_reconstruction(model, wl, p, ql)
        mt.from_reconstruction(model, wr, p, qr)
        if not (mt.admissible(model, ql, p) and mt.admissible(model, qr, p)):
            for k in range(nv):
                ql[k] = q[i, k]
                qr[k] = q[i, k]
            continue
        # Hancock predictor: both faces move by the cell's own jump over dt/2.
        path_jump(model, ql, qr, p, adq, work)
        for k in range(nv):
            ql[k] -= half * adq[k]
            qr[k] -= half * adq[k]
        if not (mt.admissible(model, ql, p) and mt.admissible(model, qr, p)):
            for k in range(nv):
                ql[k] = q[i, k]
                qr[k] = q[i, k]


@nb.njit(cache=True)
def advance(model, solver, order, limiter, q, q_new, p, dt, dx, ng,
            face_l, face_r, work, wbuf, boundary_flux):
    """One step from q (ghosts filled) into q_new (interior cells).

    Returns (largest signal speed used, mixture volume removed by the source).
    boundary_flux[0] and [1] receive the numerical fluxes F(ql) + D- through
    the left and right boundary faces (meaningful for the conservative
    components), so that a run can close its conservation budget.
    """
    n_total, nv = q.shape
    n = n_total - 2 * ng
    dm = wbuf[6, :nv]
    dp = wbuf[7, :nv]
    dp_prev = wbuf[8, :nv]
    fbuf = wbuf[9, :nv]
    internal = wbuf[10, :nv]
    if order == 2:
        _reconstruct(model, limiter, q, p, dt, dx, ng, face_l, face_r, work, wbuf)
    else:
        for i in range(ng - 1, ng + n + 1):
            for k in range(nv):
                face_l[i, k] = q[i, k]
                face_r[i, k] = q[i, k]
    r = dt / dx
    smax = 0.0
    removed = 0.0
    # interface ng-1/2 (left boundary face)
    s = fluctuations(solver, model, face_r[ng - 1], face_l[ng], p, dm, dp_prev, work)
    smax = max(smax, s)
    mt.flux(model, face_r[ng - 1], p, fbuf)
    for k in range(nv):
        boundary_flux[0, k] = fbuf[k] + dm[k]
    for i in range(ng, ng + n):
        s = fluctuations(solver, model, face_r[i], face_l[i + 1], p, dm, dp, work)
        if s > smax:
            smax = s
        if order == 2:
            path_jump(model, face_l[i], face_r[i], p, internal, work)
            for k in range(nv):
                q_new[i, k] = q[i, k] - r * (dp_prev[k] + dm[k] + internal[k])
        else:
            for k in range(nv):
                q_new[i, k] = q[i, k] - r * (dp_prev[k] + dm[k])
        for k in range(nv):
            dp_prev[k] = dp[k]
        removed += mt.source_step(model, q_new[i], p, dt)
    mt.flux(model, face_r[ng + n - 1], p, fbuf)
    for k in range(nv):
        boundary_flux[1, k] = fbuf[k] + dm[k]
    return smax, removed


@nb.njit(cache=True)
def first_bad_cell(model, q, p, ng):
    """Index (interior numbering) of the first non-finite or inadmissible cell, or -1."""
    n_total, nv = q.shape
    for i in range(ng, n_total - ng):
        for k in range(nv):
            if not math.isfinite(q[i, k]):
                return i - ng
        if not mt.admissible(model, q[i], p):
            return i - ng
    return -1
