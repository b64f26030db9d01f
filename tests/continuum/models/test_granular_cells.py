"""The kernels of the granular step (continuum.models.granular_cells and the closed-form path
integral of continuum.models.granular) against independent answers: eigenvalue bounds against
numpy's eigenvalues of the same matrix, the path integral against a fine numerical quadrature of
the model's pointwise non-conservative product, the explicit friction against its no-reversal
property."""

import numpy as np
import pytest
from scipy.integrate import quad

from continuum.models import granular as gr
from continuum.models import granular_cells as gc
from continuum.models import granular_friction as gf
from continuum.models import granular_waves as gw
from continuum.models.closures import Closure
from continuum.models.registry import GRANULAR, _gr_params

CL = Closure()
P = tuple(float(v) for v in _gr_params(dict(GRANULAR.defaults, **CL.model_values(), rigid_base=0.0)))


def _states(rng, n):
    """Random granular states: flowing layers over a wide range of d/h and Fr, resting layers,
    layers down to the rigid base (z = 0), both directions."""
    out = []
    for _ in range(n):
        kind = rng.integers(4)
        eta = rng.uniform(0.01, 1.5)
        if kind == 0:                                   # on the closure
            h = min(10 ** rng.uniform(-3, 0), eta)
            u = rng.choice([-1, 1]) * 10 ** rng.uniform(-4, 0.7)
            c = float(CL.concentration(np.array([h]), np.array([u]))[0])
            out.append((c * h + CL.c_star * (eta - h), eta, float(CL.alpha(c)) * c * h * u))
        else:                                           # any admissible (Q1, Q2, Q3)
            m = 10 ** rng.uniform(-9, -1) if kind != 3 else 0.0
            q3 = 0.0 if kind == 1 else rng.choice([-1, 1]) * 10 ** rng.uniform(-6, 0)
            out.append((CL.c_star * eta - m, eta, q3))
    return out


def _eigen(q):
    a = np.zeros((3, 3))
    gw.jacobian(np.array(q), P, a)
    lam = np.linalg.eigvals(a)
    return lam, a


def test_newton_bounds_are_never_inside_numpys_spectrum():
    """Over 4000 random states and guesses on both sides of the extreme eigenvalues, a bound the
    Newton step accepts never lies inside [min, max] of numpy's eigenvalues of the same matrix
    (beyond numpy's rounding), and from a guess 1e-3 of the spread outside it is accepted (where
    the eigenvalues are distinct; an empty layer's are all 0, left to the cubic) and
    lies closer to the spectrum than the guess (median 3e-6 of the spread: Newton's error)."""
    rng = np.random.default_rng(7)
    accepted = outside_guesses = outside_accepted = 0
    excess = []
    for q in _states(rng, 4000):
        lam, a = _eigen(q)
        if np.abs(lam.imag).max() > 1e-9 * np.abs(lam).max():
            continue
        lo_true, hi_true = lam.real.min(), lam.real.max()
        spread = hi_true - lo_true
        scale = np.abs(lam).max()
        tol = 1e-11 * scale
        tr, m2, det = gw.char_poly(gw._jac(q, P))
        for offset in (rng.uniform(-0.5, 0.5), 1e-3):
            ok, lo, hi = gc.newton_bounds(tr, m2, det, lo_true - offset * spread, hi_true + offset * spread)
            distinct = np.diff(np.sort(lam.real)).min() > 1e-6 * scale
            if offset == 1e-3 and distinct:
                outside_guesses += 1
            if not ok:
                continue
            accepted += 1
            assert lo <= lo_true + tol and hi >= hi_true - tol, (q, lo, hi, lam)
            if offset == 1e-3 and distinct:
                outside_accepted += 1
                excess += [(hi - hi_true) / spread, (lo_true - lo) / spread]
    assert accepted > 3000
    assert outside_accepted >= 0.99 * outside_guesses
    assert max(excess) < 1e-3 and np.median(excess) < 1e-5


