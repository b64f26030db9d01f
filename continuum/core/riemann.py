"""Path-conservative Riemann solvers in fluctuation form.

Every solver has one signature, ``solver(model, ql, qr, fl, fr, p) -> (D-, D+, s)``
(fl, fr: the fluxes of the two states, which the scheme computes once per state):
given the two states of an interface it returns the fluctuations D- (to the
left cell) and D+ (to the right cell) with

    D- + D+ = F(qr) - F(ql) + int_0^1 B(psi(s)) dpsi/ds ds

along the straight segment psi(s) = ql + s (qr - ql), integrated with 3-point
Gauss-Legendre (the granular model between states of one recovery regime: along the path
linear in its primitive variables (eta, h, C), in closed form, ``model_table.ncp_integral``),
and the largest signal
speed it used (for the CFL check).

Solvers: path-conservative Rusanov, the Dumbser-Toro DOT Osher solver, and the
HLLEM solver of Dumbser and Balsara (2016), which restores the resolution of
the intermediate (here: stationary) field that plain HLL smears.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb

from continuum.models import model_table as mt

RUSANOV = 0
OSHER = 1
HLLEM = 2

# 3-point Gauss-Legendre on [0, 1]
_GL_S = (0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0)
_GL_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)


@dataclass(frozen=True)
class RiemannSolver:
    name: str
    solver_id: int
    description: str


SOLVERS = {
    "rusanov": RiemannSolver("rusanov", RUSANOV, "path-conservative Rusanov (local Lax-Friedrichs)"),
    "osher": RiemannSolver("osher", OSHER, "Dumbser-Toro DOT Osher, |A| by 3-point Gauss-Legendre"),
    "hllem": RiemannSolver("hllem", HLLEM, "Dumbser-Balsara HLLEM with the intermediate field resolved"),
}


@nb.njit(cache=True, error_model="numpy")
def _along(ql, dq, s):
    return (ql[0] + s * dq[0], ql[1] + s * dq[1], ql[2] + s * dq[2])


@nb.njit(cache=True, error_model="numpy")
def path_jump(model, ql, qr, p):
    """F(qr) - F(ql) + Gauss-Legendre integral of B(psi) dq: the 'A dq' of the segment."""
    return path_jump_fluxes(model, ql, qr, mt.flux(model, ql, p), mt.flux(model, qr, p), p)


@nb.njit(cache=True, error_model="numpy")
def path_jump_fluxes(model, ql, qr, fl, fr, p):
    """``path_jump`` with the end-point fluxes already known (the scheme reuses them)."""
    a0 = fr[0] - fl[0]
    a1 = fr[1] - fl[1]
    a2 = fr[2] - fl[2]
    if model == mt.GRANULAR:
        # within one recovery regime the granular model's path is linear in its primitive
        # variables, where the integral has a closed form (granular.ncp_integral)
        closed, b = mt.ncp_integral(model, ql, qr, p)
        if closed:
            return (a0 + b[0], a1 + b[1], a2 + b[2])
    dq = (qr[0] - ql[0], qr[1] - ql[1], qr[2] - ql[2])
    for j in range(3):
        b = mt.ncp(model, _along(ql, dq, _GL_S[j]), dq, p)
        w = _GL_W[j]
        a0 += w * b[0]
        a1 += w * b[1]
        a2 += w * b[2]
    return (a0, a1, a2)


@nb.njit(cache=True, error_model="numpy")
def _rusanov(model, ql, qr, fl, fr, p):
    a = path_jump_fluxes(model, ql, qr, fl, fr, p)
    sl, sr = mt.signal_speeds(model, ql, qr, p)
    return rusanov_of(a, max(abs(sl), abs(sr)), mt.dissipation_jump(model, ql, qr, p))


@nb.njit(cache=True, error_model="numpy")
def rusanov_of(a, s, j):
    """Rusanov's (D-, D+, s) from the path jump a, the speed s and the jump its viscosity acts on."""
    dm = (0.5 * (a[0] - s * j[0]), 0.5 * (a[1] - s * j[1]), 0.5 * (a[2] - s * j[2]))
    dp = (0.5 * (a[0] + s * j[0]), 0.5 * (a[1] + s * j[1]), 0.5 * (a[2] + s * j[2]))
    return dm, dp, s


@nb.njit(cache=True, error_model="numpy")
def _osher(model, ql, qr, fl, fr, p):
    if mt.momentum_reverses(model, ql, qr, p):
        # along the straight path the momentum passes through zero, where a granular state is
        # a resting layer whose |A| is nearly zero: Rusanov's dissipation for this interface
        return _rusanov(model, ql, qr, fl, fr, p)
    a = path_jump_fluxes(model, ql, qr, fl, fr, p)
    sl, sr = mt.signal_speeds(model, ql, qr, p)
    return osher_of(model, ql, qr, a, mt.bed_jump(model, ql, qr, p), max(abs(sl), abs(sr)), p)


@nb.njit(cache=True, error_model="numpy")
def osher_of(model, ql, qr, a, b, s, p):
    """DOT Osher's (D-, D+, s) from the path jump a, the bed-step strength b and the speed s:
    |A| integrated along the straight segment by 3-point Gauss-Legendre."""
    dq = (qr[0] - ql[0], qr[1] - ql[1], qr[2] - ql[2])
    m0 = m1 = m2 = 0.0
    for j in range(3):
        t = mt.abs_matrix_times(model, _along(ql, dq, _GL_S[j]), dq, b, p)
        w = _GL_W[j]
        m0 += w * t[0]
        m1 += w * t[1]
        m2 += w * t[2]
    dm = (0.5 * (a[0] - m0), 0.5 * (a[1] - m1), 0.5 * (a[2] - m2))
    dp = (0.5 * (a[0] + m0), 0.5 * (a[1] + m1), 0.5 * (a[2] + m2))
    return dm, dp, s


