"""The first-order shallow-water step fused into one pass, and a compiled time loop around it.

The generic step (``scheme.advance``) recomputes each cell's velocity and wave speed in every
kernel that sees the cell: the flux, both signal-speed bounds, the new state's largest
eigenvalue; five divisions and four square roots per cell and step. Two steps here:

- ``advance_first_order`` (any bed and width, any solver): every cell's (u, c = sqrt(g h)) is
  computed once when the sweep reaches it and handed to the flux and to the Rusanov speeds of
  its two interfaces; an interface between cells of different bed or width, HLLEM and Osher go
  through the generic ``riemann.fluctuations_fluxes`` unchanged.
- ``_flat_rusanov`` (Rusanov on a flat bed of one width): one pass over the state per step, in
  cache-sized blocks of vectorised loops (see below).

The operations and their order are those of the generic step (the same model functions,
``shallow_water``'s ``flux_with_velocity`` and ``signal_speeds_of``, or their spelled-out
equivalents), so the results are bit-identical (tests/continuum/core/test_fused_shallow_water.py).

``run_steps`` is the solver's time loop (``solver.solve``: dt from the CFL number, growth at
most x2, a posteriori Courant check, retries) for as many steps as it is allowed, so a
small grid does not pay the Python interpreter once per step; it returns to Python for each
snapshot, for progress reports, and for boundaries whose ghost values are Python functions of
time (one step per call there).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from continuum.core.riemann import RUSANOV, fluctuations_fluxes, path_jump_fluxes
from continuum.core.scheme import _load, _store, fill_ghosts
from continuum.models import shallow_water as sw
from continuum.models.geometry import with_geometry
from continuum.models.model_table import SHALLOW_WATER

# run_steps' status
STEPPED = 0        # took its steps (reached the target time or the step budget)
NOT_ADMISSIBLE = 1  # a step stayed inadmissible after every retry
COURANT = 2        # a step's Courant number stayed above cfl_max after every retry


@nb.njit(cache=True, error_model="numpy")
def _speeds(q, h_dry, g):
    """(max(h, 0), velocity, sqrt(g max(h, 0))) of a state, as the model's kernels compute them."""
    h = max(q[0], 0.0)
    return h, sw.velocity(q[0], q[1], h_dry), math.sqrt(g * h)


@nb.njit(cache=True, error_model="numpy")
def _rusanov(ql, qr, fl, fr, sl_state, sr_state, p):
    """``riemann._rusanov`` on shallow water with both sides' (h+, u, c) known."""
    a = path_jump_fluxes(SHALLOW_WATER, ql, qr, fl, fr, p)
    sl, sr = sw.signal_speeds_of(sl_state[0], sl_state[1], sl_state[2],
                                 sr_state[0], sr_state[1], sr_state[2], p[sw.P_H_DRY])
    s = max(abs(sl), abs(sr))
    j = sw.dissipation_jump(ql, qr, p)
    dm = (0.5 * (a[0] - s * j[0]), 0.5 * (a[1] - s * j[1]), 0.5 * (a[2] - s * j[2]))
    dp = (0.5 * (a[0] + s * j[0]), 0.5 * (a[1] + s * j[1]), 0.5 * (a[2] + s * j[2]))
    return dm, dp, s


@nb.njit(cache=True, error_model="numpy")
def _interface(solver, ql, qr, fl, fr, spl, spr, p, geometry, i):
    """(D-, D+, s) at the interface between cells i and i + 1."""
    if solver == RUSANOV and ql[2] == qr[2] and geometry[i, 0] == geometry[i + 1, 0]:
        return _rusanov(ql, qr, fl, fr, spl, spr, p)
    return fluctuations_fluxes(solver, SHALLOW_WATER, ql, qr, fl, fr,
                               with_geometry(p, geometry[i, 0], geometry[i, 1]),
                               with_geometry(p, geometry[i + 1, 0], geometry[i + 1, 1]))


