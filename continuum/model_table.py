"""Compile-time table of the models' kernels.

numba cannot cache a kernel that receives another jitted function as an
argument (the function's type carries its address), so the generic scheme
dispatches on a small integer model id instead. Registering a model means one
branch per function here and an entry in ``continuum.models``; the Riemann
solvers and the time stepping never change.
"""
from __future__ import annotations

import numba as nb

from continuum import shallow_water as sw

SHALLOW_WATER = 0
MAX_VARS = 3  # largest state size among the registered models (scratch buffers)


@nb.njit(cache=True)
def flux(model, q, p, f):
    if model == SHALLOW_WATER:
        sw.flux(q, p, f)


@nb.njit(cache=True)
def ncp(model, q, dq, p, out):
    if model == SHALLOW_WATER:
        sw.ncp(q, dq, p, out)


@nb.njit(cache=True)
def jacobian(model, q, p, a):
    if model == SHALLOW_WATER:
        sw.jacobian(q, p, a)


@nb.njit(cache=True)
def eigenvalues(model, q, p, lam):
    if model == SHALLOW_WATER:
        sw.eigenvalues(q, p, lam)


@nb.njit(cache=True)
def signal_speeds(model, ql, qr, p):
    if model == SHALLOW_WATER:
        return sw.signal_speeds(ql, qr, p)
    return 0.0, 0.0


@nb.njit(cache=True)
def abs_matrix_times(model, q, dq, p, out):
    if model == SHALLOW_WATER:
        sw.abs_matrix_times(q, dq, p, out)


@nb.njit(cache=True)
def intermediate_fields(model, q, p, lam, r, l):
    if model == SHALLOW_WATER:
        return sw.intermediate_fields(q, p, lam, r, l)
    return 0


@nb.njit(cache=True)
def dissipation_jump(model, ql, qr, p, out):
    if model == SHALLOW_WATER:
        sw.dissipation_jump(ql, qr, p, out)


@nb.njit(cache=True)
def to_reconstruction(model, q, p, w):
    if model == SHALLOW_WATER:
        sw.to_reconstruction(q, p, w)


@nb.njit(cache=True)
def from_reconstruction(model, w, p, q):
    if model == SHALLOW_WATER:
        sw.from_reconstruction(w, p, q)


@nb.njit(cache=True)
def admissible(model, q, p):
    if model == SHALLOW_WATER:
        return sw.admissible(q, p)
    return True


@nb.njit(cache=True)
def source_step(model, q, p, dt):
    """Pointwise source update over dt; returns the mixture volume removed (deposition)."""
    if model == SHALLOW_WATER:
        return sw.source_step(q, p, dt)
    return 0.0
