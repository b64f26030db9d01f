"""The two small types every particle-file module shares (kept apart so the layouts import no reader)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class ParticleDataError(ValueError):
    """Particle data that cannot be used; the message names the file and the problem."""


class Frame(NamedTuple):
    """One sampled frame, arrays in the reader's particle order (sorted by id)."""

    time: float
    step: int
    position: np.ndarray  # (N, 3) float64, m
    velocity: np.ndarray  # (N, 3) float64, m/s
    stress: np.ndarray | None  # (N, 6) float64, Pa m^3, or None
