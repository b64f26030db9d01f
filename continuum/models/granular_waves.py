"""Wave structure of the granular model: the quasi-linear matrix A(Q), its eigenvalues
(closed-form cubic), signal speeds, |A| applied to a jump and the interface terms
the Riemann solvers need. State and parameters: :mod:`continuum.models.granular`.
"""
from __future__ import annotations

import math

import numba as nb
# (the kernels divide by no quantity that can be 0, and take error_model="numpy": see the
# docstring of continuum.models.granular)

from continuum.models.granular import (
    P_BETA,
    P_CSTAR,
    P_G,
    P_WEPS,
    _dinv_w,
    _grad_h,
    _grad_w,
    _inv_w,
    _recover,
    alpha_and_slope,
)


@nb.njit(cache=True, error_model="numpy")
def _jac(q, p):
    """A = dF/dQ + B(Q) as a 9-tuple (row major), analytic in every regime of the recovery.

    The shape factor alpha(C) of the fluxes h U = Q3 / (alpha C) and beta C h U^2 =
    beta Q3^2 / (alpha^2 W) varies with C = W / h: its gradient enters through
    grad(1/alpha) = -alpha'(C) / alpha^2 grad C, grad C = (h grad W - W grad h) / h^2."""
    h, w, regime = _recover(q, p)
    alpha, slope = alpha_and_slope(w / h, p)
    return jac_of(q, p, h, w, regime, _inv_w(w, p[P_WEPS]), alpha, slope)


@nb.njit(cache=True, error_model="numpy")
def jac_of(q, p, h, w, regime, iw, alpha, slope):
    """``_jac`` from the recovered (h, W, regime), 1/W and (alpha, d alpha/dC) of the state."""
    g = p[P_G]
    q3 = q[2]
    dh0, dh1, dh2 = _grad_h(q, p, h, regime)
    dw0, dw1, dw2 = _grad_w(q, p, h, w, regime)
    diw = _dinv_w(w, p[P_WEPS])
    ia = 1.0 / alpha
    # grad(1/alpha) = -alpha' ia^2 (h grad W - W grad h) / h^2 (1/h^2 apart: it does not wait
    # for alpha's exp)
    ih2 = 1.0 / (h * h)
    k = -slope * ia * ia * ih2
    di0 = k * (h * dw0 - w * dh0)
    di1 = k * (h * dw1 - w * dh1)
    di2 = k * (h * dw2 - w * dh2)
    f2 = h * q3 * iw                      # the mixture flux times alpha
    a10 = (dh0 * q3 * iw + h * q3 * diw * dw0) * ia + f2 * di0
    a11 = (dh1 * q3 * iw + h * q3 * diw * dw1) * ia + f2 * di1
    a12 = (dh2 * q3 * iw + h * iw + h * q3 * diw * dw2) * ia + f2 * di2
    # row 3: d(beta Q3^2 iw / alpha^2) + g W e2 + (g/2)(h grad W - W grad h)
    kb = p[P_BETA] * ia * ia
    f3 = 2.0 * p[P_BETA] * q3 * q3 * iw * ia     # d(beta Q3^2 iw ia^2)/d(ia)
    a20 = kb * q3 * q3 * diw * dw0 + f3 * di0 + 0.5 * g * (h * dw0 - w * dh0)
    a21 = kb * q3 * q3 * diw * dw1 + f3 * di1 + g * w + 0.5 * g * (h * dw1 - w * dh1)
    a22 = kb * (2.0 * q3 * iw + q3 * q3 * diw * dw2) + f3 * di2 + 0.5 * g * (h * dw2 - w * dh2)
    return (0.0, 0.0, 1.0, a10, a11, a12, a20, a21, a22)


@nb.njit(cache=True, error_model="numpy")
def jacobian(q, p, a):
    """Quasi-linear matrix A = dF/dQ + B(Q), written into the 3x3 array a."""
    j = _jac((q[0], q[1], q[2]), p)
    for r in range(3):
        for c in range(3):
            a[r, c] = j[3 * r + c]


_SIN_120 = math.sqrt(3.0) / 2.0