@nb.njit(cache=True, error_model="numpy")
def advance_first_order(solver, q, q_new, p, geometry, dt, dx, ng, boundary_flux):
    """``scheme.advance`` for shallow water at first order (same arguments without the model,
    order and limiter, same return values), each cell's velocity and wave speed computed once."""
    n = q.shape[0] - 2 * ng
    r = dt / dx
    g = p[sw.P_GRAVITY]
    h_dry = p[sw.P_H_DRY]
    friction = p[sw.P_MANNING] != 0.0
    q_prev = _load(q, ng - 1)
    sp_prev = _speeds(q_prev, h_dry, g)
    f_prev = sw.flux_with_velocity(q_prev, sp_prev[1], g)
    q_i = _load(q, ng)
    sp_i = _speeds(q_i, h_dry, g)
    f_i = sw.flux_with_velocity(q_i, sp_i[1], g)
    dm, dp_prev, smax = _interface(solver, q_prev, q_i, f_prev, f_i, sp_prev, sp_i, p, geometry, ng - 1)
    b_prev = geometry[ng - 1, 0]
    for k in range(3):
        boundary_flux[0, k] = b_prev * (f_prev[k] + dm[k])
    s_new = 0.0
    bad = -1
    f_last = f_i
    for i in range(ng, ng + n):
        q_next = _load(q, i + 1)
        sp_next = _speeds(q_next, h_dry, g)
        f_next = sw.flux_with_velocity(q_next, sp_next[1], g)
        dm, dp, s = _interface(solver, q_i, q_next, f_i, f_next, sp_i, sp_next, p, geometry, i)
        if s > smax:
            smax = s
        qn = (q_i[0] - r * (dp_prev[0] + dm[0]),
              q_i[1] - r * (dp_prev[1] + dm[1]),
              q_i[2] - r * (dp_prev[2] + dm[2]))
        if qn[0] < h_dry or friction:   # sw.source_step does nothing else
            qn, _ = sw.source_step(qn, with_geometry(p, geometry[i, 0], geometry[i, 1]), dt)
        _store(q_new, i, qn)
        if bad < 0:
            if not (math.isfinite(qn[0]) and math.isfinite(qn[1]) and math.isfinite(qn[2])) \
                    or not qn[0] >= 0.0:
                bad = i - ng
            else:
                sp = _speeds(qn, h_dry, g)
                a_new = abs(sp[1]) + sp[2]    # sw.max_abs_speed
                if a_new > s_new:
                    s_new = a_new
        dp_prev = dp
        f_last = f_i
        q_i, sp_i, f_i = q_next, sp_next, f_next
    b_last = geometry[ng + n - 1, 0]
    for k in range(3):
        boundary_flux[1, k] = b_last * (f_last[k] + dm[k])
    return smax, s_new, bad, 0.0


@intrinsic
def _sqrt(typingctx, x):
    """The square root as the machine instruction (LLVM's llvm.sqrt): numba's math.sqrt calls
    the C library's sqrt, a function call per use that LLVM keeps in scalar loops. Both are the
    correctly rounded IEEE square root, so the values are the same."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.call(builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()]), args)

    return types.float64(types.float64), codegen


@intrinsic
def _bits(typingctx, x):
    """A float64's bits as an int64 (see _speed_key)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _from_bits(typingctx, x):
    """The float64 whose bits an int64 holds."""
    if x != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@nb.njit(cache=True, error_model="numpy")
def _speed_key(s):
    """A speed as an integer that orders as ``if s > largest: largest = s`` from largest = 0.0
    does: the bits of a float >= +0.0 order as the float, a negative float or -0.0 has the sign
    bit (a negative key, below the start 0), a NaN gets 0 (never taken). LLVM vectorises an
    integer maximum; a floating-point one it does not without fast-math flags, which would
    license it to drop the NaN tests too."""
    return _bits(s) if s == s else 0


