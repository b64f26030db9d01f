"""Depth-integrated dry granular flow over an erodible bed (thesis 7.4.1), as numba kernels.

Conserved state Q = (C h + C* z_b, h + z_b, alpha C h U): solids in the flowing
layer and the bed, mixture (flowing layer + bed) elevation, solids momentum.

    dQ1/dt + d(alpha C h U)/dx                                   = 0
    dQ2/dt + d(h U)/dx                                           = 0
    dQ3/dt + d(beta C h U^2 + g C h^2 / 2)/dx + g C h dz_b/dx     = -C g h sin(phi) sign(U)

(friction: static angle phi_start for material at rest, dynamic phi once moving; on an
inclined plane g is g cos(theta) and g sin(theta) C h drives along x; see
``continuum.models.granular_friction``).

The bed slope enters as the non-conservative product with z_b = Q2 - h(Q),
so B(Q) dQ = (0, 0, g W (dQ2 - grad h . dQ)) with W = C h.

Primitive recovery (exact, closed form for the dilatancy closure
C = C* E1 / (E1 + alpha Fr d/h)): with M = C* Q2 - Q1 = (C* - C) h and
K = |Q3| d / (E1 sqrt g), the closure is M h^(3/2) = K, so

    h = (K / M)^(2/3),  C h = C* h - M,  U = Q3 / (alpha(C) C h),  z_b = Q2 - h.

The shape factor is the law alpha(C) = a_f + (1 - a_f) exp(-(1 - C/C*)/delta) (a_f =
P_ALPHA, delta = P_ALPHA_SCALE; delta = 0: the constant a_f). The closure's alpha and the
transport's alpha are the same function of C, so they cancel in M h^(3/2) = K: h and C
stay closed form, and only U needs alpha(C).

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

Parameters p: see the P_* indices; built by ``continuum.models.registry``. The kernels
take and return 3-tuples (the core's interface, docs/contracts.md); the
Jacobian is computed as a 9-tuple so eigenvalues stay off the heap too.

Every kernel of ``continuum`` (this module's, the shallow-water model's and the shared core's:
``scheme``, ``riemann``, ``model_table``) is compiled with error_model="numpy": a division by
zero gives inf or nan instead of raising. numba's default tests every divisor and raises from
there, a branch per division, and the granular step does twenty to thirty divisions per cell
(5 to 10 % of its time, docs/continuum-core.md). The choice is stated on every kernel, not left
to numba: a kernel that does not state it inherits its first caller's, and numba's disk cache
keeps that compile for every later caller, so a shared kernel would raise or return inf
depending on which model ran first on the machine (tests/test_architecture.py checks it).
None of the granular divisions divides by a quantity that can be 0: each divisor is bounded
away from it by the recovery (h >= h_r, M_e >= M_r > 0, W floored in ``_inv_w``, alpha >= a_f > 0)
or tested just before (Newton's p', the eigenvectors' l . r); a non-finite state, or static bed,
is refused by the step's check of the new state all the same.
"""
from __future__ import annotations

import math

import numba as nb

from continuum.models.geometry import P_GEOMETRY, P_WIDTH, with_geometry  # noqa: F401  (P_WIDTH: re-exported, the registry reads gr.P_WIDTH)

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
P_ZRIGID = P_GEOMETRY  # the cell's elevation of the non-erodible base [m] (-1e30: none): geometry
P_SINPHI_S = 14    # sin of the static (start) friction angle: decides whether resting material moves
P_GX = 15          # g sin(theta): gravity along an inclined plane (x along it; P_G is then g cos(theta))
P_ALPHA_SCALE = 16  # dilation scale delta of the shape-factor law alpha(C) (0: alpha = P_ALPHA, constant)
P_EROSION_SPEED = 17  # v_e [m/s] of the erosion law (continuum.models.granular_erosion; 0: no law)
P_DEPOSITION_SPEED = 18  # v_d [m/s] of its deposition rate (0: deposition only where the closure's layer ends)
P_STOP_DEPTH = 19  # L [m] of the thickness-dependent dynamic friction mu(h) (granular_friction; 0: constant sin(phi))
P_FAILURE_SLOPE = 20  # tan of the static bed's bulk-failure plane, pi/4 + atan(sin phi_s)/2 (Rankine; granular_erosion)
# 21 free; P_WIDTH (22) and P_ZRIGID (23) are the cell's geometry (continuum.models.geometry)

