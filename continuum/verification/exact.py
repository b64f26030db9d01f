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
