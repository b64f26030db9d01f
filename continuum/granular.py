"""Depth-integrated dry granular flow over an erodible bed (thesis 7.4.1), as numba kernels.

Conserved state Q = (C h + C* z_b, h + z_b, alpha C h U): solids in the flowing
layer and the bed, mixture (flowing layer + bed) elevation, solids momentum.

    dQ1/dt + d(alpha C h U)/dx                                   = 0
    dQ2/dt + d(h U)/dx                                           = 0
    dQ3/dt + d(beta C h U^2 + g C h^2 / 2)/dx + g C h dz_b/dx     = -C g h sin(phi)

The bed slope enters as the non-conservative product with z_b = Q2 - h(Q),
so B(Q) dQ = (0, 0, g W (dQ2 - grad h . dQ)) with W = C h.

Primitive recovery (exact, closed form for the dilatancy closure
C = C* E1 / (E1 + alpha Fr d/h)): with M = C* Q2 - Q1 = (C* - C) h and
K = |Q3| d / (E1 sqrt g), the closure is M h^(3/2) = K, so

    h = (K / M)^(2/3),  C h = C* h - M,  U = Q3 / (alpha C h),  z_b = Q2 - h.

Where that map has no answer the kernels use a documented rest representation
(see docs/granular-model.md):

- rest (Q3 = 0): the closure gives C = C* for any h, so (Q1, Q2) cannot tell a
  resting layer from the bed. Rest is represented by a resting layer h_r =
  n_r d thick (the thesis's first arrest limit h -> d) with the concentration
  C_r = C* (1 - eps_r): M_r = eps_r C* h_r. It carries weight, so it feels the
  surface slope, and friction holds it exactly while |d eta/dx| <= sin(phi)
  (a Coulomb failure test); it flows where the surface is steeper.
- the flowing depth is h = clamp((K/max(M, M_r))^(2/3), h_r, h_cap): below h_r
  the layer is the resting layer (its concentration C* - M/h_r follows the
  solids it holds); where M < M_r (compact material set in motion, where the
  closure's h -> infinity) the depth is taken as if the layer held M_r. h_cap
  is the erodible column above the rigid base, eta - z_rigid (regime BASE: the
  whole column flows), or the safety bound h_max where no rigid base is given.
- M < 0 (C > C*) cannot be on the closure: the source step dilates such a cell
  back to C* (it adds the mixture volume -M/C*, solids untouched).
- C < 0 (more air than the closure allows at this momentum: friction stopped
  the solids faster than the air left): the layer arrests (deposition).

Parameters p: see the P_* indices; built by ``continuum.models``. The kernels
take and return 3-tuples (the core's interface, docs/contracts.md); the
Jacobian is computed as a 9-tuple so eigenvalues stay off the heap too.
"""
from __future__ import annotations

import math

import numba as nb

N_VARS = 3
P_G = 0
P_CSTAR = 1
P_E1 = 2
P_ALPHA = 3
P_BETA = 4
P_SINPHI = 5
P_D = 6
P_HREST = 7        # resting-layer depth h_r [m]
P_CREST = 8        # resting-layer concentration C_r
P_HMAX = 9         # largest flowing depth the closure may mobilise [m]
P_KAPPA = 10       # d / (E1 sqrt g)
P_RELATION = 11    # concentration closure code (0: dilatancy)
P_WEPS = 12        # C h below which a layer counts as empty (half the resting layer's) [m]
P_ZRIGID = 13      # elevation of the non-erodible base [m] (-1e30: none)
N_PARAMS = 14

# regimes of the depth recovery
REST = 0           # h clamped to h_r (includes Q3 = 0)
FREE = 1           # h from the closure
CAPPED = 2         # h clamped to h_max
FLOOR = 3          # h from the closure with M floored at M_r
BASE = 4           # h = eta - z_rigid: the whole erodible column flows


@nb.njit(cache=True)
def _depth_cap(q, p):
    """(largest flowing depth, regime there): the material above the non-erodible base,
    eta - z_rigid, or the safety bound h_max; never below the resting layer."""
    h_base = q[1] - p[P_ZRIGID]
    if h_base < p[P_HMAX]:
        return max(h_base, p[P_HREST]), BASE
    return p[P_HMAX], CAPPED


