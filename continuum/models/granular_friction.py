"""Coulomb bed friction of the granular model, in the time step (explicit where the flow moves
on smoothly, backward Euler where it starts, stops or changes regime; it stops a flow, never
reverses it) and in the second-order predictor.
State and parameters: :mod:`continuum.models.granular`.
"""
from __future__ import annotations

import math

import numba as nb
# (the kernels divide by no quantity that can be 0, and take error_model="numpy": see the
# docstring of continuum.models.granular)

from continuum.models.granular import (
    P_CREST,
    P_CSTAR,
    P_G,
    P_GX,
    P_HREST,
    P_KAPPA,
    P_SINPHI,
    P_SINPHI_S,
    P_STOP_DEPTH,
    P_WEPS,
    _depth_cap,
    _recover,
    recover_near,
)


@nb.njit(cache=True, error_model="numpy")
def sliding_friction(q, p):
    """The dynamic friction coefficient of a moving state q: sin(phi), or with a stop depth L
    (``stop_depth``) mu(h) = sin(phi) + (sin(phi_s) - sin(phi)) L / (L + h), the thickness
    dependence Pouliquen (1999) measured for the layers flows leave on rough inclines: thick
    layers slide at the stop angle, thin ones need nearly the start angle. A layer on a bed at
    slope s between the angles keeps moving only if thicker than h_stop = L (mu_s - s) / (s - mu)."""
    if p[P_STOP_DEPTH] <= 0.0:
        return p[P_SINPHI]
    h, w, regime = _recover(q, p)
    return sliding_friction_of(h, p)


@nb.njit(cache=True, error_model="numpy")
def sliding_friction_of(h, p):
    """``sliding_friction`` of a layer h deep."""
    depth = p[P_STOP_DEPTH]
    if depth <= 0.0:
        return p[P_SINPHI]
    return p[P_SINPHI] + (p[P_SINPHI_S] - p[P_SINPHI]) * depth / (depth + h)


@nb.njit(cache=True, error_model="numpy")
def _friction(q, p, dt, sin_phi):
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
    c = dt * p[P_G] * sin_phi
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


@nb.njit(cache=True, error_model="numpy")
def _rest_weight(q, p):
    """C h of the state q brought to rest (its resting layer): what the Coulomb test weighs."""
    cs = p[P_CSTAR]
    return max(cs * p[P_HREST] - max(cs * q[1] - q[0], 0.0), 0.0)


@nb.njit(cache=True, error_model="numpy")
def predictor_source(q_before, q_after, p, dt):
    """Friction over dt on a second-order face state, in the Hancock predictor.

    The predictor moves a face from q_before to q_after by the cell's own jump; the
    friction of the face's layer before the jump (explicit, g W sin(phi) dt) then acts:
    - a face moving on in its direction that the friction does not stop within dt
      (a smooth flow) gets the whole friction: the face state is then first-order
      accurate at t + dt/2, which the corrector needs for second order in time;
    - otherwise the friction may cancel the part of the change that speeds the face up,
      and no more (a face at rest is weighed against the static angle): a friction-held
      flow (a uniform flow on the friction slope, a pile below its start angle) is held,
      while a face that the friction would stop keeps its momentum for the corrector,
      whose implicit friction (``source_step_split``) decides whether the cell stops.
      (Stopping such faces in the predictor weighed a just-pushed face against the column
      the closure would mobilise and froze the dam break at its first step.)
    """
    h, w, regime = _recover(q_before, p)
    return predictor_source_known(q_before, w, q_after, p, dt)


@nb.njit(cache=True, error_model="numpy")
def predictor_source_known(q_before, w, q_after, p, dt):
    """``predictor_source`` with the W of q_before known."""
    m0 = q_before[2]
    m1 = q_after[2] + dt * p[P_GX] * w        # gravity along an inclined plane (0 if none)
    if m1 == 0.0:
        return (q_after[0], q_after[1], 0.0)
    c = dt * p[P_G]
    brake = c * sliding_friction(q_before, p) * w
    if m0 * m1 > 0.0 and brake < abs(m1):
        return (q_after[0], q_after[1], m1 - brake if m1 > 0.0 else m1 + brake)
    if m1 * m0 >= 0.0 and abs(m1) <= abs(m0):
        return (q_after[0], q_after[1], m1)
    if m0 == 0.0:
        brake = c * p[P_SINPHI_S] * w
    if m0 * m1 >= 0.0:
        push = abs(m1) - abs(m0)           # speeding up in the direction it already moved
    else:
        push = abs(m1)                     # set moving the other way: the whole new momentum
    cut = min(brake, push)
    return (q_after[0], q_after[1], m1 - cut if m1 > 0.0 else m1 + cut)


