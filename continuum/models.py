"""Registry of the continuum models the finite volume core can solve.

A model is described here in Python (names of its variables, its parameters,
primitive <-> conserved maps on whole arrays, which components are conserved
exactly) and computed in numba kernels dispatched by ``model_table``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from continuum import model_table as mt
from continuum.errors import CaseError


@dataclass(frozen=True)
class ModelSpec:
    name: str
    model_id: int
    conserved: tuple[str, ...]          # names of the components of Q
    primitive: tuple[str, ...]          # names a case declares states with
    momentum_index: int                 # component negated by a reflective wall
    budget_components: tuple[int, ...]  # components with a pure flux: conserved to round-off
    defaults: Mapping[str, float]       # model parameters and their defaults
    to_conserved: Callable[[Mapping[str, np.ndarray], np.ndarray], np.ndarray]
    to_primitive: Callable[[np.ndarray, np.ndarray], dict]
    param_vector: Callable[[Mapping[str, float]], np.ndarray]
    check_primitive: Callable[[Mapping[str, np.ndarray]], None]

    @property
    def n_vars(self) -> int:
        return len(self.conserved)


# --- shallow water ---------------------------------------------------------

def _sw_params(values: Mapping[str, float]) -> np.ndarray:
    return np.array([values["g"], values["h_dry"]], dtype=np.float64)


def _sw_to_conserved(prim: Mapping[str, np.ndarray], p: np.ndarray) -> np.ndarray:
    h = np.asarray(prim["h"], dtype=np.float64)
    q = np.empty(h.shape + (3,))
    q[..., 0] = h
    q[..., 1] = h * np.asarray(prim["u"], dtype=np.float64)
    q[..., 2] = prim["b"]
    return q


def _sw_to_primitive(q: np.ndarray, p: np.ndarray) -> dict:
    h = q[..., 0].astype(np.float64)
    h_dry = p[1]
    hu = q[..., 1].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u = np.where(h >= h_dry, hu / np.where(h > 0, h, 1.0), 2 * h * hu / (h * h + h_dry * h_dry))
    u = np.where(h > 0, u, 0.0)
    b = q[..., 2].astype(np.float64)
    return {"h": h, "u": u, "b": b, "eta": h + b}


def _sw_check(prim: Mapping[str, np.ndarray]) -> None:
    h = np.asarray(prim["h"])
    if np.any(h < 0):
        raise CaseError(f"initial: depth h = {float(h.min())!r} is negative; allowed: h >= 0")


SHALLOW_WATER = ModelSpec(
    name="shallow_water",
    model_id=mt.SHALLOW_WATER,
    conserved=("h", "hu", "b"),
    primitive=("h", "u", "b"),
    momentum_index=1,
    budget_components=(0,),
    defaults={"g": 9.81, "h_dry": 1e-10},
    to_conserved=_sw_to_conserved,
    to_primitive=_sw_to_primitive,
    param_vector=_sw_params,
    check_primitive=_sw_check,
)

MODELS: dict[str, ModelSpec] = {SHALLOW_WATER.name: SHALLOW_WATER}


def get_model(name: str) -> ModelSpec:
    try:
        return MODELS[name]
    except KeyError:
        raise CaseError(
            f"model = {name!r} is not a valid option; choose one of {', '.join(sorted(MODELS))}"
        ) from None
