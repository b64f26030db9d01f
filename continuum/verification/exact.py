"""Exact solution of the shallow-water Riemann problem on a flat bed, dry states included.

Used to verify the finite volume core. The star depth solves
f_L(h) + f_R(h) + u_R - u_L = 0 by safeguarded Newton iteration to a relative
tolerance of 1e-14; each f_K is the shock (Rankine-Hugoniot) branch for
h > h_K and the rarefaction (Riemann invariant) branch otherwise. When a side
is dry, or when the two rarefactions cannot meet (2 (c_L + c_R) <= u_R - u_L),
the solution has dry-front waves moving at u -/+ 2c instead of a star state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TOLERANCE = 1e-14


def _f_and_slope(h: float, hk: float, ck: float, g: float) -> tuple[float, float]:
    if h > hk:  # shock
        a = math.sqrt(0.5 * g * (h + hk) / (h * hk))
        f = (h - hk) * a
        dfdh = a - (h - hk) * 0.25 * g / (a * h * h)
        return f, dfdh
    c = math.sqrt(g * h)
    return 2.0 * (c - ck), g / c


@dataclass(frozen=True)
class ExactRiemann:
    """Exact solution for left (h_l, u_l), right (h_r, u_r), discontinuity at x0."""

    h_l: float
    u_l: float
    h_r: float
    u_r: float
    g: float = 9.81
    x0: float = 0.0

    def __post_init__(self):
        if self.h_l < 0 or self.h_r < 0:
            raise ValueError(f"exact Riemann: depths must be >= 0, got h_l = {self.h_l}, h_r = {self.h_r}")
        if self.h_l == 0 and self.h_r == 0:
            raise ValueError("exact Riemann: both sides dry; nothing moves")

    @property
    def dry_middle(self) -> bool:
        cl, cr = math.sqrt(self.g * self.h_l), math.sqrt(self.g * self.h_r)
        return self.h_l > 0 and self.h_r > 0 and 2.0 * (cl + cr) <= self.u_r - self.u_l

    def star(self) -> tuple[float, float]:
        """(h*, u*) of a wet-wet problem."""
        g, hl, hr, ul, ur = self.g, self.h_l, self.h_r, self.u_l, self.u_r
        if hl == 0 or hr == 0 or self.dry_middle:
            raise ValueError("exact Riemann: no star state (a dry region is present)")
        cl, cr = math.sqrt(g * hl), math.sqrt(g * hr)
        h = max((0.5 * (cl + cr) - 0.25 * (ur - ul)) ** 2 / g, 1e-12 * max(hl, hr))
        for _ in range(200):
            fl, dl = _f_and_slope(h, hl, cl, g)
            fr, dr = _f_and_slope(h, hr, cr, g)
            step = (fl + fr + ur - ul) / (dl + dr)
            h_new = h - step
            if h_new <= 0:
                h_new = 0.5 * h
            if abs(h_new - h) <= TOLERANCE * h_new:
                h = h_new
                break
            h = h_new
        else:  # pragma: no cover - the function is convex and monotone; Newton converges
            raise RuntimeError("exact Riemann: star depth iteration did not converge")
        fl, _ = _f_and_slope(h, hl, cl, g)
        fr, _ = _f_and_slope(h, hr, cr, g)
        return h, 0.5 * (ul + ur) + 0.5 * (fr - fl)

    def sample(self, x: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Depth and velocity at positions x and time t > 0."""
        xi = (np.asarray(x, dtype=np.float64) - self.x0) / t
        h = np.empty_like(xi)
        u = np.empty_like(xi)
        for i, s in enumerate(xi):
            h[i], u[i] = self._at(s)
        return h, u

    def cell_averages(self, edges: np.ndarray, t: float, points: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """Cell averages of h and hu/h over [edges[i], edges[i+1]] by Gauss-Legendre quadrature."""
        nodes, weights = np.polynomial.legendre.leggauss(points)
        a, b = edges[:-1, None], edges[1:, None]
        xs = 0.5 * (a + b) + 0.5 * (b - a) * nodes[None, :]
        h, u = self.sample(xs.ravel(), t)
        h = h.reshape(xs.shape)
        hu = (h * u.reshape(xs.shape))
        h_avg = 0.5 * (h * weights).sum(axis=1)
        hu_avg = 0.5 * (hu * weights).sum(axis=1)
        return h_avg, hu_avg

    # -- pointwise solution ------------------------------------------------
    def _left_fan(self, s: float) -> tuple[float, float]:
        cl = math.sqrt(self.g * self.h_l)
        c = (self.u_l + 2.0 * cl - s) / 3.0
        return c * c / self.g, (self.u_l + 2.0 * cl + 2.0 * s) / 3.0

    def _right_fan(self, s: float) -> tuple[float, float]:
        cr = math.sqrt(self.g * self.h_r)
        c = (-self.u_r + 2.0 * cr + s) / 3.0
        return c * c / self.g, (self.u_r - 2.0 * cr + 2.0 * s) / 3.0

    def _at(self, s: float) -> tuple[float, float]:
        g, hl, hr, ul, ur = self.g, self.h_l, self.h_r, self.u_l, self.u_r
        cl, cr = math.sqrt(g * hl), math.sqrt(g * hr)
        if hr == 0.0:  # dry right: left rarefaction ending at a front u_l + 2 c_l
            if s <= ul - cl:
                return hl, ul
            if s < ul + 2.0 * cl:
                return self._left_fan(s)
            return 0.0, 0.0
        if hl == 0.0:  # dry left
            if s >= ur + cr:
                return hr, ur
            if s > ur - 2.0 * cr:
                return self._right_fan(s)
            return 0.0, 0.0
        if self.dry_middle:
            if s <= ul - cl:
                return hl, ul
            if s < ul + 2.0 * cl:
                return self._left_fan(s)
            if s <= ur - 2.0 * cr:
                return 0.0, 0.0
            if s < ur + cr:
                return self._right_fan(s)
            return hr, ur
        hs, us = self.star()
        cs = math.sqrt(g * hs)
        if s <= us:  # left of the contact: left wave
            if hs > hl:
                speed = ul - cl * math.sqrt(0.5 * (hs + hl) * hs / (hl * hl))
                return (hl, ul) if s < speed else (hs, us)
            if s <= ul - cl:
                return hl, ul
            if s >= us - cs:
                return hs, us
            return self._left_fan(s)
        if hs > hr:
            speed = ur + cr * math.sqrt(0.5 * (hs + hr) * hs / (hr * hr))
            return (hr, ur) if s > speed else (hs, us)
        if s >= ur + cr:
            return hr, ur
        if s <= us + cs:
            return hs, us
        return self._right_fan(s)


@dataclass(frozen=True)
class DryBedStepRiemann:
    """Exact dam break from still water (h_l on b = 0, x < x0) onto a dry bed at b = step (x > x0).

    The bed step is a stationary wave across which the discharge q and the energy
    u^2/2 + g (h + b) are conserved (LeFloch and Thanh 2011; Alcrudo and Benkhaldoun 2001
    for the step over a wet bed). With a dry right side the flow beyond the step is a
    rarefaction into the dry bed, which must start at speed >= 0:
    - step up (step > 0): the left rarefaction leaves a subcritical state 1 at the step's
      foot, which climbs to a critical state 2 (u2 = c2) on top; a fan from 2 then runs
      out to the dry front at 3 c2 (the critical flow is the largest discharge that can
      climb the step, and the only one a fan starting at speed 0 can carry away).
    - step down: the left fan reaches critical flow at the step's top (u1 = c1 = 2 c_l / 3),
      which drops to a supercritical state 2 at the foot; its fan runs to the front u2 + 2 c2.
    - h_l <= step: the water is a lake at rest against the step.
    """

    h_l: float
    step: float
    g: float = 9.81
    x0: float = 0.0

    def __post_init__(self):
        if not self.h_l > 0:
            raise ValueError(f"exact bed step: h_l = {self.h_l} must be > 0")

    @property
    def at_rest(self) -> bool:
        return self.step >= self.h_l

    def states(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """(h1, u1) at the left of the step and (h2, u2) at its right."""
        from scipy.optimize import brentq

        g, hl, dz = self.g, self.h_l, self.step
        cl = math.sqrt(g * hl)
        if self.at_rest:
            return (hl, 0.0), (0.0, 0.0)
        if dz >= 0.0:
            def energy_excess(c1):   # state 1 on the left fan, u1 = 2 (c_l - c1); state 2 critical
                u1 = 2.0 * (cl - c1)
                q = c1 * c1 / g * u1
                h2 = (q * q / g) ** (1.0 / 3.0)
                return 0.5 * u1 * u1 + c1 * c1 - 1.5 * g * h2 - g * dz
            lo, hi = 2.0 * cl / 3.0, cl
            c1 = lo if dz == 0.0 else brentq(energy_excess, lo, hi, xtol=1e-15, rtol=1e-15)
            u1 = 2.0 * (cl - c1)
            h1 = c1 * c1 / g
            q = h1 * u1
            h2 = (q * q / g) ** (1.0 / 3.0)
            return (h1, u1), (h2, q / h2)
        c1 = 2.0 * cl / 3.0
        h1, u1 = c1 * c1 / g, c1
        q = h1 * u1
        energy = 0.5 * u1 * u1 + g * h1 - g * dz   # dz < 0: the foot is lower
        # supercritical root of u^2/2 + g h = energy with u = q / h: h below the critical depth
        h_crit = (q * q / g) ** (1.0 / 3.0)
        h2 = brentq(lambda h: 0.5 * q * q / (h * h) + g * h - energy, 1e-12 * h_crit, h_crit,
                    xtol=1e-15, rtol=1e-15)
        return (h1, u1), (h2, q / h2)

    def sample(self, x: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Depth and velocity at positions x and time t > 0."""
        xi = (np.asarray(x, dtype=np.float64) - self.x0) / t
        g = self.g
        cl = math.sqrt(g * self.h_l)
        h = np.zeros_like(xi)
        u = np.zeros_like(xi)
        left = xi < 0.0
        if self.at_rest:
            h[left] = self.h_l
            return h, u
        (h1, u1), (h2, u2) = self.states()
        c1, c2 = math.sqrt(g * h1), math.sqrt(g * h2)
        # left of the step: still water, the fan u + 2c = 2 c_l between -c_l and u1 - c1, then state 1
        c_fan = (2.0 * cl - xi) / 3.0
        still = left & (xi <= -cl)
        fan = left & (xi > -cl) & (xi < u1 - c1)
        one = left & (xi >= u1 - c1)
        h[still] = self.h_l
        h[fan] = c_fan[fan] ** 2 / g
        u[fan] = xi[fan] + c_fan[fan]
        h[one], u[one] = h1, u1
        # right of the step: state 2 up to its fan's tail u2 - c2, the fan u + 2c = u2 + 2 c2, dry ahead
        r_inv = u2 + 2.0 * c2
        c_fan = (r_inv - xi) / 3.0
        two = ~left & (xi <= u2 - c2)
        fan = ~left & (xi > u2 - c2) & (xi < r_inv)
        h[two], u[two] = h2, u2
        h[fan] = c_fan[fan] ** 2 / g
        u[fan] = xi[fan] + c_fan[fan]
        return h, u