# A cell slower than this counts as at rest for the reconstruction (it is not reconstructed,
# see face_admissible): the speed below which docs/granular-model.md calls a deposit at rest.
CREEP_SPEED = 1e-6   # m/s

# regimes of the depth recovery
REST = 0           # h clamped to h_r (includes Q3 = 0)
FREE = 1           # h from the closure
CAPPED = 2         # h clamped to h_max
FLOOR = 3          # h from the closure with M floored at M_r
BASE = 4           # h = eta - z_rigid: the whole erodible column flows


@nb.njit(cache=True, error_model="numpy")
def _depth_cap(q, p):
    """(largest flowing depth, regime there): the material above the non-erodible base,
    eta - z_rigid, or the safety bound h_max; never below the resting layer."""
    h_base = q[1] - p[P_ZRIGID]
    if h_base < p[P_HMAX]:
        return max(h_base, p[P_HREST]), BASE
    return p[P_HMAX], CAPPED


@nb.njit(cache=True, error_model="numpy")
def _recover(q, p):
    """(h, W = C h, regime) from Q. Never fails: every Q maps to h in [h_r, h_cap], 0 <= W <= C* h.

    The closure depth is (K / max(M, M_r))^(2/3): a layer holding less excess air
    than the resting layer (M < M_r, compact material set in motion) takes its
    depth as if it held M_r, so h stays finite and continuous as M -> 0. Where the
    closure asks for more than the erodible column holds (eta - z_rigid), the whole
    column flows: h = eta - z_rigid and C = C* - M/h (regime BASE).
    """
    return recover_near(q, p, 0.0)


@nb.njit(cache=True, error_model="numpy")
def recover_near(q, p, h_near):
    """``_recover`` with the closure depth by Halley's iteration from a depth h_near > 0 known to
    be close (the cell's depth before the step, ``closure_depth``); h_near = 0: the power."""
    cs = p[P_CSTAR]
    h_r = p[P_HREST]
    h_cap, cap_regime = _depth_cap(q, p)
    m = cs * q[1] - q[0]
    m_r = (cs - p[P_CREST]) * h_r
    me = max(m, m_r)
    k = p[P_KAPPA] * abs(q[2])
    regime = REST
    h = h_r
    # the regime from the closure depth itself (it grows with K / M_e): the same tests as
    # K > M_e h^1.5 at h_r and h_cap up to rounding, without their two square roots
    if k > 0.0 and h_cap > h_r:
        h_closure = closure_depth(k, me, h_near)
        if h_closure >= h_cap:
            h = h_cap
            regime = cap_regime
        elif h_closure > h_r:
            h = h_closure
            regime = FREE if m >= m_r else FLOOR
    w = cs * h - max(m, 0.0)
    if w < 0.0:
        w = 0.0
    return h, w, regime


# Halley's iteration is used from a guess whose cube is within this fraction of the root's (the
# guess then within 1 % of the root: two steps take it to rounding, 1e-17 before rounding), and
# one step where within ONE_STEP (3e-6 of the cube, 1e-6 of the root: the step's error is about
# the cube of that)
HALLEY_RANGE = 0.03
ONE_STEP = 3e-6


@nb.njit(cache=True, error_model="numpy")
def closure_depth(k, me, h_near):
    """(K / M_e)^(2/3), the root of M_e^2 h^3 = K^2 (K > 0, M_e > 0): Halley's iteration from
    h_near where that is close (``HALLEY_RANGE``), else the power (a call of 35 to 40 ns under
    load; h_near = 0: always the power). The steps are in correction form,
    h - h (M_e^2 h^3 - K^2) / (2 M_e^2 h^3 + K^2), each one division and none for K / M_e, so
    that the chain of dependent operations in a cell's row is short; the last step's rounding
    is that of a small correction, and the result is within about an ulp of the exact root
    (the power, whose exponent 2/3 is itself rounded, up to 10 ulp off at 1e-12 m:
    tests/continuum/models/test_granular_cells.py)."""
    if h_near > 0.0:
        kk = k * k
        mm = me * me
        h3 = h_near * h_near * h_near
        d = mm * h3 - kk
        if abs(d) < HALLEY_RANGE * kk:
            h = h_near - h_near * d / (2.0 * mm * h3 + kk)
            if abs(d) > ONE_STEP * kk:
                h3 = h * h * h
                h = h - h * (mm * h3 - kk) / (2.0 * mm * h3 + kk)
            return h
    return (k / me) ** (2.0 / 3.0)