@nb.njit(cache=True)
def _recover(q, p):
    """(h, W = C h, regime) from Q. Never fails: every Q maps to h in [h_r, h_cap], 0 <= W <= C* h.

    The closure depth is (K / max(M, M_r))^(2/3): a layer holding less excess air
    than the resting layer (M < M_r, compact material set in motion) takes its
    depth as if it held M_r, so h stays finite and continuous as M -> 0. Where the
    closure asks for more than the erodible column holds (eta - z_rigid), the whole
    column flows: h = eta - z_rigid and C = C* - M/h (regime BASE).
    """
    cs = p[P_CSTAR]
    h_r = p[P_HREST]
    h_cap, cap_regime = _depth_cap(q, p)
    m = cs * q[1] - q[0]
    m_r = (cs - p[P_CREST]) * h_r
    me = max(m, m_r)
    k = p[P_KAPPA] * abs(q[2])
    regime = REST
    h = h_r
    if k > me * h_r * math.sqrt(h_r) and h_cap > h_r:
        if k >= me * h_cap * math.sqrt(h_cap):
            h = h_cap
            regime = cap_regime
        else:
            h = (k / me) ** (2.0 / 3.0)
            regime = FREE if m >= m_r else FLOOR
    w = cs * h - max(m, 0.0)
    if w < 0.0:
        w = 0.0
    return h, w, regime


@nb.njit(cache=True)
def _inv_w(w, w_eps):
    # 1/W away from an empty layer, smoothly to 0 as W -> 0 (like shallow water's dry velocity).
    if w >= w_eps:
        return 1.0 / w
    return 2.0 * w / (w * w + w_eps * w_eps)


@nb.njit(cache=True)
def _dinv_w(w, w_eps):
    if w >= w_eps:
        return -1.0 / (w * w)
    den = w * w + w_eps * w_eps
    return 2.0 * (w_eps * w_eps - w * w) / (den * den)


@nb.njit(cache=True)
def _grad_h(q, p, h, regime):
    if regime == FREE:
        m = p[P_CSTAR] * q[1] - q[0]
        c = (2.0 / 3.0) * h
        return (c / m, -c * p[P_CSTAR] / m, c / q[2])
    if regime == FLOOR:
        return (0.0, 0.0, (2.0 / 3.0) * h / q[2])
    if regime == BASE:
        return (0.0, 1.0, 0.0)
    return (0.0, 0.0, 0.0)


@nb.njit(cache=True)
def _grad_w(q, p, h, w, regime):
    """grad of W = C* h - max(M, 0) (zero where W is clamped at 0)."""
    if w <= 0.0:
        return (0.0, 0.0, 0.0)
    cs = p[P_CSTAR]
    g0, g1, g2 = _grad_h(q, p, h, regime)
    if cs * q[1] - q[0] > 0.0:
        return (cs * g0 + 1.0, cs * g1 - cs, cs * g2)
    return (cs * g0, cs * g1, cs * g2)


@nb.njit(cache=True)
def primitive(q, p):
    """(h, U, z_b, C, eta) of the state q."""
    h, w, regime = _recover(q, p)
    return h, q[2] * _inv_w(w, p[P_WEPS]) / p[P_ALPHA], q[1] - h, w / h, q[1]


@nb.njit(cache=True)
def primitives(q, p, out):
    for i in range(q.shape[0]):
        h, u, zb, c, eta = primitive((q[i, 0], q[i, 1], q[i, 2]), p)
        out[i, 0] = h
        out[i, 1] = u
        out[i, 2] = zb
        out[i, 3] = c
        out[i, 4] = eta


@nb.njit(cache=True)
def flux(q, p):
    """(alpha C h U, h U, beta C h U^2); the hydrostatic g C h^2/2 is in ``ncp`` (see there)."""
    h, w, regime = _recover(q, p)
    a = p[P_ALPHA]
    iw = _inv_w(w, p[P_WEPS])
    q3 = q[2]
    return (q3, h * q3 * iw / a, p[P_BETA] * q3 * q3 * iw / (a * a))