def test_newton_bounds_refuse_complex_and_inner_guesses_on_random_cubics():
    """Cubics with known roots: three real roots (some nearly double), or a complex pair. A guess
    inside the spectrum or a complex pair is never accepted; an accepted bound is outside."""
    rng = np.random.default_rng(11)
    for _ in range(3000):
        if rng.random() < 0.3:                          # a complex pair a +- ib and a real root r
            a, b, r = rng.normal(size=3)
            roots = np.array([a + 1j * abs(b) + 1e-6j, a - 1j * abs(b) - 1e-6j, r])
        else:
            roots = np.sort(rng.normal(size=3) * 10 ** rng.uniform(-3, 3))
            if rng.random() < 0.2:
                roots[1] = roots[2] * (1 - 1e-9)        # nearly double
        coeffs = np.real(np.poly(roots))                 # x^3 - tr x^2 + m2 x - det
        tr, m2, det = -coeffs[1], coeffs[2], -coeffs[3]
        re = np.sort(roots.real)
        spread = max(re[2] - re[0], 1e-12)
        lo_guess = re[0] + rng.uniform(-0.5, 0.5) * spread
        hi_guess = re[2] + rng.uniform(-0.5, 0.5) * spread
        ok, lo, hi = gc.newton_bounds(tr, m2, det, lo_guess, hi_guess)
        if np.iscomplexobj(roots) and np.abs(roots.imag).max() > 0:
            assert not ok
            continue
        if ok:
            tol = 1e-10 * np.abs(re).max()
            assert lo <= re[0] + tol and hi >= re[2] - tol


def test_bounds_with_the_cubic_fallback_bound_numpys_spectrum():
    """``bounds`` (Newton where provable, else the cubic) from the previous bounds of a nearby
    state (a step's change, 1e-4 relative in each component), with the depth by Halley's
    iteration from the nearby state's (as the step computes it). The spectrum is numpy's of the
    row's own matrix: a state on a regime boundary (a layer whose closure depth is the column
    down to the rigid base, to rounding) may take the other regime's matrix from Halley's depth
    than from the power's, 1 ulp apart (the matrix jumps there)."""
    rng = np.random.default_rng(3)
    for q in _states(rng, 2000):
        prev = tuple(v * (1 + 1e-4 * rng.standard_normal()) for v in q)
        r_prev = gc.fresh_row(prev, P)
        r = gc.cell_row(q, P, r_prev[gc.ROW_LO], r_prev[gc.ROW_HI], r_prev[gc.ROW_H], True)
        lam = np.linalg.eigvals(np.reshape(gc.row_matrix(r), (3, 3)))
        if np.abs(lam.imag).max() > 1e-9 * np.abs(lam).max():
            continue
        tol = 1e-10 * np.abs(lam).max()
        assert r[gc.ROW_LO] <= lam.real.min() + tol and r[gc.ROW_HI] >= lam.real.max() - tol


def _free_path(s, left, right):
    """The conserved state at s in [0, 1] on the path linear in (eta, h, C) between two flowing
    layers (h, C, eta, sign of U), realised on the closure's FREE regime: |Q3| = M h^1.5 / kappa,
    M = (C* - C) h (so that the recovery gives back h and C)."""
    h, c, eta = (a + s * (b - a) for a, b in zip(left[:3], right[:3]))
    m = (CL.c_star - c) * h
    return (c * h + CL.c_star * (eta - h), eta, left[3] * m * h ** 1.5 / P[gr.P_KAPPA])