@nb.njit(cache=True, error_model="numpy")
def _cubic_roots(j):
    """Eigenvalues of the 3x3 matrix j (9-tuple) from its characteristic polynomial.

    Returns (real, l0, l1, l2), sorted. real is False when two roots are complex,
    a +- ib: then (l0, l1, l2) = (a - |b|, real root, a + |b|) sorted, a bound on
    the wave speeds for the CFL condition and the signal speeds.
    """
    tr, m2, det = char_poly(j)
    return roots_of(tr, m2, det)


@nb.njit(cache=True, error_model="numpy")
def char_poly(j):
    """(tr, m2, det) of the 3x3 matrix j: det(lambda I - A) = lambda^3 - tr lambda^2 + m2 lambda - det."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = j
    tr = a00 + a11 + a22
    m2 = a00 * a11 - a01 * a10 + a00 * a22 - a02 * a20 + a11 * a22 - a12 * a21
    det = (a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20)
           + a02 * (a10 * a21 - a11 * a20))
    return tr, m2, det


@nb.njit(cache=True, error_model="numpy")
def roots_of(tr, m2, det):
    """``_cubic_roots`` of the characteristic polynomial (tr, m2, det)."""
    # det(lambda I - A) = lambda^3 - tr lambda^2 + m2 lambda - det; lambda = t + tr/3 gives
    # the depressed cubic t^3 + P t + Q = 0
    s = tr / 3.0
    P = m2 - tr * tr / 3.0
    Q = -2.0 * tr * tr * tr / 27.0 + tr * m2 / 3.0 - det
    disc = -(4.0 * P * P * P + 27.0 * Q * Q)
    scale = max(abs(P) ** 1.5, abs(Q), 1e-300)
    real = True
    if P < 0.0 and disc >= -1e-10 * scale * scale:
        r = 2.0 * math.sqrt(-P / 3.0)
        arg = 3.0 * Q / (P * r)
        arg = min(1.0, max(-1.0, arg))
        th = math.acos(arg) / 3.0
        # cos(th - 2 pi/3) and cos(th - 4 pi/3) from cos th and sin th: one cos, one sin
        ct = math.cos(th)
        st = math.sin(th)
        x0 = r * ct + s
        x1 = r * (-0.5 * ct + _SIN_120 * st) + s
        x2 = r * (-0.5 * ct - _SIN_120 * st) + s
    elif P == 0.0 and Q == 0.0:
        x0 = s
        x1 = s
        x2 = s
    else:
        sq = math.sqrt(max(Q * Q / 4.0 + P * P * P / 27.0, 0.0))
        u = -Q / 2.0 + sq
        v = -Q / 2.0 - sq
        u = math.copysign(abs(u) ** (1.0 / 3.0), u)
        v = math.copysign(abs(v) ** (1.0 / 3.0), v)
        t = u + v
        im = abs(u - v) * math.sqrt(3.0) / 2.0
        x1 = t + s
        x0 = -t / 2.0 + s - im
        x2 = -t / 2.0 + s + im
        real = im <= 1e-7 * (abs(t) + math.sqrt(abs(P)) + 1e-300)
    if x0 > x1:
        x0, x1 = x1, x0
    if x1 > x2:
        x1, x2 = x2, x1
    if x0 > x1:
        x0, x1 = x1, x0
    return real, x0, x1, x2


@nb.njit(cache=True, error_model="numpy")
def eigenvalues(q, p):
    real, l0, l1, l2 = _cubic_roots(_jac(q, p))
    return (l0, l1, l2)


@nb.njit(cache=True, error_model="numpy")
def hyperbolic_eigenvalues(q, p):
    """(real, l0, l1, l2): the eigenvalues and whether all three are real."""
    return _cubic_roots(_jac(q, p))


@nb.njit(cache=True, error_model="numpy")
def max_abs_speed(q, p):
    real, l0, l1, l2 = _cubic_roots(_jac(q, p))
    return max(abs(l0), abs(l2))


@nb.njit(cache=True, error_model="numpy")
def signal_speeds(ql, qr, p):
    """Bounds of the wave speeds: the extreme eigenvalues of ql and qr (Davis). The mean
    state's eigenvalues are not added: they cost a third of the interface (the cubic roots
    dominate) and the a posteriori check of the new state's speeds guards the time step."""
    r, a0, a1, a2 = _cubic_roots(_jac(ql, p))
    r, b0, b1, b2 = _cubic_roots(_jac(qr, p))
    return min(a0, b0), max(a2, b2)