@nb.njit(cache=True)
def ncp(q, dq, p):
    """B(q) dq for the pressure and bed-slope terms together.

    d(g C h^2/2) + g C h dz_b = g W dQ2 + (g h^2 / 2) dC (W = C h, Q2 = h + z_b):
    the same quasi-linear matrix, and the same path integral as the flux form
    for an exact quadrature. Written this way the integrand stays smooth where
    the recovered depth h changes regime between two cells (C stays near C* there
    while h may jump), so the 3-point Gauss-Legendre rule stays accurate;
    integrating d(z_b) = dQ2 - dh directly would not be.
    """
    h, w, regime = _recover(q, p)
    gw0, gw1, gw2 = _grad_w(q, p, h, w, regime)
    g0, g1, g2 = _grad_h(q, p, h, regime)
    dw = gw0 * dq[0] + gw1 * dq[1] + gw2 * dq[2]
    dh = g0 * dq[0] + g1 * dq[1] + g2 * dq[2]
    dc = (dw * h - w * dh) / (h * h)
    return (0.0, 0.0, p[P_G] * (w * dq[1] + 0.5 * h * h * dc))


@nb.njit(cache=True)
def _jac(q, p):
    """A = dF/dQ + B(Q) as a 9-tuple (row major), analytic in every regime of the recovery."""
    al = p[P_ALPHA]
    g = p[P_G]
    h, w, regime = _recover(q, p)
    q3 = q[2]
    dh0, dh1, dh2 = _grad_h(q, p, h, regime)
    dw0, dw1, dw2 = _grad_w(q, p, h, w, regime)
    iw = _inv_w(w, p[P_WEPS])
    diw = _dinv_w(w, p[P_WEPS])
    kb = p[P_BETA] / (al * al)
    a10 = (dh0 * q3 * iw + h * q3 * diw * dw0) / al
    a11 = (dh1 * q3 * iw + h * q3 * diw * dw1) / al
    a12 = (dh2 * q3 * iw + h * iw + h * q3 * diw * dw2) / al
    # row 3: d(beta Q3^2 iw / alpha^2) + g W e2 + (g/2)(h grad W - W grad h)
    a20 = kb * q3 * q3 * diw * dw0 + 0.5 * g * (h * dw0 - w * dh0)
    a21 = kb * q3 * q3 * diw * dw1 + g * w + 0.5 * g * (h * dw1 - w * dh1)
    a22 = kb * (2.0 * q3 * iw + q3 * q3 * diw * dw2) + 0.5 * g * (h * dw2 - w * dh2)
    return (0.0, 0.0, 1.0, a10, a11, a12, a20, a21, a22)


@nb.njit(cache=True)
def jacobian(q, p, a):
    """Quasi-linear matrix A = dF/dQ + B(Q), written into the 3x3 array a."""
    j = _jac((q[0], q[1], q[2]), p)
    for r in range(3):
        for c in range(3):
            a[r, c] = j[3 * r + c]


_SIN_120 = math.sqrt(3.0) / 2.0


@nb.njit(cache=True)
def _cubic_roots(j):
    """Eigenvalues of the 3x3 matrix j (9-tuple) from its characteristic polynomial.

    Returns (real, l0, l1, l2), sorted. real is False when two roots are complex,
    a +- ib: then (l0, l1, l2) = (a - |b|, real root, a + |b|) sorted, a bound on
    the wave speeds for the CFL condition and the signal speeds.
    """
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = j
    tr = a00 + a11 + a22
    m2 = a00 * a11 - a01 * a10 + a00 * a22 - a02 * a20 + a11 * a22 - a12 * a21
    det = (a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20)
           + a02 * (a10 * a21 - a11 * a20))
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


@nb.njit(cache=True)
def eigenvalues(q, p):
    real, l0, l1, l2 = _cubic_roots(_jac(q, p))
    return (l0, l1, l2)


@nb.njit(cache=True)
def hyperbolic_eigenvalues(q, p):
    """(real, l0, l1, l2): the eigenvalues and whether all three are real."""
    return _cubic_roots(_jac(q, p))


@nb.njit(cache=True)
def max_abs_speed(q, p):
    real, l0, l1, l2 = _cubic_roots(_jac(q, p))
    return max(abs(l0), abs(l2))