@nb.njit(cache=True, error_model="numpy")
def _plane_step(q, q_old, p, dt):
    """Q3 after gravity along an inclined plane and the Coulomb friction over dt (backward Euler
    on the net force, both on the same layer W(Q3)).

    At rest: the layer starts only if |Q3 + dt g sin(theta) W_r| exceeds the static friction
    dt g cos(theta) sin(phi_s) W_r of its resting layer. Moving (or started) with direction s:
    the net acceleration a = g sin(theta) s - g cos(theta) sin(phi) per unit weight. a <= 0: the
    friction's backward Euler with the net coefficient (it stops, never reverses). a > 0: the
    fixed point x = |Q3| + dt a W(x), iterated from x = |Q3| (W grows with x, so the iterates
    increase to the first fixed point): a Coulomb layer steeper than its friction fails to the
    depth the closure mobilises, for compact material the whole column above the rigid base.
    """
    gn = p[P_G]
    gx = p[P_GX]
    q3 = q[2]
    if q_old[2] == 0.0:
        w_r = _rest_weight(q, p)
        if abs(q3 + dt * gx * w_r) <= dt * gn * p[P_SINPHI_S] * w_r:
            return 0.0
    if q3 != 0.0:
        s = 1.0 if q3 > 0.0 else -1.0
    else:
        s = 1.0 if gx > 0.0 else -1.0
    a = gx * s - gn * sliding_friction(q, p)
    if a <= 0.0:
        x = _friction((q[0], q[1], abs(q3)), p, dt, -a / gn)
        return s * x if q3 != 0.0 else 0.0
    x = abs(q3) if q3 * s >= 0.0 else 0.0
    base = x
    for _ in range(50):
        h, w, regime = _recover((q[0], q[1], s * x), p)
        x_new = base + dt * a * w
        if abs(x_new - x) <= 1e-14 * x_new:
            x = x_new
            break
        x = x_new
    return s * x


@nb.njit(cache=True, error_model="numpy")
def _plane_midpoint(q, q_half, layer_half, h_near, p, dt):
    """(|Q3|, h, W, regime) after the net force on an inclined plane over dt by the explicit
    midpoint rule, dQ3 = dt (g sin(theta) s - g cos(theta) mu) W with s the direction of motion
    and W, mu those of the layer at t + dt/2 (layer_half, or q_half's recovery where its h < 0),
    or (-1, ...) where ``_plane_step``'s backward Euler must decide: the net force would take
    half the momentum or more (a flow stopping: an explicit step could reverse it), or the layer
    after the step is in another recovery regime than the half step's (it reaches the rigid base,
    or comes to rest). Where the flow is smooth this is second order in time; the backward Euler
    step is first order (its error halves with the time step)."""
    h_half, w_half, regime_half = layer_half
    if h_half < 0.0:
        h_half, w_half, regime_half = recover_near(q_half, p, h_near)
    q3 = q[2]
    s = 1.0 if q3 > 0.0 else -1.0
    push = dt * (p[P_GX] * s - p[P_G] * sliding_friction_of(h_half, p)) * w_half
    if not push > -0.5 * abs(q3):
        return -1.0, 0.0, 0.0, -1
    x = abs(q3) + push
    h, w, regime = recover_near((q[0], q[1], s * x), p, h_near)
    if regime != regime_half:
        return -1.0, 0.0, 0.0, -1
    return x, h, w, regime


@nb.njit(cache=True, error_model="numpy")
def source_step(q, p, dt):
    """First-order source step of a state q that was moving (as q itself, so the explicit step
    weighs its own layer): see ``source_step_split``."""
    return source_step_split(q, q, q, p, dt, False)


@nb.njit(cache=True, error_model="numpy")
def source_step_split(q, q_old, q_half, p, dt, second):
    """Coulomb bed friction over dt after the hyperbolic update q, then deposition/dilation:
    (new state, mixture volume removed). ``source_step_known`` with q_old's layer recovered
    where it is needed."""
    qn, removed, known, h, w, regime = source_step_known(q, q_old, -1.0, -1, 0.0, q_half, (-1.0, -1.0, -1), p, dt,
                                                         second)
    return qn, removed


@nb.njit(cache=True, error_model="numpy")
def _explicit_first_order(q, q_old, w_old, regime_old, h_near, p, dt):
    """(|Q3| after an explicit Coulomb step with the layer of q_old, its recovery) or (-1, ...)
    where the backward Euler step must decide (see ``source_step_known``; h_near: as there)."""
    if w_old < 0.0:
        h_old, w_old, regime_old = _recover(q_old, p)
    q3 = q[2]
    brake = dt * p[P_G] * sliding_friction(q_old, p) * w_old
    if not brake < 0.5 * abs(q3):
        return -1.0, 0.0, 0.0, -1
    x = abs(q3) - brake
    h, w, regime = recover_near((q[0], q[1], x if q3 > 0.0 else -x), p, h_near)
    if regime != regime_old:
        return -1.0, 0.0, 0.0, -1
    return x, h, w, regime


