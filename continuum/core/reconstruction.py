"""Slope limiters for the piecewise-linear (MUSCL) reconstruction."""
from __future__ import annotations

import numba as nb

MINMOD = 0
VAN_LEER = 1
MC = 2

LIMITERS = {"minmod": MINMOD, "vanleer": VAN_LEER, "mc": MC}


@nb.njit(cache=True, error_model="numpy")
def limited_slope(limiter, d_minus, d_plus):
    """Limited cell slope (times dx) from the backward and forward differences."""
    if d_minus * d_plus <= 0.0:
        return 0.0
    if limiter == MINMOD:
        return d_minus if abs(d_minus) < abs(d_plus) else d_plus
    if limiter == VAN_LEER:
        return 2.0 * d_minus * d_plus / (d_minus + d_plus)
    # monotonised central
    c = 0.5 * (d_minus + d_plus)
    m = 2.0 * min(abs(d_minus), abs(d_plus))
    a = min(abs(c), m)
    return a if c > 0.0 else -a