@nb.njit(cache=True)
def signal_speeds(ql, qr, p):
    """Bounds of the wave speeds: the extreme eigenvalues of ql and qr (Davis). The mean
    state's eigenvalues are not added: they cost a third of the interface (the cubic roots
    dominate) and the a posteriori check of the new state's speeds guards the time step."""
    r, a0, a1, a2 = _cubic_roots(_jac(ql, p))
    r, b0, b1, b2 = _cubic_roots(_jac(qr, p))
    return min(a0, b0), max(a2, b2)


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def _det3(c0, c1, c2):
    return (c0[0] * (c1[1] * c2[2] - c1[2] * c2[1]) - c1[0] * (c0[1] * c2[2] - c0[2] * c2[1])
            + c2[0] * (c0[1] * c1[2] - c0[2] * c1[1]))


@nb.njit(cache=True)
def abs_matrix_times(q, dq, b, p):
    """|A(q)| dq for the Osher/DOT solver, given the bed-step part b of the interface jump
    (``bed_jump``: the same for every point of the path).

    The bed-step part b r_bed, r_bed = (C*, 1, 0), gets |lambda_mid| (zero at rest,
    so a resting deposit is kept exactly, as the stationary field drops out in
    shallow water); the remainder is multiplied by R |Lambda| R^-1 from the
    numerical eigensystem of the same Jacobian. Where the eigensystem is complex
    or degenerate, or so ill-conditioned that R |Lambda| R^-1 would amplify the
    remainder beyond the spectral radius (compact layers, M -> 0, where the
    closure depth is hypersensitive to M), |A| is bounded by the spectral radius
    times the identity (Rusanov-like).
    """
    j = _jac(q, p)
    real, l0, l1, l2 = _cubic_roots(j)
    rb = (p[P_CSTAR], 1.0, 0.0)
    e0 = dq[0] - b * rb[0]
    e1 = dq[1] - b * rb[1]
    e2 = dq[2] - b * rb[2]
    lmid = abs(l1)
    rho = max(abs(l0), abs(l2))
    scale = 0.0
    for k in range(9):
        scale = max(scale, abs(j[k]))
    if real and min(l1 - l0, l2 - l1) > 1e-9 * scale:
        v0 = _eigvec(j, l0)
        v1 = _eigvec(j, l1)
        v2 = _eigvec(j, l2)
        det = _det3(v0, v1, v2)
        if abs(det) > 1e-8:
            e = (e0, e1, e2)
            c0 = _det3(e, v1, v2) / det
            c1 = _det3(v0, e, v2) / det
            c2 = _det3(v0, v1, e) / det
            a0 = abs(l0) * c0
            a1 = abs(l1) * c1
            a2 = abs(l2) * c2
            t0 = a0 * v0[0] + a1 * v1[0] + a2 * v2[0]
            t1 = a0 * v0[1] + a1 * v1[1] + a2 * v2[1]
            t2 = a0 * v0[2] + a1 * v1[2] + a2 * v2[2]
            if max(abs(t0), abs(t1), abs(t2)) <= rho * max(abs(e0), abs(e1), abs(e2)):
                return (t0 + lmid * b * rb[0], t1 + lmid * b * rb[1], t2 + lmid * b * rb[2])
    return (rho * e0 + lmid * b * rb[0], rho * e1 + lmid * b * rb[1], rho * e2 + lmid * b * rb[2])


@nb.njit(cache=True)
def _minmod(a, b):
    if a * b <= 0.0:
        return 0.0
    return a if abs(a) < abs(b) else b


@nb.njit(cache=True)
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
    d_eta = qr[1] - ql[1]
    return d_eta - _minmod(d_eta, hr - hl)


@nb.njit(cache=True)
def intermediate_field(ql, qr, p):
    """The middle field for HLLEM across (ql, qr): (present, lambda, r, strength).

    At rest (both states without momentum) it is the bed step: r = (C*, 1, 0), lambda = 0,
    the strength from ``bed_jump``, so a resting deposit of any shape gets no diffusion. In
    moving flow it is the middle eigenpair of A at the mean state (r, and the left
    eigenvector l with l . r = 1, strength l . dq); (C*, 1, 0) is not an eigenvector there,
    and anti-diffusion along it let round-off grow in a uniform flow (to 14 % in 3 s). Where
    the eigenvalues are complex, or the eigenpair is ill-conditioned (|l| |r| > 1e4), the
    field is dropped (HLL). A uniform flow is kept either way: identical jumps at every
    interface give identical dissipation, which cancels in each cell.
    """
    if ql[2] == 0.0 and qr[2] == 0.0:
        return True, 0.0, (p[P_CSTAR], 1.0, 0.0), bed_jump(ql, qr, p)
    qm = (0.5 * (ql[0] + qr[0]), 0.5 * (ql[1] + qr[1]), 0.5 * (ql[2] + qr[2]))
    j = _jac(qm, p)
    real, l0, l1, l2 = _cubic_roots(j)
    if not real:
        return False, 0.0, (0.0, 0.0, 0.0), 0.0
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


