"""Per-grain contact stress x volume from LAMMPS's pair part and the wall fixes' contacts.

Units Pa m^3, components xx yy zz xy xz yz, negative in compression (the sign of
``compute stress/atom``), no kinetic part. The grain-grain part is LAMMPS's
``compute stress/atom NULL pair``: each contact's r_ij (x) f_ij shared half and half.
Walls are not grains, so a wall contact gives its grain the whole branch vector:
(contact point - centre) (x) force, symmetrised. With that, a pile at rest on a flat
base satisfies sum_i S_zz = -sum_i m_i g z_i (tested in tests/dem/simulation/test_run.py).
"""
from __future__ import annotations

import numpy as np


def wall_part(contacts: np.ndarray, x: np.ndarray, width: float, length: float) -> np.ndarray:
    """Stress x volume (N, 6) of one wall fix from its ``contacts`` array (N, 8):
    [touching flag, fx, fy, fz, contact x, y, z, radius]."""
    touching = contacts[:, 0] > 0
    branch = contacts[:, 4:7] - x
    # The contact point lies within one radius of the centre: undo periodic images.
    for axis, size in ((0, width), (1, length)):
        branch[:, axis] -= size * np.round(branch[:, axis] / size)
    b = np.where(touching[:, None], branch, 0.0)
    f = np.where(touching[:, None], contacts[:, 1:4], 0.0)
    out = np.empty((len(x), 6))
    out[:, 0], out[:, 1], out[:, 2] = b[:, 0] * f[:, 0], b[:, 1] * f[:, 1], b[:, 2] * f[:, 2]
    out[:, 3] = 0.5 * (b[:, 0] * f[:, 1] + b[:, 1] * f[:, 0])
    out[:, 4] = 0.5 * (b[:, 0] * f[:, 2] + b[:, 2] * f[:, 0])
    out[:, 5] = 0.5 * (b[:, 1] * f[:, 2] + b[:, 2] * f[:, 1])
    return out


def total(pair: np.ndarray, walls: list[np.ndarray], x: np.ndarray, width: float,
          length: float) -> np.ndarray:
    """Pair part (N, 6) plus every wall fix's part."""
    out = np.array(pair, dtype=float, copy=True)
    for contacts in walls:
        out += wall_part(contacts, x, width, length)
    return out
