"""The geometry slots of the kernels' parameter tuple, shared by every model.

The last two entries of a model's parameter vector are the cell's own geometry, which the
core writes per cell from the case's tables (``with_geometry``):

- ``P_WIDTH``: the channel width B [m]. States are per unit width; the core weighs the
  interface fluxes by B (``continuum.core.riemann.fluctuations_fluxes``), so a model only
  says, in its ``hydrostatic_states``, which width its Riemann problems see and what thrust
  a width change exerts.
- ``P_GEOMETRY``: one model-defined field (the granular model's rigid base z_rigid [m];
  unused by shallow water, whose bed b is a component of its state).

Geometry travels in the parameter tuple rather than as extra state components so that the
one-state kernels (flux, recovery, eigenvalues, friction) keep their signatures and their
3-tuples in registers; only interfaces see two geometries, and ``hydrostatic_states`` maps
them onto the one its Riemann solver uses (docs/continuum-core.md, "Geometry").
"""
from __future__ import annotations

import numba as nb

N_PARAMS = 24      # length of every model's parameter vector, geometry slots included
P_WIDTH = 22       # channel width B of the cell [m]
P_GEOMETRY = 23    # the model's second geometry field
GEOMETRY_SLOTS = (P_WIDTH, P_GEOMETRY)


@nb.njit(cache=True, error_model="numpy")
def with_geometry(p, width, field):
    """The parameter tuple p with one cell's geometry in its slots. Spelled out element by
    element: LLVM then keeps the tuple in registers (numba's tuple_setitem goes through a stack
    copy of the whole tuple, which cost the shallow-water step a third of its speed)."""
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14],
            p[15], p[16], p[17], p[18], p[19], p[20], p[21], float(width), float(field))
