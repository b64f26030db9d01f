"""The steady-state criterion on synthetic series of known shape.

Each series is fed to the monitor check by check, as a run would, and judged every few checks.
The known answer is the true remaining change of the series at the time it is called steady:
for an exponential approach v = 1 - exp(-t / tau) it is exp(-t/tau) / (1 - exp(-t/tau)); for a
linear drift it is unbounded. Noise is multiplicative, 0.5 % (the v_flow noise of scaled-small
is 0.6-1.2 % per check with lag-1 correlation 0.65).
"""
import math

import numpy as np
import pytest

from dem.simulation.steady import (ACCELERATING, ARRESTED, DECELERATING, FLOWING, STEADY, SteadyMonitor,
                                   remaining_change, trend, wall_centre_ratio)

CHECK = 0.01       # s between checks
WINDOW = 0.4       # s
TOL = 0.05
TAU_MAX = 8.0      # s, the longest time constant the test must rule out
NOISE = 0.005


def feed(values, times, every=5, wall_ratio=None):
    """Feed a series; return (time first called steady or None, monitor, last state)."""
    m = SteadyMonitor(WINDOW, TOL, 1e-6, windows=3, time_constant=TAU_MAX)
    for i, (t, v) in enumerate(zip(times, values)):
        m.add(t, v, 0.5 * v * v, None if wall_ratio is None else wall_ratio[i])
        if i % every == 0 and m.state() == STEADY:
            return t, m, STEADY
    return None, m, m.state()


def times(duration):
    return np.arange(1, int(round(duration / CHECK)) + 1) * CHECK


def ar1(n, corr_time, rng):
    """Unit-variance stationary noise with correlation time ``corr_time`` (s)."""
    phi = math.exp(-CHECK / corr_time)
    e = np.empty(n)
    e[0] = rng.standard_normal()
    for i in range(1, n):
        e[i] = phi * e[i - 1] + math.sqrt(1 - phi * phi) * rng.standard_normal()
    return e


def test_trend_recovers_slope():
    t = np.linspace(0, 2, 200)
    tr = trend(t, 1.0 + 0.3 * t)
    assert tr.slope == pytest.approx(0.3) and tr.slope_stderr < 1e-9


def test_remaining_change_of_an_exact_exponential():
    # y = 2 - 0.3 exp(-t/0.5) + 0.005 % noise at t_end = 2: the change still to come is 0.3 exp(-4).
    t = np.linspace(0, 2, 201)
    y = 2 - 0.3 * np.exp(-t / 0.5) + 1e-4 * np.random.default_rng(0).standard_normal(t.size)
    a, upper, tau, _ = remaining_change(t, y, 8.0, 0.05)
    assert tau == pytest.approx(0.5, rel=0.05)
    assert upper >= abs(a) >= 0.3 * math.exp(-4) * 0.97
    assert upper < 0.3 * math.exp(-4) * 1.1  # 0.01 % noise: far-off tau are rejected


@pytest.mark.parametrize("tau", [0.1, 0.3, 1.0, 3.0, 10.0, 20.0])
def test_exponential_approach_is_steady_only_when_close_to_its_end(tau):
    rng = np.random.default_rng(int(tau * 10))
    t = times(8.0)
    v = (1 - np.exp(-t / tau)) * (1 + NOISE * rng.standard_normal(t.size))
    when, m, state = feed(v, t)
    if when is not None:
        remaining = math.exp(-when / tau) / (1 - math.exp(-when / tau))
        assert remaining < TOL, f"called steady at {when:.2f} s with {remaining:.1%} still to come"
    if tau <= 0.3:
        assert state == STEADY  # the positive control: fast approaches are recognised
    if tau >= 10.0:
        # The run (8 s) cannot tell where it ends: not steady, with the drift measured.
        assert state in (FLOWING, ACCELERATING)
        assert m.judgements()["velocity"].drift_rate > 0.01


@pytest.mark.parametrize("rate", [0.01, 0.02, 0.05, 0.10])
def test_linear_drift_is_never_steady(rate):
    rng = np.random.default_rng(int(rate * 1000))
    t = times(8.0)
    v = (1 + rate * t) * (1 + NOISE * rng.standard_normal(t.size))
    when, m, state = feed(v, t)
    assert when is None
    j = m.judgements()["velocity"]
    assert j.drift_rate == pytest.approx(rate / (1 + rate * 7.4), rel=0.3)  # relative to the recent mean


@pytest.mark.parametrize("corr_time", [0.01, 0.05, 0.1, 0.2, 0.4])
def test_stationary_correlated_noise_is_steady(corr_time):
    rng = np.random.default_rng(int(corr_time * 100))
    t = times(8.0)
    v = 0.3 * (1 + NOISE * ar1(t.size, corr_time, rng))
    when, _, state = feed(v, t)
    assert state == STEADY and when < 8.0


def test_slow_wall_layer_keeps_the_flow_unsteady():
    # The mean is steady, but the wall/centre velocity ratio still relaxes with tau = 20 s.
    rng = np.random.default_rng(7)
    t = times(8.0)
    v = 0.3 * (1 + NOISE * rng.standard_normal(t.size))
    ratio = 0.5 + 0.3 * (1 - np.exp(-t / 20.0))
    when, m, _ = feed(v, t, wall_ratio=ratio)
    assert when is None
    js = m.judgements()
    assert js["velocity"].passes(TOL) and not js["wall_ratio"].passes(TOL)


def test_short_history_is_not_judged():
    t = times(1.0)
    m = SteadyMonitor(WINDOW, TOL, 1e-6, windows=3, time_constant=TAU_MAX)
    for a in t:
        m.add(a, 1.0, 1.0)
    assert m.state() == FLOWING and m.judgements() is None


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


def test_acceleration_deceleration_and_arrest():
    t = times(2.0)
    m = SteadyMonitor(WINDOW, TOL, 1e-3, windows=3, time_constant=TAU_MAX)
    for a in t:
        m.add(a, 0.1 + 0.5 * a, 1e-6 * (1 + a) ** 2)
    assert m.state() == ACCELERATING
    m = SteadyMonitor(WINDOW, TOL, 1e-3, windows=3, time_constant=TAU_MAX)
    for a in t:
        m.add(a, 0.3 * math.exp(-a / 1.0), 1e-6 * math.exp(-2 * a))  # creeping towards arrest
    assert m.state() == DECELERATING
    m = SteadyMonitor(WINDOW, TOL, 1e-3, windows=3, time_constant=TAU_MAX)
    for a in t:
        m.add(a, 1e-4 * math.exp(-a), 1e-12 * math.exp(-a))
    assert m.state() == ARRESTED


def test_bad_parameters_say_which():
    with pytest.raises(ValueError, match="windows"):
        SteadyMonitor(WINDOW, TOL, 1e-3, windows=1)


def test_wall_centre_ratio_of_a_known_layout():
    # width 10 d: grains within one d of a wall move at 0.2, those in the central third at 0.5;
    # the grain between them counts in neither group.
    d = 1.0
    x = np.array([0.5, 9.6, 3.0, 4.0, 5.0, 6.0])
    vy = np.array([0.2, 0.2, 9.9, 0.5, 0.5, 0.5])
    assert wall_centre_ratio(x, vy, np.ones(6), 10.0, d) == pytest.approx(0.4)
    assert wall_centre_ratio(x[2:], vy[2:], np.ones(4), 10.0, d) == 0.0  # no grain at the walls