@nb.njit(cache=True, error_model="numpy")
def source_step_known(q, q_old, w_old, regime_old, h_near, q_half, layer_half, p, dt, second):
    """``source_step_split`` with q_old's recovered W and regime given (w_old < 0: recover them
    if needed): (new state, mixture volume removed, known, h, W, regime), where known says that
    (h, W, regime) is the recovery of the new state on p (so the step need not recover it again).
    h_near > 0: a depth close to the states' (the cell's before the step), from which the
    recoveries take their closure depth by Halley's iteration (``granular.recover_near``).
    layer_half: (h, W, regime) of the layer at t + dt/2 where the caller knows it (the granular
    step: the mean of the predicted faces' rows, regime -1 where their regimes differ), else
    h < 0: q_half's recovery.

    On an inclined plane (``plane_angle`` theta) gravity along it, g sin(theta) W, and the
    friction act together as one net force (``_plane_step``, backward Euler; a cell at rest is
    weighed against its static friction with the pressure push and that gravity); at second order
    a cell moving on in its direction takes the explicit midpoint rule on the net force instead
    (``_plane_midpoint``), under the same conditions as the flat bed's below.

    Static and dynamic friction: a cell that was at rest (q_old's momentum 0) starts only
    if the step's impulse exceeds the static friction dt g sin(phi_s) W_rest of its
    resting layer; once moving, the dynamic friction dQ3/dt = -g W sin(phi) sign(U) acts.
    First order, a cell moving on in its direction: the explicit Coulomb step with the W of
    the cell before the step (the step's own cached value), Q3 -= dt g sin(phi) W_old sign(U).
    Second order (``second``): the explicit midpoint rule, W from q_half (the cell at t + dt/2,
    the mean of its predicted faces): second order in time where the flow is smooth. Both
    explicit steps are taken only where the friction removes less than half the momentum
    (so they never reverse it) and the layer after it keeps its recovery regime (q_old's, resp.
    the half step's; that recovery is the new state's, so the step need not recover it again):
    where it starts, stops, reaches the rigid base (W jumps with the momentum there, e.g. from
    a resting layer to a deep column), or where the friction is stiff (a creeping compact
    column, whose explicit friction oscillated for a second in the failed pile), the backward
    Euler step (``_friction``) is used instead, so friction is weighed against the layer it
    acts on and the flow stops where it should, never reversing.

    Deposition: a cell at rest (Q3 = 0 after friction) or whose layer holds no
    solids (C h = 0) arrests into the resting layer: its excess mixture volume
    (M - M_r)/C* (the air the deposit expels) is removed from Q2; Q1 (all
    solids) is untouched. A cell denser than C* (M < 0) is dilated back to C*.
    """
    cs = p[P_CSTAR]
    q1 = q[0]
    q2 = q[1]
    q3 = q[2]
    known = False
    h = w = 0.0
    regime = -1
    if p[P_GX] != 0.0:
        x = -1.0
        if second and q_old[2] * q3 > 0.0 and q_half[2] * q3 > 0.0:
            x, h, w, regime = _plane_midpoint(q, q_half, layer_half, h_near, p, dt)
            known = x >= 0.0
        if x >= 0.0:
            q3 = x if q3 > 0.0 else -x
        else:
            q3 = _plane_step(q, q_old, p, dt)
    elif q3 != 0.0:
        qd = (q1, q2, q3)
        if q_old[2] == 0.0 and abs(q3) <= dt * p[P_G] * p[P_SINPHI_S] * _rest_weight(qd, p):
            x = 0.0
        else:
            x = -1.0
            if second and q_half[2] * q3 > 0.0:
                h_half, w_half, regime_half = layer_half
                if h_half < 0.0:
                    h_half, w_half, regime_half = recover_near(q_half, p, h_near)
                brake = dt * p[P_G] * sliding_friction_of(h_half, p) * w_half
                if brake < 0.5 * abs(q3):
                    x = abs(q3) - brake
                    h, w, regime = recover_near((q1, q2, x if q3 > 0.0 else -x), p, h_near)
                    if regime != regime_half:
                        x = -1.0
                    known = x >= 0.0
            elif not second and q_old[2] * q3 > 0.0:
                x, h, w, regime = _explicit_first_order(qd, q_old, w_old, regime_old, h_near, p, dt)
                known = x >= 0.0
            if x < 0.0:
                # the layer changes regime within the step (starts, stops, reaches the rigid
                # base) or the friction is stiff: W depends on the momentum there, implicitly
                # (a stop depth's mu(h) from the state before the friction: explicit in h)
                x = _friction(qd, p, dt, sliding_friction(qd, p))
        q3 = x if q3 > 0.0 else -x
    if q3 != 0.0:
        if not known:
            h, w, regime = recover_near((q1, q2, q3), p, h_near)
            known = True
        if w < p[P_WEPS]:
            q3 = 0.0          # the layer holds less solids than half a resting layer: it arrests
            known = False
    else:
        known = False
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
        known = False
    return (q1, q2, q3), removed, known, h, w, regime