# The flat-channel Rusanov step (the case of most benchmarks and dam breaks) is one pass over q
# in blocks of BLOCK cells: q is read once and q_new written once per step (72 bytes a cell in
# float64 with the write's cache-line fill, 36 in float32); everything else stays in a block's
# scratch rows (82 kB, in the L2 cache of any current CPU). A block is three loops that LLVM
# vectorises (4 lanes): the cells' primitives (one velocity and one sqrt(g h) each), the
# interfaces' Roe speeds and fluctuations, the update with its new states' largest speed. The
# next step recomputes the primitives of the states this one wrote (one division and one square
# root a cell) rather than keep them in per-cell rows: rows of the new states' (u, c) made the
# step 1.2 times slower at 1e5 and 1e6 cells and gained nothing at 1e4. Branches are selects:
# error_model="numpy" makes a division by zero give inf / nan instead of raising, so both sides
# are computed and the one not taken may divide by zero (its value is unused); the velocity's
# two cases share one division. A block with a film (h < h_dry), a non-admissible state or
# friction is updated again cell by cell as the generic step spells it (sw.source_step): rare,
# and it keeps the vector loops free of calls.
BLOCK = 1024
S_H, S_HU, S_HP, S_U, S_C, S_F1, S_DM0, S_DM1, S_DP0, S_DP1 = range(10)   # scratch rows
SCRATCH_ROWS = 10


@nb.njit(cache=True, error_model="numpy")
def _flat_block(qb, qnb, m, w, g, h_dry, r, bed):
    """One block of the flat-channel step: qb the old states of cells lo - 1 .. lo + m and qnb
    the new states of cells lo .. lo + m - 1 (flat views of q and q_new), ``bed`` the channel's
    one bed level. Leaves in w the cells' (h, hu, max(h, 0), u, c, momentum flux) (column j:
    cell lo - 1 + j) and the interfaces' (D-, D+) of depth and discharge (column k: between
    cells lo - 1 + k and lo + k). Returns the largest interface speed, the new states' largest
    |u| + c and how many new states need the cell-by-cell update (a film below h_dry, or
    non-finite or negative)."""
    for j in range(m + 2):                        # sw.velocity, sqrt(g max(h, 0)), sw.flux_with_velocity
        h = np.float64(qb[3 * j])
        hu = np.float64(qb[3 * j + 1])
        wet = h >= h_dry
        u = (hu if wet else 2.0 * h * hu) / (h if wet else h * h + h_dry * h_dry)
        if h <= 0.0:
            u = 0.0
        hp = max(h, 0.0)
        w[S_H, j] = h
        w[S_HU, j] = hu
        w[S_HP, j] = hp
        w[S_U, j] = u
        w[S_C, j] = _sqrt(g * hp)
        w[S_F1, j] = hu * u + 0.5 * g * h * h
    largest = 0
    for k in range(m + 1):
        # Rusanov's speed: sw.signal_speeds_of, the Roe bounds first and the dry and film cases
        # overriding them
        hl = w[S_HP, k]
        hr = w[S_HP, k + 1]
        ul = w[S_U, k]
        ur = w[S_U, k + 1]
        cl = w[S_C, k]
        cr = w[S_C, k + 1]
        u_roe = (cl * ul + cr * ur) / (cl + cr)
        c_roe = _sqrt(0.5 * (cl * cl + cr * cr))
        sl = min(ul - cl, u_roe - c_roe)
        sr = max(ur + cr, u_roe + c_roe)
        if hr <= h_dry:
            sl = ul - cl
            sr = ul + 2.0 * cl
        if hl <= h_dry:
            sl = ur - 2.0 * cr
            sr = ur + cr
            if hr <= h_dry:
                sl = min(ul - cl, ur - cr)
                sr = max(ul + cl, ur + cr)
        s = max(abs(sl), abs(sr))
        largest = max(largest, _speed_key(s))
        # _rusanov's fluctuations on a flat bed: the generic path jump adds to the flux jump
        # the three Gauss points' bed terms w g h(s) db, each exactly +0.0 (db = +0.0, h(s) >= 0
        # between two depths >= 0), and x + 0.0 + 0.0 + 0.0 is x + 0.0 (which turns a -0.0 into
        # +0.0, so it stays); the bed's own fluctuations are exactly 0
        j0 = (w[S_H, k + 1] + bed) - (w[S_H, k] + bed)     # sw.dissipation_jump
        j1 = w[S_HU, k + 1] - w[S_HU, k]
        a0 = j1 + 0.0
        a1 = (w[S_F1, k + 1] - w[S_F1, k]) + 0.0
        w[S_DM0, k] = 0.5 * (a0 - s * j0)
        w[S_DM1, k] = 0.5 * (a1 - s * j1)
        w[S_DP0, k] = 0.5 * (a0 + s * j0)
        w[S_DP1, k] = 0.5 * (a1 + s * j1)
    largest_new = 0
    irregular = 0
    for j in range(m):
        h = w[S_H, j + 1] - r * (w[S_DP0, j] + w[S_DM0, j + 1])
        hu = w[S_HU, j + 1] - r * (w[S_DP1, j] + w[S_DM1, j + 1])
        qnb[3 * j] = h
        qnb[3 * j + 1] = hu
        qnb[3 * j + 2] = bed                      # b - r (0 + 0)
        irregular += not (h >= h_dry and h >= 0.0 and h < math.inf and abs(hu) < math.inf)
        wet = h >= h_dry
        u = (hu if wet else 2.0 * h * hu) / (h if wet else h * h + h_dry * h_dry)
        if h <= 0.0:
            u = 0.0
        largest_new = max(largest_new, _speed_key(abs(u) + _sqrt(g * max(h, 0.0))))   # sw.max_abs_speed
    return _from_bits(largest), _from_bits(largest_new), irregular