@nb.njit(cache=True, error_model="numpy")
def _eigvec(j, lam):
    """A right eigenvector of j for lam: the largest cross product of two rows of j - lam I."""
    r0 = (j[0] - lam, j[1], j[2])
    r1 = (j[3], j[4] - lam, j[5])
    r2 = (j[6], j[7], j[8] - lam)
    best = -1.0
    v = (0.0, 0.0, 0.0)
    for k in range(3):
        if k == 0:
            x, y = r0, r1
        elif k == 1:
            x, y = r1, r2
        else:
            x, y = r2, r0
        c0 = x[1] * y[2] - x[2] * y[1]
        c1 = x[2] * y[0] - x[0] * y[2]
        c2 = x[0] * y[1] - x[1] * y[0]
        n = c0 * c0 + c1 * c1 + c2 * c2
        if n > best:
            best = n
            v = (c0, c1, c2)
    n = math.sqrt(best) if best > 0.0 else 1.0
    return (v[0] / n, v[1] / n, v[2] / n)


# Largest condition number of the eigenvector matrix R (unit columns) for which R |Lambda| R^-1
# is used; above it the eigensystem is too close to defective for the decomposition to be
# trusted in double precision (8 digits left) and |A| is bounded by rho I instead.
COND_MAX = 1e8


@nb.njit(cache=True, error_model="numpy")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@nb.njit(cache=True, error_model="numpy")
def eigensystem(q, p):
    """(ok, (l0, l1, l2), (v0, v1, v2), (w0, w1, w2), det, cond) of A(q): unit right
    eigenvectors v_k, and the rows w_k of det R^-1 (w0 = v1 x v2, ...), so that
    R^-1 e = (w_k . e / det)_k.

    ok is False where the eigenvalues are complex or coincide (relative gap below 1e-9) or
    where cond(R) > COND_MAX. cond is the Frobenius condition number |R|_F |R^-1|_F
    (|R|_F = sqrt 3 for unit columns), an upper bound of the 2-norm one and at most three
    times it. The decision is on R's conditioning only: |A| = R |Lambda| R^-1 of a non-normal
    A legitimately has a norm well above the spectral radius."""
    j = _jac(q, p)
    real, l0, l1, l2 = _cubic_roots(j)
    lam = (l0, l1, l2)
    z = (0.0, 0.0, 0.0)
    scale = 0.0
    for k in range(9):
        scale = max(scale, abs(j[k]))
    if not real or min(l1 - l0, l2 - l1) <= 1e-9 * scale:
        return False, lam, (z, z, z), (z, z, z), 0.0, math.inf
    v0 = _eigvec(j, l0)
    v1 = _eigvec(j, l1)
    v2 = _eigvec(j, l2)
    w0 = _cross(v1, v2)
    w1 = _cross(v2, v0)
    w2 = _cross(v0, v1)
    det = v0[0] * w0[0] + v0[1] * w0[1] + v0[2] * w0[2]
    nw = 0.0
    for w in (w0, w1, w2):
        nw += w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    cond = math.sqrt(3.0 * nw) / abs(det) if det != 0.0 else math.inf
    return cond <= COND_MAX, lam, (v0, v1, v2), (w0, w1, w2), det, cond


