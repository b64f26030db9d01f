"""Single-layer shallow-water equations with bathymetry, as a path-conservative system.

State q = (h, hu, b): depth, discharge and bed elevation; b is carried as a
variable with zero flux so that the bed slope term g h b_x becomes the
non-conservative product B(q) q_x and the scheme can be well-balanced.
Parameters p = (g, h_dry, Manning n, side walls), and the cell's width B in the geometry slot
(``continuum.models.geometry``): the state is per unit width (h, hu), the core weighs the
interface fluxes by B (a channel of width B(x), rectangular section; the pseudo-2D equations
(B h)_t + (B h u)_x = 0, (B h u)_t + (B h u^2 + g B h^2/2)_x = g h^2/2 B_x - g B h b_x - g B h S_f).

The kernels take and return 3-tuples of floats (no arrays in the hot path:
numba keeps tuples in registers, whereas every array view costs a reference
count); ``jacobian`` fills a 3x3 array and is only used off the hot path.
The Python-facing description is in ``continuum.models.registry``.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from continuum.models.geometry import P_WIDTH

N_VARS = 3
P_GRAVITY = 0
P_H_DRY = 1
P_MANNING = 2      # Manning's n [s m^-1/3] (0: no bed friction)
P_WALLS = 3        # 1: the side walls count in the wetted perimeter, R = B h / (B + 2 h); 0: R = h


@nb.njit(cache=True, error_model="numpy")
def velocity(h, hu, h_dry):
    # Desingularised velocity: hu/h away from dry cells, smoothly to 0 as h -> 0,
    # so that nearly dry cells never produce huge speeds from round-off in hu.
    if h <= 0.0:
        return 0.0
    if h >= h_dry:
        return hu / h
    return 2.0 * h * hu / (h * h + h_dry * h_dry)


@nb.njit(cache=True, error_model="numpy")
def primitives(q, h_dry, out):
    """(h, u, b, eta) of the rows of q into the columns of out, in float64; u as ``velocity``, and
    0 where h is not > 0 (a NaN depth included). One pass: the snapshot of a 1e6-cell run took as
    long as ten of its time steps with the numpy temporaries this replaces."""
    for i in range(q.shape[0]):
        h = np.float64(q[i, 0])
        b = np.float64(q[i, 2])
        u = 0.0
        if h > 0.0:
            u = velocity(h, np.float64(q[i, 1]), h_dry)
        out[0, i] = h
        out[1, i] = u
        out[2, i] = b
        out[3, i] = h + b


@nb.njit(cache=True, error_model="numpy")
def flux(q, p):
    return flux_with_velocity(q, velocity(q[0], q[1], p[P_H_DRY]), p[P_GRAVITY])


@nb.njit(cache=True, error_model="numpy")
def flux_with_velocity(q, u, g):
    """The flux of q whose (desingularised) velocity u is known (the fused first-order step
    computes it once per cell)."""
    return (q[1], q[1] * u + 0.5 * g * q[0] * q[0], 0.0)


@nb.njit(cache=True, error_model="numpy")
def ncp(q, dq, p):
    """B(q) dq: the bed-slope force g h db."""
    return (0.0, p[P_GRAVITY] * q[0] * dq[2], 0.0)


@nb.njit(cache=True, error_model="numpy")
def jacobian(q, p, a):
    """Quasi-linear matrix A = dF/dq + B(q), written into the 3x3 array a."""
    h = q[0]
    u = velocity(h, q[1], p[P_H_DRY])
    c2 = p[P_GRAVITY] * max(h, 0.0)
    a[:, :] = 0.0
    a[0, 1] = 1.0
    a[1, 0] = c2 - u * u
    a[1, 1] = 2.0 * u
    a[1, 2] = c2


@nb.njit(cache=True, error_model="numpy")
def eigenvalues(q, p):
    u = velocity(q[0], q[1], p[P_H_DRY])
    c = math.sqrt(p[P_GRAVITY] * max(q[0], 0.0))
    return (u - c, 0.0, u + c)


@nb.njit(cache=True, error_model="numpy")
def max_abs_speed(q, p):
    u = velocity(q[0], q[1], p[P_H_DRY])
    return abs(u) + math.sqrt(p[P_GRAVITY] * max(q[0], 0.0))


@nb.njit(cache=True, error_model="numpy")
def signal_speeds(ql, qr, p):
    """Bounds (s_left, s_right) of the wave speeds of the Riemann problem (ql, qr).

    Einfeldt-type bounds, with the dry-front speeds u -/+ 2c when one side is dry, and the
    states' own speeds when both sides are films thinner than h_dry.
    """
    g = p[P_GRAVITY]
    h_dry = p[P_H_DRY]
    hl = max(ql[0], 0.0)
    hr = max(qr[0], 0.0)
    return signal_speeds_of(hl, velocity(hl, ql[1], h_dry), math.sqrt(g * hl),
                            hr, velocity(hr, qr[1], h_dry), math.sqrt(g * hr), h_dry)


@nb.njit(cache=True, error_model="numpy")
def signal_speeds_of(hl, ul, cl, hr, ur, cr, h_dry):
    """``signal_speeds`` from each side's depth max(h, 0), velocity and wave speed sqrt(g h)
    (the fused first-order step computes them once per cell)."""
    if hl <= h_dry and hr <= h_dry:
        # a film on both sides: the bounds must still cover its velocities, or Rusanov's
        # dissipation vanishes and the central flux drains a film below zero
        return min(ul - cl, ur - cr), max(ul + cl, ur + cr)
    if hl <= h_dry:
        return ur - 2.0 * cr, ur + cr
    if hr <= h_dry:
        return ul - cl, ul + 2.0 * cl
    # Roe averages; sqrt(h) is c / sqrt(g), and sqrt(g) cancels in u_roe.
    u_roe = (cl * ul + cr * ur) / (cl + cr)
    c_roe = math.sqrt(0.5 * (cl * cl + cr * cr))
    return min(ul - cl, u_roe - c_roe), max(ur + cr, u_roe + c_roe)


@nb.njit(cache=True, error_model="numpy")
def abs_matrix_times(q, dq, p):
    """|A(q)| dq from the eigen-decomposition of A (for the Osher/DOT solver).

    Closed form: dq is split on the right eigenvectors r(u-c) = (1, u-c, 0),
    r(0) = (c^2, 0, u^2-c^2), r(u+c) = (1, u+c, 0); the stationary field has
    |lambda| = 0 and drops out.
    """
    h = max(q[0], 0.0)
    u = velocity(h, q[1], p[P_H_DRY])
    c2 = p[P_GRAVITY] * h
    c = math.sqrt(c2)
    if c < 1e-12:
        au = abs(u)  # dry: all three speeds collapse onto u
        return (au * dq[0], au * dq[1], 0.0)
    den = u * u - c2
    tiny = 1e-12 * c2  # keep the critical-flow denominator away from zero, with its sign
    if abs(den) < tiny:
        den = tiny if den >= 0.0 else -tiny
    a2 = dq[2] / den
    s = dq[0] - a2 * c2
    d = (dq[1] - u * s) / c
    a1 = 0.5 * (s - d)
    a3 = 0.5 * (s + d)
    l1 = abs(u - c) * a1
    l3 = abs(u + c) * a3
    return (l1 + l3, l1 * (u - c) + l3 * (u + c), 0.0)


@nb.njit(cache=True, error_model="numpy")
def intermediate_field(ql, qr, p):
    """The stationary (bed-step) field for HLLEM across (ql, qr): (present, lambda, r,
    strength) with the strength l . dq, l . r = 1, at the mean state.

    lambda = 0, r = (c^2, 0, u^2 - c^2), l = (0, 0, 1/(u^2 - c^2)). Near critical
    flow the field is dropped (HLLEM falls back to HLL there).
    """
    q = (0.5 * (ql[0] + qr[0]), 0.5 * (ql[1] + qr[1]), 0.5 * (ql[2] + qr[2]))
    h = max(q[0], 0.0)
    u = velocity(h, q[1], p[P_H_DRY])
    c2 = p[P_GRAVITY] * h
    den = u * u - c2
    if c2 <= 0.0 or abs(den) < 1e-10 * c2:
        return False, 0.0, (0.0, 0.0, 0.0), 0.0
    return True, 0.0, (c2, 0.0, den), (qr[2] - ql[2]) / den


@nb.njit(cache=True, error_model="numpy")
def _climbed_depth(h, hu, u, db, g):
    """Depth of the flow (h, hu) after climbing db >= 0 at constant discharge and energy
    u^2/2 + g (h + b), on the flow's own branch (sub- or supercritical); -1 if it cannot
    climb (its energy is below the critical energy on the higher bed). Newton's method on
    the convex f(d) = g d + hu^2 / (2 d^2) - E, started on the side where it converges
    monotonically (above the root for subcritical, below it for supercritical flow)."""
    q2 = hu * hu
    energy = 0.5 * u * u + g * (h - db)
    # A climb that leaves (next to) no energy cannot be made: also where the energy is so small
    # that d^2 below would underflow (hu ~ 1e-161 onto a step as high as the depth: 0/0).
    if energy <= 1e-12 * g * h:
        return -1.0
    d_crit = (q2 / g) ** (1.0 / 3.0)
    if 1.5 * g * d_crit > energy:
        return -1.0
    if u * u < g * h:
        d = energy / g
    else:
        d = abs(hu) / math.sqrt(2.0 * energy)
    for _ in range(60):
        if d * d * d == 0.0:
            return -1.0
        f = g * d + 0.5 * q2 / (d * d) - energy
        slope = g - q2 / (d * d * d)
        if slope == 0.0:
            break
        step = f / slope
        d -= step
        if abs(step) <= 1e-15 * d:
            break
    return d


@nb.njit(cache=True, error_model="numpy")
def _moved(q, b_star, width, w_star, g, h_dry):
    """The state q of a cell of width ``width`` moved onto the bed b_star >= b and the width
    w_star <= width: (q*, thrust per unit length of channel), see ``hydrostatic_states``."""
    h = max(q[0], 0.0)
    u = velocity(h, q[1], h_dry)
    hu = h * u
    q_star = hu * width / w_star          # the same discharge through the narrower section
    d = -1.0
    if h > h_dry and hu != 0.0:
        d = _climbed_depth(h, q_star, u, b_star - q[2], g)
    if 0.0 < d <= h:   # energy-conserving climb or contraction (subcritical: shallower), same discharge
        return (d, q_star, b_star), (0.0, width * (hu * u + 0.5 * g * h * h)
                                     - w_star * (q_star * q_star / d + 0.5 * g * d * d), 0.0)
    d = max(0.0, (h + q[2]) - b_star)
    return (d, d * u, b_star), (0.0, 0.5 * g * (width * h * h - w_star * d * d), 0.0)


@nb.njit(cache=True, error_model="numpy")
def on_width(q, p_from, p_to):
    """The state q of a cell of width B_from as a steady flow carries it into the width B_to of
    a neighbouring cell (same bed): (moved, q'). Subcritical moving water keeps its discharge
    B h u and its energy u^2/2 + g h (the same invariants as ``hydrostatic_states``, but in both
    directions: a wider section makes it deeper); still water, films, supercritical flow and a
    move with no subcritical answer are left as they are (moved = False).

    Why: at second order a cell's slopes are taken against its neighbours moved onto its own
    width, so a steady flow through a width change gives every cell zero slopes (its faces are
    its own state, which the interfaces move exactly as at first order) and the reconstruction
    sees only the flow's own variation, not the geometry's."""
    w_from = p_from[P_WIDTH]
    w_to = p_to[P_WIDTH]
    if w_from == w_to:
        return False, q
    g = p_to[P_GRAVITY]
    h = q[0]
    if h <= p_to[P_H_DRY]:
        return False, q
    u = q[1] / h
    if u == 0.0 or u * u >= g * h:
        return False, q
    q_to = q[1] * w_from / w_to
    d = _climbed_depth(h, q_to, u, 0.0, g)
    if not d > 0.0:
        return False, q
    return True, (d, q_to, q[2])


@nb.njit(cache=True, error_model="numpy")
def hydrostatic_states(ql, qr, pl, pr):
    """Interface states on a common bed b* = max(b_l, b_r) and width B* = min(B_l, B_r) for a
    bed or width step: a lower or wider side's state is moved onto (b*, B*), the other is kept.
    Returns (changed, ql*, qr*, B*, field*, thrust_l, thrust_r); the Riemann solver then sees a flat bed
    of one width, and each side gets the thrust of the step per unit length of channel,
    T = B M(q) - B* M(q*) in the momentum (M = hu^2/h + g h^2/2 per unit width).

    - Moving subcritical water climbs (or contracts) at constant discharge B h u and energy
      u^2/2 + g (h + b) (the stationary wave of the exact Riemann solution with a bed step:
      LeFloch and Thanh 2011, Alcrudo and Benkhaldoun 2001; through a width change the same
      two invariants), so a steady flow over a step or through a contraction gives no
      fluctuation and a flow over a step converges to the exact step relations.
    - Still water, films, supercritical flows (which would thicken as they climb, and the
      reconstruction must not deepen a cell's face for the update to stay positive) and
      flows that cannot climb (energy below critical on b*) use the
      hydrostatic reconstruction of Audusse, Bouchut, Bristeau, Klein and Perthame (2004):
      free surface and velocity kept, h* = max(0, h + b - b*), T = g (B h^2 - B* h*^2) / 2. A
      lake at rest, wet or against a bed above its surface, in a channel of any width, then
      gives no fluctuation, and the clipping at zero keeps the depth non-negative at a
      shoreline (diffusing the free surface, as the plain path-conservative solvers do, moves
      water onto the dry side).
    """
    bl = ql[2]
    br = qr[2]
    wl = pl[P_WIDTH]
    wr = pr[P_WIDTH]
    zero = (0.0, 0.0, 0.0)
    if bl == br and wl == wr:
        return False, ql, qr, wl, 0.0, zero, zero
    g = pl[P_GRAVITY]
    h_dry = pl[P_H_DRY]
    b_star = max(bl, br)
    w_star = min(wl, wr)
    if bl == b_star and wl == w_star:
        ql_star, tl = (max(ql[0], 0.0), ql[1], bl), zero
    else:
        ql_star, tl = _moved(ql, b_star, wl, w_star, g, h_dry)
    if br == b_star and wr == w_star:
        qr_star, tr = (max(qr[0], 0.0), qr[1], br), zero
    else:
        qr_star, tr = _moved(qr, b_star, wr, w_star, g, h_dry)
    return True, ql_star, qr_star, w_star, 0.0, tl, tr


@nb.njit(cache=True, error_model="numpy")
def dissipation_jump(ql, qr, p):
    """The jump Rusanov's viscosity acts on: free surface, discharge, no bed.

    Diffusing eta = h + b instead of h keeps the lake at rest exact.
    """
    return ((qr[0] + qr[2]) - (ql[0] + ql[2]), qr[1] - ql[1], 0.0)


@nb.njit(cache=True, error_model="numpy")
def to_reconstruction(q, p):
    """Reconstruct (eta, B u, b): eta is flat at rest, which keeps well-balancing; the velocity
    rather than the discharge, because near a shoreline a face depth can be far below the
    cell's, and a discharge reconstructed on its own then gives the face a velocity many
    times any in the flow (thin jets running up a dry slope, and a collapsing time step).
    Times the cell's width B: across a contraction B u varies far less than u (B h u is
    uniform in a steady flow and h varies little where the flow is subcritical)."""
    return (q[0] + q[2], p[P_WIDTH] * velocity(q[0], q[1], p[P_H_DRY]), q[2])


@nb.njit(cache=True, error_model="numpy")
def from_reconstruction(w, p):
    h = w[0] - w[2]
    return (h, h * (w[1] / p[P_WIDTH]), w[2])


@nb.njit(cache=True, error_model="numpy")
def admissible(q, p):
    return q[0] >= 0.0


@nb.njit(cache=True, error_model="numpy")
def source_step(q, p, dt):
    """Manning bed friction, semi-implicit (the bed slope is the non-conservative product);
    nearly dry cells get the desingularised momentum. Returns (new state, volume removed).

    S = -g n^2 u |u| / R^(4/3) per unit mass, R the hydraulic radius: hu / (1 + dt g n^2 |u| /
    R^(4/3)) cannot reverse the flow, and a steady state does not depend on dt."""
    h = q[0]
    if h < p[P_H_DRY]:
        return (h, h * velocity(h, q[1], p[P_H_DRY]), q[2]), 0.0
    n = p[P_MANNING]
    if n == 0.0:
        return q, 0.0
    r = h
    if p[P_WALLS] != 0.0:
        b = p[P_WIDTH]
        r = b * h / (b + 2.0 * h)
    u = q[1] / h
    k = dt * p[P_GRAVITY] * n * n * abs(u) / r ** (4.0 / 3.0)
    return (h, q[1] / (1.0 + k), q[2]), 0.0