@nb.njit(cache=True, error_model="numpy")
def _flat_rusanov(q, q_new, p, geometry, dt, dx, ng, boundary_flux, w):
    """``advance_first_order`` for Rusanov on a flat bed in a channel of one width (``flat_channel``),
    the same values to the bit; w: the (SCRATCH_ROWS, BLOCK + 2) scratch."""
    n = q.shape[0] - 2 * ng
    r = dt / dx
    g = p[sw.P_GRAVITY]
    h_dry = p[sw.P_H_DRY]
    friction = p[sw.P_MANNING] != 0.0
    bed = np.float64(q[ng, 2])
    q_flat = q.reshape(-1)
    q_new_flat = q_new.reshape(-1)
    smax = 0.0
    s_new = 0.0
    bad = -1
    m = 0
    for lo in range(ng, ng + n, BLOCK):
        m = min(BLOCK, ng + n - lo)
        s, s_block, irregular = _flat_block(q_flat[3 * (lo - 1):3 * (lo + m + 1)], q_new_flat[3 * lo:3 * (lo + m)],
                                            m, w, g, h_dry, r, bed)
        if s > smax:
            smax = s
        if lo == ng:
            b = geometry[ng - 1, 0]
            boundary_flux[0, 0] = b * (w[S_HU, 0] + w[S_DM0, 0])
            boundary_flux[0, 1] = b * (w[S_F1, 0] + w[S_DM1, 0])
            boundary_flux[0, 2] = b * (0.0 + 0.0)
        if irregular > 0 or friction:
            # the block cell by cell as advance_first_order: the source step (films, friction),
            # the first non-admissible cell, the largest speed of the new states before it
            s_block = 0.0
            for j in range(m):
                i = lo + j
                qn = (np.float64(q[i, 0]) - r * (w[S_DP0, j] + w[S_DM0, j + 1]),
                      np.float64(q[i, 1]) - r * (w[S_DP1, j] + w[S_DM1, j + 1]),
                      np.float64(q[i, 2]))
                if qn[0] < h_dry or friction:   # sw.source_step does nothing else
                    qn, _ = sw.source_step(qn, with_geometry(p, geometry[i, 0], geometry[i, 1]), dt)
                q_new[i, 0] = qn[0]
                q_new[i, 1] = qn[1]
                q_new[i, 2] = qn[2]
                if bad < 0:
                    if not (math.isfinite(qn[0]) and math.isfinite(qn[1]) and math.isfinite(qn[2])
                            and qn[0] >= 0.0):
                        bad = i - ng
                    else:
                        sp = _speeds(qn, h_dry, g)
                        if abs(sp[1]) + sp[2] > s_block:
                            s_block = abs(sp[1]) + sp[2]
        elif bad >= 0:   # a block after the first non-admissible cell adds nothing
            s_block = 0.0
        if s_block > s_new:
            s_new = s_block
    b = geometry[ng + n - 1, 0]
    boundary_flux[1, 0] = b * (w[S_HU, m] + w[S_DM0, m])
    boundary_flux[1, 1] = b * (w[S_F1, m] + w[S_DM1, m])
    boundary_flux[1, 2] = b * (0.0 + 0.0)
    return smax, s_new, bad, 0.0


