"""The statistical steady-state test and the flow verdicts (pure numpy, no LAMMPS).

Criterion (documented in docs/dem-runs.md): over the last ``window`` seconds of
checks, fit a straight line to each monitored series (mean downstream velocity
of the free grains, and their kinetic energy). The flow is steady when, for
every series, the 95 % upper confidence bound of the relative drift over the
window is below ``tolerance``:

    (|b| + 2 s_b) * window / |mean| < tolerance

where b is the fitted slope and s_b its standard error. The standard error is
corrected for serial correlation of the residuals (checks closer than the
flow's correlation time are not independent) with the lag-1 autocorrelation
r1: n_eff = n (1 - r1) / (1 + r1). A bound, not the slope alone, is used so a
noisy short window cannot pass by chance: the test needs both a small trend
and enough data to show it. The velocity and the kinetic energy are both
tested because a creeping base layer changes the mean velocity slowly while
the energy, dominated by the fast surface grains, looks settled.

The pile has arrested when the mean flow speed stays below
``arrest_speed * sqrt(g d)`` over the whole window. The flow is accelerating
when the lower confidence bound of the velocity drift exceeds the tolerance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

STEADY, FLOWING, ARRESTED, ACCELERATING = "steady", "flowing", "arrested", "accelerating"


@dataclass(frozen=True)
class Trend:
    """Linear trend of one series over a window."""

    mean: float
    slope: float          # per second
    slope_stderr: float   # per second, corrected for serial correlation
    n_effective: float
    window: float         # s

    @property
    def relative_drift(self) -> float:
        """Fitted change over the window relative to the mean."""
        return self.slope * self.window / _safe(self.mean)

    @property
    def drift_upper(self) -> float:
        """95 % upper bound of |relative drift|."""
        return (abs(self.slope) + 2.0 * self.slope_stderr) * self.window / _safe(self.mean)

    @property
    def drift_lower(self) -> float:
        """95 % lower bound of the signed relative drift (positive: surely growing)."""
        return (self.slope - 2.0 * self.slope_stderr) * self.window / _safe(self.mean)


def _safe(mean: float) -> float:
    return max(abs(mean), 1e-300)


def trend(times, values) -> Trend:
    """Least-squares line through (times, values) with a serial-correlation corrected error.

    >>> t = np.linspace(0, 1, 50); tr = trend(t, 2.0 + 0.0 * t)
    >>> round(tr.slope, 12), tr.mean
    (0.0, 2.0)
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(values, dtype=float)
    n = t.size
    if n < 3:
        raise ValueError(f"trend needs at least 3 points, got {n}")
    tc = t - t.mean()
    sxx = float(np.dot(tc, tc))
    slope = float(np.dot(tc, y - y.mean()) / sxx)
    resid = y - y.mean() - slope * tc
    r1 = 0.0
    denom = float(np.dot(resid, resid))
    if denom > 0 and n > 3:
        r1 = float(np.dot(resid[:-1], resid[1:]) / denom)
        r1 = min(max(r1, 0.0), 0.95)  # negative correlation would only shrink the error
    n_eff = max(n * (1.0 - r1) / (1.0 + r1), 3.0)
    sigma2 = denom / max(n - 2, 1)
    # Var(b) = sigma^2 / sxx for independent points; scale by n / n_eff for correlated ones.
    stderr = math.sqrt(sigma2 / sxx * n / n_eff) if sxx > 0 else math.inf
    return Trend(float(y.mean()), slope, stderr, n_eff, float(t[-1] - t[0]))


@dataclass
class SteadyMonitor:
    """Collects (time, mean velocity, kinetic energy) checks and judges the flow.

    Parameters are those of ``RunControl``: ``window`` (s), ``tolerance``,
    ``arrest_velocity`` (m/s, already multiplied by sqrt(g d)).
    """

    window: float
    tolerance: float
    arrest_velocity: float
    times: list = field(default_factory=list)
    velocity: list = field(default_factory=list)
    energy: list = field(default_factory=list)

    def add(self, time: float, velocity: float, energy: float) -> None:
        self.times.append(float(time))
        self.velocity.append(float(velocity))
        self.energy.append(float(energy))

    def _window_slice(self) -> slice | None:
        if len(self.times) < 5 or self.times[-1] - self.times[0] < self.window * (1 - 1e-9):
            return None
        t = np.asarray(self.times)
        start = int(np.searchsorted(t, t[-1] - self.window * (1 + 1e-9)))
        return slice(start, None)

    def trends(self) -> dict[str, Trend] | None:
        sl = self._window_slice()
        if sl is None:
            return None
        t = np.asarray(self.times)[sl]
        return {"velocity": trend(t, np.asarray(self.velocity)[sl]),
                "kinetic_energy": trend(t, np.asarray(self.energy)[sl])}

    def state(self) -> str:
        """FLOWING until a full window exists; then ARRESTED, STEADY, ACCELERATING or FLOWING."""
        sl = self._window_slice()
        if sl is None:
            return FLOWING
        v = np.asarray(self.velocity)[sl]
        if np.max(np.abs(v)) < self.arrest_velocity:
            return ARRESTED
        tr = self.trends()
        if all(x.drift_upper < self.tolerance for x in tr.values()):
            return STEADY
        if tr["velocity"].drift_lower > self.tolerance:
            return ACCELERATING
        return FLOWING