@nb.njit(cache=True, error_model="numpy")
def alpha_of_c(c, p):
    """Shape factor alpha(C) = a_f + (1 - a_f) exp(-(1 - C/C*)/delta): 1 in compact material
    (uniform c over the depth), the flowing value a_f in dilute flow; constant a_f if delta = 0.
    The exponent is written (C - C*) / (C* delta), one division (C* delta is the same in every
    cell) where -(1 - C/C*)/delta takes two in a row; the three alpha kernels share the form, so
    they agree to the bit."""
    delta = p[P_ALPHA_SCALE]
    a_f = p[P_ALPHA]
    if delta <= 0.0:
        return a_f
    cs = p[P_CSTAR]
    return a_f + (1.0 - a_f) * math.exp(min(c - cs, 0.0) / (cs * delta))


@nb.njit(cache=True, error_model="numpy")
def alpha_and_slope(c, p):
    """(alpha(C), d alpha/dC) with one exp (the Jacobian needs both); the slope is 0 for the
    constant law and above C*, where alpha is held at 1."""
    delta = p[P_ALPHA_SCALE]
    a_f = p[P_ALPHA]
    if delta <= 0.0:
        return a_f, 0.0
    cs = p[P_CSTAR]
    if c > cs:
        return 1.0, 0.0
    scale = cs * delta
    e = (1.0 - a_f) * math.exp(min(c - cs, 0.0) / scale)
    return a_f + e, e / scale


@nb.njit(cache=True, error_model="numpy")
def _alphas(c, p):
    """(alpha_of_c, alpha_and_slope) of C with one exp, to the bit: the per-cell pass
    (``granular_cells``) needs both, and the exp is a fifth of a cell's flux."""
    delta = p[P_ALPHA_SCALE]
    a_f = p[P_ALPHA]
    if delta <= 0.0:
        return a_f, a_f, 0.0
    cs = p[P_CSTAR]
    scale = cs * delta
    e = (1.0 - a_f) * math.exp(min(c - cs, 0.0) / scale)
    if c > cs:
        return a_f + e, 1.0, 0.0
    return a_f + e, a_f + e, e / scale


@nb.njit(cache=True, error_model="numpy")
def _inv_w(w, w_eps):
    # 1/W away from an empty layer, smoothly to 0 as W -> 0 (like shallow water's dry velocity).
    if w >= w_eps:
        return 1.0 / w
    return 2.0 * w / (w * w + w_eps * w_eps)


@nb.njit(cache=True, error_model="numpy")
def _dinv_w(w, w_eps):
    if w >= w_eps:
        return -1.0 / (w * w)
    den = w * w + w_eps * w_eps
    return 2.0 * (w_eps * w_eps - w * w) / (den * den)


@nb.njit(cache=True, error_model="numpy")
def _grad_h(q, p, h, regime):
    if regime == FREE:
        m = p[P_CSTAR] * q[1] - q[0]
        c = (2.0 / 3.0) * h
        c_m = c * (1.0 / m)         # (one division for two components)
        return (c_m, -c_m * p[P_CSTAR], c / q[2])
    if regime == FLOOR:
        return (0.0, 0.0, (2.0 / 3.0) * h / q[2])
    if regime == BASE:
        return (0.0, 1.0, 0.0)
    return (0.0, 0.0, 0.0)


@nb.njit(cache=True, error_model="numpy")
def _grad_w(q, p, h, w, regime):
    """grad of W = C* h - max(M, 0) (zero where W is clamped at 0)."""
    if w <= 0.0:
        return (0.0, 0.0, 0.0)
    cs = p[P_CSTAR]
    g0, g1, g2 = _grad_h(q, p, h, regime)
    if cs * q[1] - q[0] > 0.0:
        return (cs * g0 + 1.0, cs * g1 - cs, cs * g2)
    return (cs * g0, cs * g1, cs * g2)