@nb.njit(cache=True, error_model="numpy")
def flat_channel(q, geometry, ng):
    """Whether every interface the step sees (cells ng - 1 .. ng + n) has one bed and one width,
    and the two ghosts a finite depth >= 0 (as the interior has)."""
    n = q.shape[0] - 2 * ng
    for j in range(ng - 1, ng + n + 1):
        if q[j, 2] != q[ng, 2] or geometry[j, 0] != geometry[ng, 0]:
            return False
    return math.isfinite(q[ng - 1, 0]) and math.isfinite(q[ng + n, 0]) and q[ng - 1, 0] >= 0.0 \
        and q[ng + n, 0] >= 0.0 and math.isfinite(q[ng, 2])


@nb.njit(cache=True, error_model="numpy")
def run_steps(solver, q, q_new, p, geometry, dx, ng, cfl, cfl_max, max_retries, t, target, dt_prev, s,
              max_steps, kind_left, kind_right, value_left, mask_left, value_right, mask_right, momentum,
              boundary_flux, boundary_in):
    """Up to ``max_steps`` steps of ``solver.solve``'s loop from time t towards ``target``, the ghosts of
    q filled for t on entry (later steps refill them here; only for boundaries whose values are
    constant). dt_prev <= 0: no previous step. Accumulates the boundary inflow into boundary_in.
    Returns (status, t, dt_prev, s, steps, rejected, swapped, dt, courant, bad): swapped tells
    whether the new state ended in the array passed as q_new; on a failure, dt, courant and bad
    (interior cell index) describe the step that failed (its new state is in q_new)."""
    steps = 0
    rejected = 0
    swapped = False
    dt = 0.0
    # the bed and the width do not change in time (the bed's fluctuations are zero), nor do the ghosts'
    flat = solver == RUSANOV and flat_channel(q, geometry, ng)
    scratch = np.empty((SCRATCH_ROWS, BLOCK + 2))
    while steps < max_steps:
        if steps > 0:
            fill_ghosts(q, ng, kind_left, kind_right, value_left, mask_left, value_right, mask_right, momentum)
        dt = cfl * dx / s if s > 0 else target - t
        if dt_prev > 0.0:
            dt = min(dt, 2.0 * dt_prev)
        dt = min(dt, target - t)
        for attempt in range(max_retries + 1):
            if flat:
                used, s_new, bad, _ = _flat_rusanov(q, q_new, p, geometry, dt, dx, ng, boundary_flux, scratch)
            else:
                used, s_new, bad, _ = advance_first_order(solver, q, q_new, p, geometry, dt, dx, ng, boundary_flux)
            courant = dt * max(used, s_new) / dx if bad < 0 else math.inf
            if courant <= cfl_max * (1.0 + 1e-12) and bad < 0:
                break
            rejected += 1
            if attempt == max_retries:
                status = NOT_ADMISSIBLE if bad >= 0 else COURANT
                return status, t, dt_prev, s, steps, rejected, swapped, dt, courant, bad
            dt = dt * (0.9 * cfl / courant if bad < 0 else 0.5)
        for k in range(boundary_in.shape[0]):
            boundary_in[k] += dt * (boundary_flux[0, k] - boundary_flux[1, k])
        q, q_new = q_new, q
        swapped = not swapped
        t = t + dt if t + dt < target * (1 - 1e-14) else target
        dt_prev = dt
        s = s_new
        steps += 1
        if t >= target:
            break
    return STEPPED, t, dt_prev, s, steps, rejected, swapped, dt, 0.0, -1
