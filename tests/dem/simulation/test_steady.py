"""The steady-state criterion on synthetic series with known answers."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dem.simulation.steady import ACCELERATING, ARRESTED, FLOWING, STEADY, SteadyMonitor, trend


def monitor(times, v, ke, window=1.0, tol=0.05, arrest=1e-3):
    m = SteadyMonitor(window, tol, arrest)
    for t, a, b in zip(times, v, ke):
        m.add(t, a, b)
    return m


def test_trend_recovers_slope():
    t = np.linspace(0, 2, 200)
    tr = trend(t, 1.0 + 0.3 * t)
    assert tr.slope == pytest.approx(0.3) and tr.slope_stderr < 1e-9


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), noise=st.floats(0.001, 0.02))
def test_stationary_noise_is_steady(seed, noise):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 101)
    v = 0.5 * (1 + noise * rng.standard_normal(t.size))
    ke = 2e-6 * (1 + noise * rng.standard_normal(t.size))
    assert monitor(t, v, ke).state() == STEADY


def test_short_history_is_not_judged():
    t = np.linspace(0, 0.5, 51)
    assert monitor(t, np.ones_like(t), np.ones_like(t)).state() == FLOWING


def test_creeping_trend_is_not_steady():
    # 10 % drift over the window, small noise: a creeping base layer must not pass.
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 101)
    v = 0.5 * (1 + 0.1 * t + 0.005 * rng.standard_normal(t.size))
    assert monitor(t, v, np.full_like(t, 1e-6)).state() in (FLOWING, ACCELERATING)


def test_correlated_noise_needs_more_evidence():
    # Strongly autocorrelated noise (AR(1), phi = 0.95) must widen the bound.
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 101)
    e = np.zeros(t.size)
    for i in range(1, t.size):
        e[i] = 0.95 * e[i - 1] + 0.02 * rng.standard_normal()
    tr_corr = trend(t, 1 + e)
    tr_white = trend(t, 1 + 0.02 * rng.standard_normal(t.size))
    assert tr_corr.n_effective < 0.2 * tr_white.n_effective


def test_acceleration_and_arrest():
    t = np.linspace(0, 1, 101)
    assert monitor(t, 0.1 + 0.5 * t, 1e-6 * (1 + t) ** 2).state() == ACCELERATING
    assert monitor(t, 1e-4 * np.exp(-t), 1e-12 * np.exp(-t)).state() == ARRESTED
