"""The quality gate: may a fitted value go into closure.json?

A value passes when the data could determine it: the variable it depends on took
enough distinct values in the runs, its fit kept at least ``MIN_DOF`` degrees of
freedom, its standard error is below ``REL_ERROR_MAX`` of its magnitude, and it lies
in its physical range. A value that fails is written to closure.json as not fitted
(``values[k] = null``) with the first reason that failed it, so a user sees why.
"""
from __future__ import annotations

import math

MIN_DOF = 2              # with 1 dof the t quantile is 12.7: the interval says nothing
REL_ERROR_MAX = 0.5      # a 1-sigma error above half the value is not a measurement of it


def check(name: str, value, stderr, dof, *, distinct: int | None = None, needed: int | None = None,
          variable: str = "", allowed=None, allowed_text: str = "", rel_error_max: float = REL_ERROR_MAX):
    """The reason ``name`` fails the gate, or None when it passes.

    ``distinct``/``needed``: how many distinct values of ``variable`` the runs have and need;
    ``allowed``: a predicate of the value (its physical range, described by ``allowed_text``).
    """
    if distinct is not None and needed is not None and distinct < needed:
        return (f"{name}: the runs have {distinct} distinct value(s) of {variable}; its fit needs at least "
                f"{needed}")
    if value is None or not math.isfinite(value):
        return f"{name}: the fit gave no finite value"
    if dof is None or dof < MIN_DOF:
        return f"{name}: the fit has {dof} degree(s) of freedom; at least {MIN_DOF} are needed for an interval"
    if allowed is not None and not allowed(value):
        return f"{name} = {value:.4g} is outside its physical range {allowed_text}"
    if stderr is None or not math.isfinite(stderr):
        return f"{name} = {value:.4g} has no finite standard error"
    if value == 0 or stderr / abs(value) > rel_error_max:
        rel = math.inf if value == 0 else stderr / abs(value)
        return (f"{name} = {value:.4g} +- {stderr:.2g}: relative error {rel:.0%} above the bound "
                f"{rel_error_max:.0%}")
    return None


def distinct_count(values, rel: float = 1e-6) -> int:
    """Number of distinct values (equal within ``rel`` of the largest magnitude)."""
    vals = sorted(float(v) for v in values)
    if not vals:
        return 0
    tol = rel * max(abs(vals[0]), abs(vals[-1]), 1e-300)
    count, last = 1, vals[0]
    for v in vals[1:]:
        if v - last > tol:
            count, last = count + 1, v
    return count
