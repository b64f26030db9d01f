"""Largest grain-grain and grain-wall overlap of a configuration (the "too soft" check).

Independent of LAMMPS's own bookkeeping: positions and radii in, one number out,
so the check means the same on any number of ranks.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def max_overlap(x: np.ndarray, radius: np.ndarray, free: np.ndarray, scene) -> float:
    """Largest overlap (m) of a free grain with another grain, the base plane or a side wall."""
    if not np.any(free):
        return 0.0
    width, length = scene.width_m, scene.length_m
    # cKDTree wants every coordinate inside [0, boxsize): periodic axes get their length,
    # bounded axes a size far beyond the box.
    big = 1e6 * max(width, length, float(np.max(x[:, 2])) + 1.0)
    pos = x.copy()
    pos[:, 1] %= length
    if scene.walls.side_walls:
        pos[:, 0] = np.clip(pos[:, 0], 0.0, big)
        box_x = big
    else:
        pos[:, 0] %= width
        box_x = width
    pos[:, 2] = np.clip(pos[:, 2], 0.0, big * 0.5)
    tree = cKDTree(pos, boxsize=[box_x, length, big])
    pairs = tree.query_pairs(2.0 * float(np.max(radius)), output_type="ndarray")
    worst = 0.0
    if len(pairs):
        keep = free[pairs[:, 0]] | free[pairs[:, 1]]
        pairs = pairs[keep]
        if len(pairs):
            delta = pos[pairs[:, 0]] - pos[pairs[:, 1]]
            delta[:, 1] -= length * np.round(delta[:, 1] / length)
            if not scene.walls.side_walls:
                delta[:, 0] -= width * np.round(delta[:, 0] / width)
            dist = np.linalg.norm(delta, axis=1)
            worst = float(np.max(radius[pairs[:, 0]] + radius[pairs[:, 1]] - dist))
    r, p = radius[free], x[free]
    worst = max(worst, float(np.max(r - p[:, 2])))
    if scene.walls.side_walls:
        worst = max(worst, float(np.max(r - p[:, 0])), float(np.max(r - (width - p[:, 0]))))
    return max(worst, 0.0)
