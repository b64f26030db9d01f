"""What the granular step needs of each cell, computed once per cell and step (numba kernels).

The generic step asks the model for a cell's flux, its eigenvalue bounds (twice: one per
interface), its friction and its new largest eigenvalue, and each of these recovers the depth
again; the eigenvalues come from the closed-form cubic (acos, cos, sin), the most expensive
kernel of the model. ``cell_row`` recovers a state once and returns everything the step uses
of it: (h, W, regime), the flux, bounds of the extreme eigenvalues and |U|. The fast step
(``continuum.core.granular_step``) writes the rows of the new state into a table, which the
next step reads.

Eigenvalue bounds: the extreme roots of the characteristic polynomial
p(x) = x^3 - tr x^2 + m2 x - det, either from the cubic (``granular_waves.roots_of``, exact to
rounding) or by Newton steps from a guess just outside the previous bounds (``newton_bounds``),
which provably never land inside the spectrum, with the cubic as the fallback. Why the Newton
bound is safe, for the largest root (the smallest is the mirror image): if all three roots are
real, p is convex right of its inflection tr/3 (the mean of the roots), so a point x0 >= tr/3
with p'(x0) > 0 lies right of both critical points, and p(x0) > 0 then puts it right of the
largest root r. On [r, x0] p is convex and increasing, so p(x0) <= p'(x0) (x0 - r), i.e.
r <= x0 - p(x0)/p'(x0): the Newton step lands between r and x0. Rounding is covered by
evaluating p with an error bound and taking the step with the smaller |p| and larger p'.
Complex roots (the cubic then bounds by the real part +- the imaginary one) go to the cubic.
"""
from __future__ import annotations

import math

import numba as nb
# (the kernels divide by no quantity that can be 0, and take error_model="numpy": see the
# docstring of continuum.models.granular)

from continuum.models.granular import P_WEPS, _alphas, _inv_w, flux_of, layer_speed, recover_near
from continuum.models.granular_waves import char_poly, jac_of, roots_of

# columns of a cell table (rows: cells, ghosts included)
ROW_H = 0          # recovered flowing depth h [m]
ROW_W = 1          # W = C h [m]
ROW_REGIME = 2     # regime of the recovery (granular.REST, FREE, ...)
ROW_FLUX = 3       # the flux, columns 3, 4, 5
ROW_LO = 6         # lower bound of the smallest eigenvalue [m/s]
ROW_HI = 7         # upper bound of the largest eigenvalue [m/s]
ROW_SPEED = 8      # |U| (the second-order face test's cell speed) [m/s]
ROW_JAC = 9        # the matrix A's rows 2 and 3 (a10, a11, a12, a20, a21, a22; row 1 is (0, 0, 1))
ROW_COLUMNS = 15

_EPS = 2.220446049250313e-16
_THIRD = 1.0 / 3.0
# the guess lies this fraction of the previous bounds' spread outside them (a step moves the
# eigenvalues of a smooth flow by far less; a guess inside the spectrum falls back to the cubic)
GUESS_MARGIN = 1e-3
# one step: from 1e-3 of the spread outside, the bound lies a few 1e-6 of the spread outside the
# root (Newton's error, p''/(2 p') times the guess's distance squared); the next step's guess
# starts from it again, so the bounds do not drift
NEWTON_STEPS = 1


@nb.njit(cache=True, error_model="numpy")
def _poly(x, tr, m2, det):
    """(p(x), p'(x), bound of the rounding error of p, of p') by Horner's rule."""
    ax = abs(x)
    pv = ((x - tr) * x + m2) * x - det
    dv = (3.0 * x - 2.0 * tr) * x + m2
    ep = 8.0 * _EPS * (((ax + abs(tr)) * ax + abs(m2)) * ax + abs(det))
    ed = 8.0 * _EPS * ((3.0 * ax + 2.0 * abs(tr)) * ax + abs(m2))
    return pv, dv, ep, ed


@nb.njit(cache=True, error_model="numpy")
def _all_real(tr, m2, det):
    """The three roots are real with a margin the cubic's own test (disc >= -1e-10 scale^2) cannot
    contradict."""
    # (thirds as products: a division is a long link in the row's chain of dependent operations,
    # and the test's margin dwarfs the rounding)
    pp = m2 - tr * tr * _THIRD
    qq = -2.0 * tr * tr * tr * (_THIRD * _THIRD * _THIRD) + tr * m2 * _THIRD - det
    disc = -(4.0 * pp * pp * pp + 27.0 * qq * qq)
    # the cubic's scale^2 = max(|P|^1.5, |Q|)^2, without the power (a fifth of this kernel)
    return disc > 1e-8 * max(abs(pp * pp * pp), qq * qq, 1e-300)


@nb.njit(cache=True, error_model="numpy")
def _newton_side(x, tr, m2, det, side):
    """(ok, bound) from the guess x: side = 1 bounds the largest root from above, -1 the smallest
    from below (module docstring); ok is False where x is not provably outside the spectrum."""
    if side * (x - tr * _THIRD) <= 0.0:       # (an ulp off the inflection: p' < 0 there, refused)
        return False, x
    for k in range(NEWTON_STEPS):
        pv, dv, ep, ed = _poly(x, tr, m2, det)
        if not dv > ed:
            return k > 0, x
        gap = side * pv - ep            # a lower bound of |p(x)| on the outer side, if > 0
        if not gap > 0.0:
            return k > 0, x             # at the root to rounding: the previous iterate is the bound
        x = x - side * gap / (dv + ed)
    return True, x + side * 4.0 * _EPS * abs(x)


