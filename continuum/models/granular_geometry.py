"""The granular model at an interface of two cells of different geometry (rigid base or static
bed, width): the states the Riemann solver sees on one geometry and the thrust of the step on
each side (``model_table.hydrostatic_states``). State and parameters: :mod:`continuum.models.granular`.
"""
from __future__ import annotations

import numba as nb

from continuum.models.geometry import P_WIDTH, with_geometry
from continuum.models.granular import P_CSTAR, P_EROSION_SPEED, P_G, P_ZRIGID, _recover


@nb.njit(cache=True, error_model="numpy")
def geometry_states(ql, qr, pl, pr):
    """The interface of two cells with different rigid bases or widths: (changed, ql*, qr*, B*,
    z*, thrust_l, thrust_r) (``model_table.hydrostatic_states``).

    The Riemann solver sees both states on one geometry p*: the higher rigid base
    z* = max(z_l, z_r) and the narrower width B* = min(B_l, B_r). The states are kept (Q
    carries no geometry; on the higher base a layer that flowed down to z_l recovers a
    shallower depth, and solids below z* cannot pass: the step is a wall for them, as the
    hydrostatic reconstruction's step is for water below it). The thrust is the momentum's
    non-conservative product along the geometry path from each side's base to z* at fixed
    Q: d(g C h^2/2) + g C h dz_b = g W dQ2 + (g h^2/2) dC with dQ2 = 0, exactly (``_step_thrust``),
    times B*. A width change needs no thrust: the pressure is in the non-conservative product
    (B times the per-width one), so the side walls' reaction g C h^2/2 dB cancels B's share of
    d(B g C h^2/2). At rest (Q3 = 0) the recovery does not see the base (the resting layer),
    so there is no thrust and rest stays exact over any base.
    """
    zl = pl[P_ZRIGID]
    zr = pr[P_ZRIGID]
    bl = pl[P_WIDTH]
    br = pr[P_WIDTH]
    zero = (0.0, 0.0, 0.0)
    if zl == zr and bl == br:
        return False, ql, qr, bl, zl, zero, zero
    b_star = min(bl, br)
    z_star = max(zl, zr)
    ps = with_geometry(pl, b_star, z_star)
    if pl[P_EROSION_SPEED] > 0.0:
        # under the erosion law the field is the static bed, stepped under every eroding flow
        qls, tl = _above_static_step(ql, pl, ps)
        qrs, tr = _above_static_step(qr, pr, ps)
        return True, qls, qrs, b_star, z_star, tl, tr
    return True, ql, qr, b_star, z_star, _base_thrust(ql, pl, ps), _base_thrust(qr, pr, ps)


@nb.njit(cache=True, error_model="numpy")
def _above_static_step(q, p, ps):
    """(state, thrust) of one side on the higher static bed of ps (the erosion law).

    The solids below z* neither pass nor carry their momentum across: the state on z* keeps
    its velocity, not its momentum (else a deep layer would push its whole solids discharge
    through the thin window above the step). The thrust is the exact path integral at fixed Q
    (dQ2 = 0, M fixed): g (h^2/2) dC with C = C* - M/h wherever the layer holds solids, i.e.
    (g M / 2) (h* - h) with both depths floored at M/C* (below it C = 0), ``_step_thrust`` (a
    trapezoid rule gave a deep layer in a pit of the static bed a thrust of four times its
    weight, and the pit accelerated without end)."""
    if p[P_ZRIGID] == ps[P_ZRIGID] or q[2] == 0.0:
        return q, (0.0, 0.0, 0.0)
    ha, wa, _ = _recover(q, p)
    hb, wb, _ = _recover(q, ps)
    t = _step_thrust(q, ha, hb, p, ps)
    if wa <= 0.0:
        return q, (0.0, 0.0, t)
    return (q[0], q[1], q[2] * min(wb / wa, 1.0)), (0.0, 0.0, t)


@nb.njit(cache=True, error_model="numpy")
def _step_thrust(q, ha, hb, p, ps):
    """The thrust of a base or static-bed step on a state q whose depth is ha on its own base
    and hb on the higher one: the exact path integral at fixed Q (dQ2 = 0, M fixed) of
    g (h^2/2) dC with C = C* - M/h wherever the layer holds solids, i.e. (g M / 2) (hb - ha)
    with both depths floored at M/C* (below it C = 0), times B*. (The trapezoid rule used
    before was 1.3 to 100 times off for a deep layer whose concentration falls to 0 along
    the path: tested against a 200,000-level path integral.)"""
    m = p[P_CSTAR] * q[1] - q[0]
    if m <= 0.0:
        return 0.0
    h_empty = m / p[P_CSTAR]
    return 0.5 * p[P_G] * m * (max(hb, h_empty) - max(ha, h_empty)) * ps[P_WIDTH]


@nb.njit(cache=True, error_model="numpy")
def _base_thrust(q, p, ps):
    if p[P_ZRIGID] == ps[P_ZRIGID] or q[2] == 0.0:
        return (0.0, 0.0, 0.0)
    ha, _, _ = _recover(q, p)
    hb, _, _ = _recover(q, ps)
    return (0.0, 0.0, _step_thrust(q, ha, hb, p, ps))
