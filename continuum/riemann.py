"""Path-conservative Riemann solvers in fluctuation form.

Every solver has one signature: given the two states of an interface it fills
the fluctuations D- (to the left cell) and D+ (to the right cell) with
D- + D+ = F(qr) - F(ql) + int_0^1 B(psi(s)) dpsi/ds ds along the straight
segment psi(s) = ql + s (qr - ql), integrated with 3-point Gauss-Legendre,
and returns the largest signal speed it used (for the CFL check).

Solvers: path-conservative Rusanov, the Dumbser-Toro DOT Osher solver, and the
HLLEM solver of Dumbser and Balsara (2016), which restores the resolution of
the intermediate (here: stationary) fields that plain HLL smears.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb

from continuum import model_table as mt

RUSANOV = 0
OSHER = 1
HLLEM = 2

# 3-point Gauss-Legendre on [0, 1]
_GL_S = (0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0)
_GL_W = (5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0)

# Rows of the per-thread scratch array (shape (N_SCRATCH, MAX_VARS)).
_PSI, _DQ, _TMP, _ADQ, _FL, _FR, _AUX, _LAM = range(8)
N_SCRATCH = 8 + 2 * mt.MAX_VARS  # + right and left intermediate eigenvectors


@dataclass(frozen=True)
class RiemannSolver:
    name: str
    solver_id: int
    description: str


SOLVERS = {
    "rusanov": RiemannSolver("rusanov", RUSANOV, "path-conservative Rusanov (local Lax-Friedrichs)"),
    "osher": RiemannSolver("osher", OSHER, "Dumbser-Toro DOT Osher, |A| by 3-point Gauss-Legendre"),
    "hllem": RiemannSolver("hllem", HLLEM, "Dumbser-Balsara HLLEM with the intermediate fields resolved"),
}


@nb.njit(cache=True)
def path_jump(model, ql, qr, p, adq, work):
    """adq = F(qr) - F(ql) + Gauss-Legendre integral of B(psi) dq (the 'A dq' of the segment)."""
    nv = ql.size
    psi = work[_PSI, :nv]
    dq = work[_DQ, :nv]
    tmp = work[_TMP, :nv]
    fl = work[_FL, :nv]
    fr = work[_FR, :nv]
    for k in range(nv):
        dq[k] = qr[k] - ql[k]
    mt.flux(model, ql, p, fl)
    mt.flux(model, qr, p, fr)
    for k in range(nv):
        adq[k] = fr[k] - fl[k]
    for j in range(3):
        s = _GL_S[j]
        w = _GL_W[j]
        for k in range(nv):
            psi[k] = ql[k] + s * dq[k]
        mt.ncp(model, psi, dq, p, tmp)
        for k in range(nv):
            adq[k] += w * tmp[k]


@nb.njit(cache=True)
def _rusanov(model, ql, qr, p, dm, dp, work):
    nv = ql.size
    adq = work[_ADQ, :nv]
    jump = work[_AUX, :nv]
    path_jump(model, ql, qr, p, adq, work)
    sl, sr = mt.signal_speeds(model, ql, qr, p)
    smax = max(abs(sl), abs(sr))
    mt.dissipation_jump(model, ql, qr, p, jump)
    for k in range(nv):
        dm[k] = 0.5 * (adq[k] - smax * jump[k])
        dp[k] = 0.5 * (adq[k] + smax * jump[k])
    return smax


@nb.njit(cache=True)
def _osher(model, ql, qr, p, dm, dp, work):
    nv = ql.size
    adq = work[_ADQ, :nv]
    absdq = work[_AUX, :nv]
    psi = work[_PSI, :nv]
    dq = work[_DQ, :nv]
    tmp = work[_TMP, :nv]
    path_jump(model, ql, qr, p, adq, work)
    # dq is left in work[_DQ] by path_jump
    for k in range(nv):
        absdq[k] = 0.0
    for j in range(3):
        s = _GL_S[j]
        w = _GL_W[j]
        for k in range(nv):
            psi[k] = ql[k] + s * dq[k]
        mt.abs_matrix_times(model, psi, dq, p, tmp)
        for k in range(nv):
            absdq[k] += w * tmp[k]
    for k in range(nv):
        dm[k] = 0.5 * (adq[k] - absdq[k])
        dp[k] = 0.5 * (adq[k] + absdq[k])
    sl, sr = mt.signal_speeds(model, ql, qr, p)
    return max(abs(sl), abs(sr))


@nb.njit(cache=True)
def _hllem(model, ql, qr, p, dm, dp, work):
    nv = ql.size
    adq = work[_ADQ, :nv]
    proj = work[_AUX, :nv]
    qm = work[_PSI, :nv]
    dq = work[_DQ, :nv]
    lam = work[_LAM, :nv]
    r = work[8:8 + nv, :nv]
    l = work[8 + mt.MAX_VARS:8 + mt.MAX_VARS + nv, :nv]
    path_jump(model, ql, qr, p, adq, work)
    sl, sr = mt.signal_speeds(model, ql, qr, p)
    smax = max(abs(sl), abs(sr))
    sl = min(sl, 0.0)
    sr = max(sr, 0.0)
    width = sr - sl
    if width <= 1e-300:
        # No wave leaves the interface (both sides at rest and dry).
        for k in range(nv):
            dm[k] = 0.5 * adq[k]
            dp[k] = 0.5 * adq[k]
        return smax
    for k in range(nv):
        qm[k] = 0.5 * (ql[k] + qr[k])
        proj[k] = 0.0
    n_fields = mt.intermediate_fields(model, qm, p, lam, r, l)
    for f in range(n_fields):
        lm = min(lam[f], 0.0)
        lp = max(lam[f], 0.0)
        delta = 1.0
        if sl < 0.0:
            delta -= lm / sl
        if sr > 0.0:
            delta -= lp / sr
        amp = 0.0
        for k in range(nv):
            amp += l[f, k] * dq[k]
        amp *= delta
        for k in range(nv):
            proj[k] += amp * r[k, f]
    a = sl * sr / width
    for k in range(nv):
        diss = a * (dq[k] - proj[k])
        dm[k] = -sl / width * adq[k] + diss
        dp[k] = sr / width * adq[k] - diss
    return smax


@nb.njit(cache=True)
def fluctuations(solver, model, ql, qr, p, dm, dp, work):
    """Fill D- (dm) and D+ (dp) for the interface (ql, qr); return the signal speed used."""
    if solver == RUSANOV:
        return _rusanov(model, ql, qr, p, dm, dp, work)
    if solver == OSHER:
        return _osher(model, ql, qr, p, dm, dp, work)
    return _hllem(model, ql, qr, p, dm, dp, work)