@nb.njit(cache=True, error_model="numpy")
def abs_matrix_times(q, dq, b, p):
    """|A(q)| dq = R |Lambda| R^-1 dq for the DOT Osher solver; b is the interface's bed-step
    strength (``bed_jump``, along r_bed = (C*, 1, 0)).

    The whole jump goes through the eigen-decomposition, its bed part included. Only at rest
    (q3 = 0, i.e. both ends of the interface at rest) is b r_bed left out: there it is the
    stationary field (lambda = 0; friction balances the surface slope), so a resting
    deposit of any shape gets no dissipation and stays exactly at rest. Where the
    eigensystem fails ``eigensystem``'s test (complex, degenerate, cond(R) > COND_MAX)
    |A| is bounded by the spectral radius times the identity (Rusanov-like)."""
    e = (dq[0], dq[1], dq[2])
    if q[2] == 0.0:
        e = (dq[0] - b * p[P_CSTAR], dq[1] - b, dq[2])
    ok, lam, v, w, det, cond = eigensystem(q, p)
    if not ok:
        rho = max(abs(lam[0]), abs(lam[2]))
        return (rho * e[0], rho * e[1], rho * e[2])
    t0 = t1 = t2 = 0.0
    for k in range(3):
        a = abs(lam[k]) * (w[k][0] * e[0] + w[k][1] * e[1] + w[k][2] * e[2]) / det
        t0 += a * v[k][0]
        t1 += a * v[k][1]
        t2 += a * v[k][2]
    return (t0, t1, t2)


@nb.njit(cache=True, error_model="numpy")
def _minmod(a, b):
    if a * b <= 0.0:
        return 0.0
    return a if abs(a) < abs(b) else b


@nb.njit(cache=True, error_model="numpy")
def bed_jump(ql, qr, p):
    """Strength of the bed step across an interface, along r = (C*, 1, 0): the jump of
    eta that is not a step of the flowing layer, d eta - minmod(d eta, d h).

    It is the whole jump where h is continuous (a resting deposit, the bed under a
    uniform flow: resolved exactly, no diffusion) and zero where the surface is
    continuous but h jumps (a column flowing down to the rigid base next to a
    resting layer). Unlike grad z_b . dq it stays bounded as M -> 0, where the
    closure depth (K / M)^(2/3) is hypersensitive to M.
    """
    hl, wl, rl = _recover(ql, p)
    hr, wr, rr = _recover(qr, p)
    return bed_jump_of(ql, qr, hl, hr)


@nb.njit(cache=True, error_model="numpy")
def bed_jump_of(ql, qr, hl, hr):
    """``bed_jump`` from the two states' recovered depths."""
    d_eta = qr[1] - ql[1]
    return d_eta - _minmod(d_eta, hr - hl)


@nb.njit(cache=True, error_model="numpy")
def intermediate_field(ql, qr, p):
    """The middle field for HLLEM across (ql, qr): (present, lambda, r, strength).

    At rest (both states without momentum) it is the bed step: r = (C*, 1, 0), lambda = 0,
    the strength from ``bed_jump``, so a resting deposit of any shape gets no diffusion. In
    moving flow it is the middle eigenpair (r, and the left
    eigenvector l with l . r = 1, strength l . dq) of the mean of the two states' matrices
    (``mean_jac``) where they share a recovery regime, else of the mean state's matrix;
    (C*, 1, 0) is not an eigenvector there,
    and anti-diffusion along it let round-off grow in a uniform flow (to 14 % in 3 s). Where
    the eigenvalues are complex, or the eigenpair is ill-conditioned (|l| |r| > 1e4), the
    field is dropped (HLL). A uniform flow is kept either way: identical jumps at every
    interface give identical dissipation, which cancels in each cell.
    """
    if ql[2] == 0.0 and qr[2] == 0.0:
        return True, 0.0, (p[P_CSTAR], 1.0, 0.0), bed_jump(ql, qr, p)
    hl, wl, rl = _recover(ql, p)
    hr, wr, rr = _recover(qr, p)
    if rl == rr:
        al, sl = alpha_and_slope(wl / hl, p)
        ar, sr = alpha_and_slope(wr / hr, p)
        j = mean_jac(jac_of(ql, p, hl, wl, rl, _inv_w(wl, p[P_WEPS]), al, sl),
                     jac_of(qr, p, hr, wr, rr, _inv_w(wr, p[P_WEPS]), ar, sr))
    else:
        j = _jac(mean_state(ql, qr), p)
    real, l0, l1, l2 = _cubic_roots(j)
    if not real:
        return False, 0.0, (0.0, 0.0, 0.0), 0.0
    return middle_field(ql, qr, j, l1)