@nb.njit(cache=True)
def dissipation_jump(ql, qr, p):
    """The jump Rusanov's viscosity acts on: the whole jump, except at rest (both states
    without momentum), where its bed-step part (``bed_jump`` along (C*, 1, 0)) is left out.

    So a resting deposit of any shape gets no diffusion, and neither does the edge between a
    resting column and its resting neighbour. A uniform flow is kept although its jumps are
    diffused: the jumps, and so their dissipation, are the same at every interface and cancel
    in each cell. Leaving the bed-step part out in moving flow too let round-off grow in a
    uniform flow (to 27 % in 3 s): (C*, 1, 0) is not a characteristic direction there.
    """
    d0 = qr[0] - ql[0]
    d1 = qr[1] - ql[1]
    d2 = qr[2] - ql[2]
    if ql[2] == 0.0 and qr[2] == 0.0:
        b = bed_jump(ql, qr, p)
        return (d0 - p[P_CSTAR] * b, d1 - b, d2)
    return (d0, d1, d2)


@nb.njit(cache=True)
def to_reconstruction(q, p):
    """(eta = Q2, M = C* Q2 - Q1, Q3): uniform or linear at rest and in uniform flow."""
    return (q[1], p[P_CSTAR] * q[1] - q[0], q[2])


@nb.njit(cache=True)
def from_reconstruction(w, p):
    return (p[P_CSTAR] * w[0] - w[1], w[0], w[2])


@nb.njit(cache=True)
def admissible(q, p):
    """Finite, and C <= C* (M >= 0 up to round-off of the bed's solids)."""
    if not (math.isfinite(q[0]) and math.isfinite(q[1]) and math.isfinite(q[2])):
        return False
    m = p[P_CSTAR] * q[1] - q[0]
    return m >= -1e-12 * (abs(q[0]) + p[P_CSTAR] * p[P_HREST])


@nb.njit(cache=True)
def face_admissible(qf, q0, p):
    """A second-order face state qf of the cell q0 is usable: admissible, and its velocity
    no faster than the cell's own speed plus its gravity-wave speed. The reconstruction is
    linear in (eta, M, Q3), but U = Q3 / (alpha C h) is not: where the face's layer is
    nearly empty (C h -> 0) a bounded Q3 gives an unbounded U, and such a face would feed
    the Riemann solvers speeds the cell never had."""
    if not admissible(qf, p):
        return False
    h0, w0, r0 = _recover(q0, p)
    hf, wf, rf = _recover(qf, p)
    a = p[P_ALPHA]
    u0 = abs(q0[2]) * _inv_w(w0, p[P_WEPS]) / a
    uf = abs(qf[2]) * _inv_w(wf, p[P_WEPS]) / a
    return uf <= 2.0 * u0 + math.sqrt(p[P_G] * max(h0, hf))