@nb.njit(cache=True, error_model="numpy")
def _hllem(model, ql, qr, fl, fr, p):
    a = path_jump_fluxes(model, ql, qr, fl, fr, p)
    sl, sr = mt.signal_speeds(model, ql, qr, p)
    return hllem_of(ql, qr, a, sl, sr, mt.intermediate_field(model, ql, qr, p))


@nb.njit(cache=True, error_model="numpy")
def hllem_of(ql, qr, a, sl, sr, field):
    """HLLEM's (D-, D+, s) from the path jump a, the signal-speed bounds (sl, sr) and the
    intermediate field (present, lambda, r, strength)."""
    smax = max(abs(sl), abs(sr))
    sl = min(sl, 0.0)
    sr = max(sr, 0.0)
    width = sr - sl
    if width <= 1e-300:  # no wave leaves the interface (both sides dry and at rest)
        half = (0.5 * a[0], 0.5 * a[1], 0.5 * a[2])
        return half, half, smax
    dq = (qr[0] - ql[0], qr[1] - ql[1], qr[2] - ql[2])
    present, lam, r, strength = field
    e0 = dq[0]
    e1 = dq[1]
    e2 = dq[2]
    if present:
        # remove the intermediate wave from the HLL dissipation, weighted by
        # delta = 1 - lambda^- / s_L - lambda^+ / s_R
        delta = 1.0
        if sl < 0.0:
            delta -= min(lam, 0.0) / sl
        if sr > 0.0:
            delta -= max(lam, 0.0) / sr
        amp = delta * strength
        e0 -= amp * r[0]
        e1 -= amp * r[1]
        e2 -= amp * r[2]
    c = sl * sr / width
    wl = -sl / width
    wr = sr / width
    dm = (wl * a[0] + c * e0, wl * a[1] + c * e1, wl * a[2] + c * e2)
    dp = (wr * a[0] - c * e0, wr * a[1] - c * e1, wr * a[2] - c * e2)
    return dm, dp, smax


@nb.njit(cache=True, error_model="numpy")
def _solve(solver, model, ql, qr, fl, fr, p):
    if solver == RUSANOV:
        return _rusanov(model, ql, qr, fl, fr, p)
    if solver == OSHER:
        return _osher(model, ql, qr, fl, fr, p)
    return _hllem(model, ql, qr, fl, fr, p)


@nb.njit(cache=True, error_model="numpy")
def fluctuations_fluxes(solver, model, ql, qr, fl, fr, pl, pr):
    """(D-, D+, signal speed) for the interface (ql, qr) whose fluxes fl, fr are known; pl, pr
    are the two cells' parameter tuples (their geometry: width, model field).

    Where the model reconstructs the interface (``model_table.hydrostatic_states``: shallow
    water at a bed or width step, the granular model at a rigid-base or width step) the
    solver works on the reconstructed states ql*, qr* on one geometry p* (width B*, the model's
    field: both returned by the model), and each
    side gets back the difference between its own flux and that of its reconstructed state,
    plus the geometry's thrust T (per unit length of channel), in its own cell's units (per
    unit width, B_l and B_r):

        D- = (B* (D-(ql*, qr*) + F(ql*)) - B_l F(ql) + T_l) / B_l
        D+ = (B_r F(qr) - B* (F(qr*) - D+(ql*, qr*)) - T_r) / B_r,

    i.e. the flux form B F_{i+1/2}^{L,R} = B* F(ql*, qr*) + T_{l,r} of Audusse et al. (2004)
    with the width of a quasi-1D channel. The conservative components keep one flux B* F per
    face; D- + D+ is then the reconstruction's geometry term, not the straight-path integral.
    With equal geometry and beds nothing changes (and no extra work is done).
    """
    changed, qls, qrs, bs, field, tl, tr = mt.hydrostatic_states(model, ql, qr, pl, pr)
    if not changed:
        return _solve(solver, model, ql, qr, fl, fr, pl)
    ps = mt.with_geometry(pl, bs, field)
    fls = mt.flux(model, qls, ps)
    frs = mt.flux(model, qrs, ps)
    dm, dp, s = _solve(solver, model, qls, qrs, fls, frs, ps)
    bl = pl[mt.P_WIDTH]
    br = pr[mt.P_WIDTH]
    dm = ((bs * (dm[0] + fls[0]) - bl * fl[0] + tl[0]) / bl,
          (bs * (dm[1] + fls[1]) - bl * fl[1] + tl[1]) / bl,
          (bs * (dm[2] + fls[2]) - bl * fl[2] + tl[2]) / bl)
    dp = ((br * fr[0] - bs * (frs[0] - dp[0]) - tr[0]) / br,
          (br * fr[1] - bs * (frs[1] - dp[1]) - tr[1]) / br,
          (br * fr[2] - bs * (frs[2] - dp[2]) - tr[2]) / br)
    return dm, dp, s


@nb.njit(cache=True, error_model="numpy")
def fluctuations(solver, model, ql, qr, p):
    """(D-, D+, signal speed) for the interface (ql, qr) of two cells of the same geometry p."""
    return fluctuations_fluxes(solver, model, ql, qr, mt.flux(model, ql, p), mt.flux(model, qr, p), p, p)