@nb.njit(cache=True, error_model="numpy")
def mean_state(ql, qr):
    return (0.5 * (ql[0] + qr[0]), 0.5 * (ql[1] + qr[1]), 0.5 * (ql[2] + qr[2]))


@nb.njit(cache=True, error_model="numpy")
def mean_jac(ja, jb):
    """The mean of two states' matrices A, whose middle eigenpair HLLEM resolves between states
    of one recovery regime. (The matrix of the mean state costs a third depth recovery and
    Jacobian per interface, while the two states' own are the cells' (``granular_cells`` rows);
    both are consistent averages, equal for equal states, and differ by O(dq^2) within a
    regime. Across a regime change (a deep layer next to a resting one, at every static-bed
    step of an eroding flow) they differ at O(1), and the mean of the two matrices made the
    erodible dam break hinge on rest_dilation (+11 to +19 % in its eroded depth, a doubled
    peak speed): there the mean state's matrix is used, as before.)"""
    return (0.5 * (ja[0] + jb[0]), 0.5 * (ja[1] + jb[1]), 0.5 * (ja[2] + jb[2]),
            0.5 * (ja[3] + jb[3]), 0.5 * (ja[4] + jb[4]), 0.5 * (ja[5] + jb[5]),
            0.5 * (ja[6] + jb[6]), 0.5 * (ja[7] + jb[7]), 0.5 * (ja[8] + jb[8]))


@nb.njit(cache=True, error_model="numpy")
def middle_field(ql, qr, j, l1):
    """``intermediate_field`` in moving flow, from the interface's matrix j and its middle
    eigenvalue l1."""
    r = _eigvec(j, l1)
    jt = (j[0], j[3], j[6], j[1], j[4], j[7], j[2], j[5], j[8])
    lv = _eigvec(jt, l1)
    lr = lv[0] * r[0] + lv[1] * r[1] + lv[2] * r[2]
    if abs(lr) < 1e-4:
        return False, 0.0, (0.0, 0.0, 0.0), 0.0
    dq0 = qr[0] - ql[0]
    dq1 = qr[1] - ql[1]
    dq2 = qr[2] - ql[2]
    return True, l1, r, (lv[0] * dq0 + lv[1] * dq1 + lv[2] * dq2) / lr


@nb.njit(cache=True, error_model="numpy")
def dissipation_jump(ql, qr, p):
    """The jump Rusanov's viscosity acts on: the whole jump, except at rest (both states
    without momentum), where its bed-step part (``bed_jump`` along (C*, 1, 0)) is left out.

    So a resting deposit of any shape gets no diffusion, and neither does the edge between a
    resting column and its resting neighbour. A uniform flow is kept although its jumps are
    diffused: the jumps, and so their dissipation, are the same at every interface and cancel
    in each cell. Leaving the bed-step part out in moving flow too let round-off grow in a
    uniform flow (to 27 % in 3 s): (C*, 1, 0) is not a characteristic direction there.
    """
    if ql[2] == 0.0 and qr[2] == 0.0:
        hl, wl, rl = _recover(ql, p)
        hr, wr, rr = _recover(qr, p)
        return dissipation_jump_of(ql, qr, hl, hr, p)
    return (qr[0] - ql[0], qr[1] - ql[1], qr[2] - ql[2])


@nb.njit(cache=True, error_model="numpy")
def dissipation_jump_of(ql, qr, hl, hr, p):
    """``dissipation_jump`` from the two states' recovered depths."""
    d0 = qr[0] - ql[0]
    d1 = qr[1] - ql[1]
    d2 = qr[2] - ql[2]
    if ql[2] == 0.0 and qr[2] == 0.0:
        b = bed_jump_of(ql, qr, hl, hr)
        return (d0 - p[P_CSTAR] * b, d1 - b, d2)
    return (d0, d1, d2)