@nb.njit(cache=True)
def _friction(q, p, dt):
    """|Q3| after the Coulomb friction over dt, by backward Euler: x + dt g sin(phi) W(x) = |Q3|.

    W(x) is the C h of the state with |Q3| = x (M and Q2 fixed); it grows with x,
    so the solution is unique, lies in [0, |Q3|] (friction never reverses the
    flow) and is 0 exactly when |Q3| <= dt g sin(phi) W(0): the force of one step
    is weighed against the friction of the layer it acted on (a Coulomb test).
    """
    cs = p[P_CSTAR]
    h_r = p[P_HREST]
    h_cap, _ = _depth_cap(q, p)
    kappa = p[P_KAPPA]
    c = dt * p[P_G] * p[P_SINPHI]
    qs = abs(q[2])
    m = cs * q[1] - q[0]
    mp = max(m, 0.0)
    me = max(m, (cs - p[P_CREST]) * h_r)
    w_rest = max(cs * h_r - mp, 0.0)
    if qs <= c * w_rest:
        return 0.0
    # the layer stays h_r deep while kappa x <= M_e h_r^1.5
    x = qs - c * w_rest
    if kappa * x <= me * h_r * math.sqrt(h_r) or h_cap <= h_r:
        return x
    # closure depth h = (kappa x / M_e)^(2/3): with y = x^(1/3), y^3 + A y^2 - B = 0
    a = c * cs * (kappa / me) ** (2.0 / 3.0)
    b = qs + c * mp
    y = min(b ** (1.0 / 3.0), math.sqrt(b / a))   # an upper bound: Newton decreases monotonically
    for _ in range(60):
        f = y * y * y + a * y * y - b
        df = 3.0 * y * y + 2.0 * a * y
        if df <= 0.0:
            break
        step = f / df
        y -= step
        if abs(step) <= 1e-15 * y:
            break
    x = y * y * y
    if kappa * x >= me * h_cap * math.sqrt(h_cap):
        x = qs - c * max(cs * h_cap - mp, 0.0)
    elif cs * (kappa * x / me) ** (2.0 / 3.0) <= mp:
        x = qs       # W(x) = 0: no solids to rub on the bed (the caller arrests the layer)
    return min(max(x, 0.0), qs)


@nb.njit(cache=True)
def predictor_source(q_before, q_after, p, dt):
    """Friction over dt on a second-order face state, in the Hancock predictor.

    The predictor moves a face from q_before to q_after by the cell's own jump. The
    friction of the face's layer (explicit, g W sin(phi) dt) may cancel the part of that
    change that speeds the layer up, and no more: so a friction-held flow (a uniform flow
    on the friction slope, a pile below its friction angle) is held in the predictor too,
    while a face that was already moving keeps its momentum for the corrector, whose
    implicit friction (``source_step``) decides whether it stops. (Applying the full
    friction to the face instead would weigh a just-pushed face against the column the
    closure would mobilise and freeze a collapse at its first step.)
    """
    m0 = q_before[2]
    m1 = q_after[2]
    if m1 == 0.0 or (m1 * m0 >= 0.0 and abs(m1) <= abs(m0)):
        return q_after
    h, w, regime = _recover(q_before, p)
    brake = dt * p[P_G] * p[P_SINPHI] * w
    if m0 * m1 >= 0.0:
        push = abs(m1) - abs(m0)           # speeding up in the direction it already moved
    else:
        push = abs(m1)                     # set moving the other way: the whole new momentum
    cut = min(brake, push)
    return (q_after[0], q_after[1], m1 - cut if m1 > 0.0 else m1 + cut)


@nb.njit(cache=True)
def source_step(q, p, dt):
    """Coulomb bed friction over dt, then deposition/dilation: (new state, mixture volume removed).

    Friction: dQ3/dt = -g W sin(phi) sign(U), by backward Euler (``_friction``):
    it can stop the flow, never reverse it, and holds a layer whose driving force
    is below its friction exactly at rest.

    Deposition: a cell at rest (Q3 = 0 after friction) or whose layer holds no
    solids (C h = 0) arrests into the resting layer: its excess mixture volume
    (M - M_r)/C* (the air the deposit expels) is removed from Q2; Q1 (all
    solids) is untouched. A cell denser than C* (M < 0) is dilated back to C*.
    """
    cs = p[P_CSTAR]
    q1 = q[0]
    q2 = q[1]
    q3 = q[2]
    if q3 != 0.0:
        x = _friction(q, p, dt)
        q3 = x if q3 > 0.0 else -x
        h, w, regime = _recover((q1, q2, q3), p)
        if w < p[P_WEPS]:
            q3 = 0.0          # the layer holds less solids than half a resting layer: it arrests
    removed = 0.0
    m = cs * q2 - q1
    if q3 == 0.0:
        m_rest = (cs - p[P_CREST]) * p[P_HREST]
        if m > m_rest:
            dv = (m - m_rest) / cs
            q2 -= dv
            removed += dv
            m = cs * q2 - q1
    if m < 0.0:
        dv = -m / cs
        q2 += dv
        removed -= dv
    return (q1, q2, q3), removed