@nb.njit(cache=True, error_model="numpy")
def primitive(q, p):
    """(h, U, z_b, C, eta) of the state q."""
    h, w, regime = _recover(q, p)
    c = w / h
    return h, q[2] * _inv_w(w, p[P_WEPS]) / alpha_of_c(c, p), q[1] - h, c, q[1]


@nb.njit(cache=True, error_model="numpy")
def primitives(q, p, geometry, out):
    """Primitive fields of the cells q (rows) whose geometry rows are (width, rigid base)."""
    for i in range(q.shape[0]):
        pi = with_geometry(p, geometry[i, 0], geometry[i, 1])
        h, u, zb, c, eta = primitive((q[i, 0], q[i, 1], q[i, 2]), pi)
        out[i, 0] = h
        out[i, 1] = u
        out[i, 2] = zb
        out[i, 3] = c
        out[i, 4] = eta


@nb.njit(cache=True, error_model="numpy")
def flux(q, p):
    """(alpha C h U, h U, beta C h U^2); the hydrostatic g C h^2/2 is in ``ncp`` (see there)."""
    h, w, regime = _recover(q, p)
    return flux_of(q[2], h, _inv_w(w, p[P_WEPS]), alpha_of_c(w / h, p), p)


@nb.njit(cache=True, error_model="numpy")
def flux_of(q3, h, iw, a, p):
    """``flux`` from the recovered depth h, 1/W (``_inv_w``) and alpha(C). (1/alpha as a product:
    the same 1/alpha as ``layer_speed``'s, one division for both where a kernel needs both.)"""
    ia = 1.0 / a
    return (q3, h * q3 * iw * ia, p[P_BETA] * q3 * q3 * iw * (ia * ia))


@nb.njit(cache=True, error_model="numpy")
def layer_speed(q3, iw, a):
    """|U| = |Q3| / (alpha C h) from 1/W (``_inv_w``) and alpha(C)."""
    return abs(q3) * iw * (1.0 / a)


@nb.njit(cache=True, error_model="numpy")
def ncp_integral_of(hl, wl, eta_l, hr, wr, eta_r, g):
    """The momentum's non-conservative product integrated from the left state to the right one
    along the path linear in the primitive variables (eta, h, C) (the C's from W = C h).

    The integrand g (W d eta + (h^2/2) dC) (``ncp``) is then a polynomial of degree 2 in the
    path parameter, and its integral is exact in closed form:

        g [d eta (2 W_l + 2 W_r + C_l h_r + C_r h_l) / 6 + dC (h_l^2 + h_l h_r + h_r^2) / 6].

    Used between two states in the same recovery regime (``ncp_integral``): there the path is
    the straight segment in Q where h is constant along it (regimes REST, CAPPED), and elsewhere
    (FREE, FLOOR, BASE: h or C not linear in Q) a smooth path whose integral differs from the
    segment's by O(|dQ|^3), so the scheme's order is kept; a uniform flow (equal h and C) gets
    g W d eta exactly, as before. It replaced 3-point Gauss-Legendre along the segment, which
    costs three depth recoveries per interface (docs/continuum-core.md, "Speed"). Written with
    one division, C_l h_r = W_l h_r^2 / (h_l h_r) and so on."""
    i_hh = 1.0 / (hl * hr)
    return g * ((eta_r - eta_l) * (2.0 * wl + 2.0 * wr + (wl * hr * hr + wr * hl * hl) * i_hh)
                + (wr * hl - wl * hr) * i_hh * (hl * hl + hl * hr + hr * hr)) * (1.0 / 6.0)


@nb.njit(cache=True, error_model="numpy")
def ncp_integral(ql, qr, p):
    """(closed, (0, 0, ``ncp_integral_of``)) of the interface (ql, qr) on the parameters p:
    closed is False where the two states' recovery regimes differ (a column flowing down to the
    rigid base next to a resting layer, a layer starting or stopping): there the path matters at
    O(1) (h jumps by orders of magnitude while C stays near C*), and it stays the straight
    segment in Q with the Riemann solvers' Gauss rule, on which the model was verified (the
    primitive path there made the dam break's L1 error 25 % larger at 200 to 400 cells)."""
    hl, wl, rl = _recover(ql, p)
    hr, wr, rr = _recover(qr, p)
    if rl != rr:
        return False, (0.0, 0.0, 0.0)
    return True, (0.0, 0.0, ncp_integral_of(hl, wl, ql[1], hr, wr, qr[1], p[P_G]))