def test_closed_form_path_integral_matches_a_fine_quadrature_of_the_pointwise_product():
    """The closed form of ``ncp_integral_of`` against scipy's adaptive quadrature of the model's
    pointwise B(Q) dQ/ds (``ncp``, built from the gradients of the recovery) along the path linear
    in (eta, h, C), on random pairs of flowing layers."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(60):
        sign = rng.choice([-1.0, 1.0])
        ends = []
        for _ in range(2):
            h = rng.uniform(0.01, 0.3)
            c = CL.c_star * rng.uniform(0.5, 0.999)
            ends.append((h, c, h + rng.uniform(0.0, 0.5), sign))
        qa, qb = _free_path(0.0, *ends), _free_path(1.0, *ends)
        ra, rb = gr._recover(qa, P), gr._recover(qb, P)
        if not (ra[2] == rb[2] == gr.FREE):
            continue
        checked += 1
        eps = 1e-6

        def integrand(s):
            q = _free_path(s, *ends)
            dq = tuple((b - a) / (2 * eps) for a, b in zip(_free_path(s - eps, *ends), _free_path(s + eps, *ends)))
            return gr.ncp(q, dq, P)[2]

        expected, err = quad(integrand, 0.0, 1.0, epsabs=1e-13, epsrel=1e-9, limit=200)
        closed = gr.ncp_integral_of(ra[0], ra[1], qa[1], rb[0], rb[1], qb[1], P[gr.P_G])
        assert closed == pytest.approx(expected, rel=1e-7, abs=1e-12)
        assert gr.ncp_integral(qa, qb, P) == (True, (0.0, 0.0, closed))
    assert checked > 30


def test_path_integral_across_a_regime_change_stays_on_the_gauss_segment():
    # a column flowing down to the rigid base next to a resting layer: no closed form there
    column = (CL.c_star * 1.2 - 1e-3, 1.2, 0.05)
    rest = gr.from_reconstruction((1.0, (CL.c_star - P[gr.P_CREST]) * P[gr.P_HREST], 0.0), P)
    assert gr._recover(column, P)[2] != gr._recover(rest, P)[2]
    assert gr.ncp_integral(column, rest, P)[0] is False


@pytest.mark.parametrize("second", [False, True])
def test_friction_from_the_cached_layer_never_reverses_the_momentum(second):
    """The source step with the cell's cached W and regime (``source_step_known``, first order:
    the explicit Coulomb step) on random states, time steps up to 10 s, and the previous state
    moving either way or at rest: the momentum keeps its sign or stops, never grows, and the
    solids are untouched."""
    rng = np.random.default_rng(13 + second)
    explicit = 0
    for q in _states(rng, 3000):
        if q[2] == 0.0:
            continue
        q_old = (q[0], q[1], q[2] * rng.choice([1.0, -1.0, 0.0, 1.0]) * rng.uniform(0.5, 1.5))
        h, w, regime = gr._recover(q_old, P)
        dt = 10 ** rng.uniform(-6, 1)
        (q1, q2, q3), removed, known, hk, wk, rk = gf.source_step_known(q, q_old, w, regime, h, q, (-1.0, -1.0, -1),
                                                                        P, dt, second)
        assert q1 == q[0]
        assert q3 == 0.0 or np.sign(q3) == np.sign(q[2])
        assert abs(q3) <= abs(q[2])
        if known:
            # the recovery the friction hands back is the new state's, its depth by Halley's
            # iteration from the old one's: the power's to a few ulp (test_closure_depth_...)
            # (the regimes agree but on a regime boundary, where the depths do to rounding)
            h_new, w_new, r_new = gr._recover((q1, q2, q3), P)
            assert hk == pytest.approx(h_new, rel=1e-14) and wk == pytest.approx(w_new, rel=1e-12, abs=1e-17)
            assert rk == r_new or hk == pytest.approx(h_new, rel=1e-15)
            explicit += 1
    assert explicit > 100


def test_closure_depth_by_halley_matches_the_power_and_the_exact_root():
    """The closure depth (K / M_e)^(2/3) by Halley's iteration from a depth up to 1 % off
    (``granular.closure_depth``, what the step takes from a cell's previous depth) lies within
    2 ulp of the exact root (extended precision) over 16 decades of K and 5 of M_e, and within
    12 ulp of the power (whose exponent 2/3 is rounded: the power is up to 12 ulp off itself);
    from a guess further off, or none, it is the power."""
    rng = np.random.default_rng(5)
    n = 20000
    k = 10 ** rng.uniform(-14, 2, n)
    me = 10 ** rng.uniform(-5, 0, n)
    exact = np.cbrt((k.astype(np.longdouble) / me.astype(np.longdouble)) ** 2)
    power = (k / me) ** (2.0 / 3.0)
    for spread in (1e-9, 1e-6, 1e-4, 9e-3):
        near = power * (1 + rng.uniform(-spread, spread, n))
        halley = np.array([gr.closure_depth(a, b, c) for a, b, c in zip(k, me, near)])
        ulp = np.spacing(power)
        assert np.abs((halley - exact) / ulp).max() <= 2.0
        assert np.abs((halley - power) / ulp).max() <= 12.0
    for a, b, c in zip(k[:200], me[:200], power[:200]):
        assert gr.closure_depth(a, b, 1.05 * c) == gr.closure_depth(a, b, 0.0) == (a / b) ** (2.0 / 3.0)