@nb.njit(cache=True, error_model="numpy")
def newton_bounds(tr, m2, det, lo_guess, hi_guess):
    """(ok, lower bound of the smallest root, upper bound of the largest) by Newton steps from
    guesses below / above the spectrum; ok is False where the cubic must decide."""
    if not _all_real(tr, m2, det):
        return False, lo_guess, hi_guess
    ok_hi, hi = _newton_side(hi_guess, tr, m2, det, 1.0)
    if not ok_hi:
        return False, lo_guess, hi_guess
    ok_lo, lo = _newton_side(lo_guess, tr, m2, det, -1.0)
    return ok_lo, lo, hi


@nb.njit(cache=True, error_model="numpy")
def bounds(tr, m2, det, lo_prev, hi_prev, newton):
    """(lower, upper) eigenvalue bounds: Newton from just outside the previous bounds where
    ``newton`` and provable, else the cubic's extreme roots (what the generic step uses)."""
    if newton:
        margin = GUESS_MARGIN * (hi_prev - lo_prev) + 1e-12 * (abs(hi_prev) + abs(lo_prev))
        ok, lo, hi = newton_bounds(tr, m2, det, lo_prev - margin, hi_prev + margin)
        if ok:
            return lo, hi
    real, l0, l1, l2 = roots_of(tr, m2, det)
    return l0, l2


@nb.njit(cache=True, error_model="numpy")
def cell_row(q, p, lo_prev, hi_prev, h_near, newton):
    """(h, W, regime, F0, F1, F2, eigenvalue lower bound, upper bound, |U|, A's rows 2 and 3) of
    the state q, the quantities the step uses, each to the bit as the model's own kernels compute
    it (``flux``, ``signal_speeds``, ``face_admissible``, ``_jac``) where ``newton`` is False
    (h_near then 0). h_near > 0: a depth close to q's, the start of the closure depth's Halley
    steps (``granular.recover_near``)."""
    h, w, regime = recover_near(q, p, h_near)
    return row_of(q, p, h, w, regime, lo_prev, hi_prev, newton)


@nb.njit(cache=True, error_model="numpy")
def row_of(q, p, h, w, regime, lo_prev, hi_prev, newton):
    """``cell_row`` of a state whose recovery (h, W, regime) on p is known."""
    a_flux, a_jac, slope = _alphas(w / h, p)
    iw = _inv_w(w, p[P_WEPS])
    f = flux_of(q[2], h, iw, a_flux, p)
    j = jac_of(q, p, h, w, regime, iw, a_jac, slope)
    tr, m2, det = char_poly(j)
    lo, hi = bounds(tr, m2, det, lo_prev, hi_prev, newton)
    return (h, w, float(regime), f[0], f[1], f[2], lo, hi, layer_speed(q[2], iw, a_flux),
            j[3], j[4], j[5], j[6], j[7], j[8])


@nb.njit(cache=True, error_model="numpy")
def row_matrix(r):
    """The matrix A of a row, as the 9-tuple ``granular_waves`` takes."""
    return (0.0, 0.0, 1.0, r[ROW_JAC], r[ROW_JAC + 1], r[ROW_JAC + 2], r[ROW_JAC + 3], r[ROW_JAC + 4],
            r[ROW_JAC + 5])


@nb.njit(cache=True, error_model="numpy")
def middle_eigenvalue(j, guess, newton):
    """(real, middle eigenvalue) of the matrix j: Newton iterations from ``guess`` where
    ``newton``, accepted once a step is below 1e-12 of the eigenvalues' scale at a point where
    p' < 0 (the middle root is the only root with p' < 0, and there are then three real roots);
    the cubic otherwise (``granular_waves.roots_of``: what the generic step uses)."""
    tr, m2, det = char_poly(j)
    if newton:
        tol = 1e-12 * (abs(tr) + math.sqrt(abs(m2)))
        x = guess
        for _ in range(4):
            pv, dv, ep, ed = _poly(x, tr, m2, det)
            if not dv < -ed:
                break
            step = pv / dv
            x -= step
            if abs(step) <= tol:
                return True, x
    real, l0, l1, l2 = roots_of(tr, m2, det)
    return real, l1


@nb.njit(cache=True, error_model="numpy")
def store_row(rows, i, r):
    """Row i of the table rows, as many columns as it has (ROW_JAC without the matrix: only HLLEM
    reads it, and at 1e6 cells the table's memory traffic is a third of the step)."""
    for k in range(min(rows.shape[1], ROW_COLUMNS)):
        rows[i, k] = r[k]


@nb.njit(cache=True, error_model="numpy")
def fresh_row(q, p):
    """``cell_row`` with the cubic's bounds (no previous row to start from)."""
    return cell_row(q, p, 0.0, 0.0, 0.0, False)