@nb.njit(cache=True, error_model="numpy")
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


@nb.njit(cache=True, error_model="numpy")
def to_reconstruction(q, p):
    """(eta = Q2, M = C* Q2 - Q1, Q3): uniform or linear at rest and in uniform flow."""
    return (q[1], p[P_CSTAR] * q[1] - q[0], q[2])


@nb.njit(cache=True, error_model="numpy")
def from_reconstruction(w, p):
    return (p[P_CSTAR] * w[0] - w[1], w[0], w[2])


@nb.njit(cache=True, error_model="numpy")
def admissible(q, p):
    """Finite, and C <= C* (M >= 0 up to round-off of the bed's solids)."""
    if not (math.isfinite(q[0]) and math.isfinite(q[1]) and math.isfinite(q[2])):
        return False
    m = p[P_CSTAR] * q[1] - q[0]
    return m >= -1e-12 * (abs(q[0]) + p[P_CSTAR] * p[P_HREST])


@nb.njit(cache=True, error_model="numpy")
def face_admissible(qf, q0, p):
    """A second-order face state qf of the cell q0 is usable: admissible, and its velocity
    no faster than the cell's own speed plus its gravity-wave speed. The reconstruction is
    linear in (eta, M, Q3), but U = Q3 / (alpha(C) C h) is not: where the face's layer is
    nearly empty (C h -> 0) a bounded Q3 gives an unbounded U, and such a face would feed
    the Riemann solvers speeds the cell never had.

    A cell at rest (Q3 = 0, or creeping slower than CREEP_SPEED) is not reconstructed
    (piecewise constant): its Coulomb test
    then weighs exactly its own surface slope. A limited linear reconstruction spreads a
    kink of the surface over the neighbours (the first flank cell next to a flat top
    receives 1.25 times its own jump), which started piles 5 to 10 % below their static
    angle creeping at second order; a creeping cell reconstructed next to a resting one
    pushed it over its threshold in bursts (a failed pile then crept for seconds)."""
    if q0[2] == 0.0 or not admissible(qf, p):
        return False
    h0, w0, r0 = _recover(q0, p)
    u0 = layer_speed(q0[2], _inv_w(w0, p[P_WEPS]), alpha_of_c(w0 / h0, p))
    if u0 < CREEP_SPEED:
        return False
    hf, wf, rf = _recover(qf, p)
    uf = layer_speed(qf[2], _inv_w(wf, p[P_WEPS]), alpha_of_c(wf / hf, p))
    return face_speed_admissible(hf, uf, h0, r0, u0, qf[1] - q0[1], p)


@nb.njit(cache=True, error_model="numpy")
def face_speed_admissible(hf, uf, h0, r0, u0, deta, p):
    """The last part of ``face_admissible`` (past admissible(qf), Q3 != 0 and the creep test),
    from the face's depth and speed, the cell's depth, regime and speed, and the face's surface
    relative to the cell's (deta = eta_f - eta_0)."""
    if p[P_EROSION_SPEED] > 0.0 and (r0 == BASE or r0 == REST) and max(abs(hf - h0), abs(deta)) > 0.5 * h0:
        # under the erosion law a layer down to its static bed (BASE) or as thin as the resting
        # layer (REST) sits on the bed's step of its cell: on a slope its faces' surfaces move by
        # more than the sheet is deep, so a face either takes a very different depth at the same
        # momentum (BASE) or, clamped at h_r, a base below the static bed (REST). Both fed the
        # Riemann solvers forces the sheet does not feel: such sheets kept running down deposits
        # gentler than the friction at second order (0.2 m/s in BASE; up to 1 m/s in REST with a
        # resting layer of 0.3 grain, the kinetic energy growing for 15 s)
        return False
    return uf <= 2.0 * u0 + math.sqrt(p[P_G] * max(h0, hf))
