"""Single-layer shallow-water equations with bathymetry, as a path-conservative system.

State q = (h, hu, b): depth, discharge and bed elevation; b is carried as a
variable with zero flux so that the bed slope term g h b_x becomes the
non-conservative product B(q) q_x and the scheme can be well-balanced.
Parameters p = (g, h_dry).

All functions are numba kernels on small arrays; the Python-facing model
description is in ``continuum.models``.
"""
from __future__ import annotations

import math

import numba as nb

N_VARS = 3
P_GRAVITY = 0
P_H_DRY = 1


@nb.njit(cache=True)
def _velocity(h, hu, h_dry):
    # Desingularised velocity: hu/h away from dry cells, smoothly to 0 as h -> 0,
    # so that nearly dry cells never produce huge speeds from round-off in hu.
    if h <= 0.0:
        return 0.0
    if h >= h_dry:
        return hu / h
    return 2.0 * h * hu / (h * h + h_dry * h_dry)


@nb.njit(cache=True)
def flux(q, p, f):
    h = q[0]
    hu = q[1]
    u = _velocity(h, hu, p[P_H_DRY])
    f[0] = hu
    f[1] = hu * u + 0.5 * p[P_GRAVITY] * h * h
    f[2] = 0.0


@nb.njit(cache=True)
def ncp(q, dq, p, out):
    """B(q) dq: the bed-slope force g h db."""
    out[0] = 0.0
    out[1] = p[P_GRAVITY] * q[0] * dq[2]
    out[2] = 0.0


@nb.njit(cache=True)
def jacobian(q, p, a):
    """Quasi-linear matrix A = dF/dq + B(q)."""
    h = q[0]
    u = _velocity(h, q[1], p[P_H_DRY])
    c2 = p[P_GRAVITY] * max(h, 0.0)
    for i in range(3):
        for j in range(3):
            a[i, j] = 0.0
    a[0, 1] = 1.0
    a[1, 0] = c2 - u * u
    a[1, 1] = 2.0 * u
    a[1, 2] = c2


@nb.njit(cache=True)
def eigenvalues(q, p, lam):
    h = q[0]
    u = _velocity(h, q[1], p[P_H_DRY])
    c = math.sqrt(p[P_GRAVITY] * max(h, 0.0))
    lam[0] = u - c
    lam[1] = 0.0
    lam[2] = u + c


@nb.njit(cache=True)
def signal_speeds(ql, qr, p):
    """Bounds (s_left, s_right) of the wave speeds of the Riemann problem (ql, qr).

    Einfeldt-type bounds, with the dry-front speeds u -/+ 2c when one side is dry.
    """
    g = p[P_GRAVITY]
    h_dry = p[P_H_DRY]
    hl = max(ql[0], 0.0)
    hr = max(qr[0], 0.0)
    ul = _velocity(hl, ql[1], h_dry)
    ur = _velocity(hr, qr[1], h_dry)
    cl = math.sqrt(g * hl)
    cr = math.sqrt(g * hr)
    if hl <= h_dry and hr <= h_dry:
        return 0.0, 0.0
    if hl <= h_dry:
        return ur - 2.0 * cr, ur + cr
    if hr <= h_dry:
        return ul - cl, ul + 2.0 * cl
    # Roe averages
    sl = math.sqrt(hl)
    sr = math.sqrt(hr)
    u_roe = (sl * ul + sr * ur) / (sl + sr)
    c_roe = math.sqrt(0.5 * g * (hl + hr))
    return min(ul - cl, u_roe - c_roe), max(ur + cr, u_roe + c_roe)


@nb.njit(cache=True)
def abs_matrix_times(q, dq, p, out):
    """|A(q)| dq from the eigen-decomposition of A (for the Osher/DOT solver).

    Closed form: dq is split on the right eigenvectors r(u-c) = (1, u-c, 0),
    r(0) = (c^2, 0, u^2-c^2), r(u+c) = (1, u+c, 0); the stationary field has
    |lambda| = 0 and drops out.
    """
    g = p[P_GRAVITY]
    h = max(q[0], 0.0)
    u = _velocity(h, q[1], p[P_H_DRY])
    c2 = g * h
    c = math.sqrt(c2)
    if c < 1e-12:
        # Dry: all three speeds collapse onto u.
        au = abs(u)
        out[0] = au * dq[0]
        out[1] = au * dq[1]
        out[2] = 0.0
        return
    den = u * u - c2
    # Keep the resonant (critical-flow) denominator away from zero, with its sign.
    tiny = 1e-12 * c2
    if abs(den) < tiny:
        den = tiny if den >= 0.0 else -tiny
    a2 = dq[2] / den
    s = dq[0] - a2 * c2
    d = (dq[1] - u * s) / c
    a1 = 0.5 * (s - d)
    a3 = 0.5 * (s + d)
    l1 = abs(u - c)
    l3 = abs(u + c)
    out[0] = l1 * a1 + l3 * a3
    out[1] = l1 * a1 * (u - c) + l3 * a3 * (u + c)
    out[2] = 0.0


@nb.njit(cache=True)
def intermediate_fields(q, p, lam, r, l):
    """The stationary (bed-step) field for HLLEM: returns how many fields it filled.

    lambda = 0, r = (c^2, 0, u^2 - c^2), l = (0, 0, 1/(u^2 - c^2)) so that l r = 1.
    Near critical flow the field is dropped (HLLEM falls back to HLL there).
    """
    h = max(q[0], 0.0)
    u = _velocity(h, q[1], p[P_H_DRY])
    c2 = p[P_GRAVITY] * h
    den = u * u - c2
    if c2 <= 0.0 or abs(den) < 1e-10 * c2:
        return 0
    lam[0] = 0.0
    r[0, 0] = c2
    r[1, 0] = 0.0
    r[2, 0] = den
    l[0, 0] = 0.0
    l[0, 1] = 0.0
    l[0, 2] = 1.0 / den
    return 1


@nb.njit(cache=True)
def dissipation_jump(ql, qr, p, out):
    """The jump Rusanov's viscosity acts on: free surface, discharge, no bed.

    Diffusing eta = h + b instead of h keeps the lake at rest exact.
    """
    out[0] = (qr[0] + qr[2]) - (ql[0] + ql[2])
    out[1] = qr[1] - ql[1]
    out[2] = 0.0


@nb.njit(cache=True)
def to_reconstruction(q, p, w):
    """Reconstruct (eta, hu, b): eta is flat at rest, which keeps well-balancing."""
    w[0] = q[0] + q[2]
    w[1] = q[1]
    w[2] = q[2]


@nb.njit(cache=True)
def from_reconstruction(w, p, q):
    q[0] = w[0] - w[2]
    q[1] = w[1]
    q[2] = w[2]


@nb.njit(cache=True)
def admissible(q, p):
    return q[0] >= 0.0


@nb.njit(cache=True)
def source_step(q, p, dt):
    """No source: the bed slope is the non-conservative product. Dry cells lose momentum."""
    if q[0] < p[P_H_DRY]:
        q[1] = q[0] * _velocity(q[0], q[1], p[P_H_DRY])
    return 0.0
