"""Initial conditions a case can name, per model: ``kind -> f(x, table, params) -> primitive arrays``.

Each function reads its own keys from the case's ``[initial]`` table and
returns primitive fields on the cell centres x.
"""
from __future__ import annotations

import math
from typing import Callable, Mapping

import numpy as np

from continuum.errors import CaseError


def _number(table: Mapping, key: str, default=None) -> float:
    if key not in table:
        if default is None:
            raise CaseError(f"initial.{key} is missing; it is required for kind = {table.get('kind')!r}")
        return float(default)
    value = table[key]
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise CaseError(f"initial.{key} = {value!r} must be a finite number")
    return float(value)


def _state(table: Mapping, side: str, names: tuple[str, ...]) -> dict:
    if side not in table or not isinstance(table[side], Mapping):
        raise CaseError(f"initial.{side} is missing; give a table with {', '.join(names)}")
    state = table[side]
    unknown = set(state) - set(names)
    if unknown:
        raise CaseError(
            f"initial.{side}.{sorted(unknown)[0]} is not a state variable; allowed: {', '.join(names)}"
        )
    return {n: _number(state, n, 0.0 if n != names[0] else None) for n in names}


def sw_riemann(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    names = ("h", "u", "b")
    x0 = _number(table, "x0", 0.0)
    left = _state(table, "left", names)
    right = _state(table, "right", names)
    side = x < x0
    return {n: np.where(side, left[n], right[n]) for n in names}


def leveque_bed(x: np.ndarray) -> np.ndarray:
    """The smooth bump of LeVeque (1998) on [0, 2]: 0.25 (cos(10 pi (x - 1.5)) + 1) on [1.4, 1.6]."""
    return np.where(np.abs(x - 1.5) <= 0.1, 0.25 * (np.cos(10 * np.pi * (x - 1.5)) + 1.0), 0.0)


def sw_leveque(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    eps = _number(table, "epsilon", 0.2)
    eta0 = _number(table, "eta", 1.0)
    b = leveque_bed(x)
    eta = np.where((x >= 1.1) & (x <= 1.2), eta0 + eps, eta0)
    return {"h": eta - b, "u": np.zeros_like(x), "b": b}


def simple_wave_initial(x: np.ndarray, h0: float, amplitude: float, length: float, g: float):
    """A right-going simple wave: u - 2 sqrt(g h) is uniform, so the solution stays
    smooth (and exactly computable by characteristics) until it breaks."""
    h = h0 * (1.0 + amplitude * np.sin(2 * np.pi * x / length))
    u = 2.0 * (np.sqrt(g * h) - np.sqrt(g * h0))
    return h, u


def sw_simple_wave(x: np.ndarray, table: Mapping, params: Mapping) -> dict:
    h0 = _number(table, "h0", 1.0)
    amp = _number(table, "amplitude", 0.1)
    length = _number(table, "length", 1.0)
    h, u = simple_wave_initial(x, h0, amp, length, params["g"])
    return {"h": h, "u": u, "b": np.zeros_like(x)}


INITIAL_KINDS: dict[str, dict[str, Callable]] = {
    "shallow_water": {"riemann": sw_riemann, "leveque": sw_leveque, "simple_wave": sw_simple_wave},
}
