"""Erosion and deposition at the static/flowing interface of the granular model (numba kernels).

The static-bed surface z_s(x, t) >= z_rigid(x) is the floor of the flowing layer: it sits in
the cell's geometry slot (P_GEOMETRY, where the rigid base sits without the law), so the depth
recovery caps the flowing depth at eta - z_s and the Riemann solvers treat a step of z_s
between two cells as they treat a rigid-base step (``granular_geometry.geometry_states``). Erosion does not
touch the state Q: the bed is already counted in Q = (C h + C* z_b, h + z_b, alpha C h U), so
moving the interface conserves the solids (Q1), the mixture (Q2) and the momentum (Q3)
exactly; the grains it mobilises start at rest (momentum shared with more solids: U drops). The
deposition rate is the one exception: grains it buries leave the flow with their momentum.

Law (docs/granular-model.md, "Erosion and deposition"), per cell and step, after the friction:

- **erosion** under a moving layer: the surface slope along the motion,
  s = sign(U) (g_x/g - d eta/dx) (centred over the cell's neighbours at the start of the step,
  plus an inclined plane's), is weighed against the static friction of the bed,
  mu_s = sin(phi_start), both as gravity along the surface, S(s) = s / sqrt(1 + s^2)
  (``along_surface``; the threshold stays the model's slope at rest, s = mu_s):

      dz_s/dt = -v_e max(S(s) - S(mu_s), 0)

  (v_e = ``erosion_speed`` [m/s]), explicit, clipped at the rigid base;
- **deposition rate** under a moving layer whose drive is below its dynamic friction
  mu = sin(phi) (it decelerates):

      dz_s/dt = v_d max(S(mu) - S(s), 0)

  (v_d = ``deposition_speed`` [m/s], 0: off); the grains it buries stop, so the layer above
  keeps its velocity and Q3 drops by the buried share (momentum passed to the bed);
- **deposition** by the closure: where the closure's flowing layer is shallower than the column
  above z_s (z_b > z_s), the material below it is static: z_s rises to z_b; a cell at rest (its
  momentum friction brought to zero, or never moving) re-forms the static bed under its
  resting layer, z_s = eta - h_r; z_s never lies above eta - h_r;
- **a stable static bed**: z_s never lies more than dx tan(pi/4 + phi'/2) above either
  neighbour's bed, tan(phi') = sin(phi_start) (``P_FAILURE_SLOPE``: Rankine's active failure
  plane, along which a Coulomb face fails as one wedge); the grains above fail and join the
  layer at once. Faces between that plane and the surface's angle at rest fail under a moving
  layer, at the erosion law's rate.
"""
from __future__ import annotations

import numba as nb

from continuum.models.geometry import P_GEOMETRY, P_WIDTH, with_geometry
from continuum.models.granular import (
    P_DEPOSITION_SPEED,
    P_EROSION_SPEED,
    P_FAILURE_SLOPE,
    P_G,
    P_GX,
    P_HREST,
    P_SINPHI,
    P_SINPHI_S,
    _recover,
    alpha_of_c,
)


@nb.njit(cache=True, error_model="numpy")
def along_surface(slope):
    """sin(theta) of a surface of slope tan(theta) = ``slope``: gravity along it per unit weight.
    The shallow model's drive, the slope itself, is its small-slope form and grows without bound
    at a face; bounded by 1, the erosion rate stays finite where the surface jumps, so the
    eroded depth converges with the grid instead of growing like 1/dx at a discontinuity."""
    return slope / (1.0 + slope * slope) ** 0.5


@nb.njit(cache=True, error_model="numpy")
def bed_update(q_new, q_minus, q_plus, p, dt, dx, floor, z_minus, z_plus):
    """(z_s, Q3) after one step: q_new the cell after the friction and arrest, q_minus / q_plus
    its neighbours at the start of the step (their surfaces give the slope) and z_minus / z_plus
    their static beds; p carries the cell's current z_s; floor = z_rigid. Q3 changes only where
    the deposition rate buries part of the flowing layer: the buried grains stop, so the layer
    keeps its velocity, not its momentum."""
    z = p[P_GEOMETRY]
    top = q_new[1] - p[P_HREST]          # the static bed lies below the resting layer
    # a static face steeper than Rankine's active plane (pi/4 + phi'/2, the wedge a vertical
    # Coulomb cut slides off) fails at once: the grains above that plane from either neighbour's
    # bed join the layer. Gentler faces that are still steeper than the surface holds at rest
    # fail grain layer by grain layer, under the moving layer, at the erosion law's rate (statics
    # does not fix their failure depth; the model's choice, docs/granular-model.md). Without the
    # bound one cell's bed could sink below its neighbours' (a pit with vertical walls, which the
    # centred drive cannot see) and run away; bounded by the surface's own angle at rest instead,
    # the whole wedge above that gentle plane moved at once and overshot: the deposit lay below
    # the stop angle.
    stable = min(z_minus, z_plus) + dx * p[P_FAILURE_SLOPE]
    if q_new[2] == 0.0:
        return max(floor, min(top, stable)), 0.0   # at rest: the static bed re-forms under the resting layer
    h, w, regime = _recover(q_new, p)
    z_b = q_new[1] - h
    z_new = z
    s = 1.0 if q_new[2] > 0.0 else -1.0
    drive = s * (p[P_GX] / p[P_G] - (q_plus[1] - q_minus[1]) / (2.0 * dx))
    excess = along_surface(drive) - along_surface(p[P_SINPHI_S])
    deficit = along_surface(p[P_SINPHI]) - along_surface(drive)
    if excess > 0.0:
        z_new = z - dt * p[P_EROSION_SPEED] * excess
    elif deficit > 0.0:
        z_new = z + dt * p[P_DEPOSITION_SPEED] * deficit
    if z_b > z:
        z_new = max(z_new, z_b)          # the closure's layer does not reach z_s: deposition
    z_new = max(floor, min(z_new, top, stable))
    if z_new <= z_b or z_new <= z or not w > 0.0:
        # (a layer without solids, W = 0, has nothing to bury: the second-order half step's
        # predicted layer can be one, where the new state's would have arrested)
        return z_new, q_new[2]
    # the rate buried the lowest part of the flowing layer: its grains stop on the bed and take
    # their momentum with them (the layer above keeps U; the momentum goes to the bed, a sink
    # like the friction's, so it never reverses the flow)
    p_new = with_geometry(p, p[P_WIDTH], z_new)
    h_new, w_new, regime_new = _recover(q_new, p_new)
    keep = alpha_of_c(w_new / h_new, p_new) * w_new / (alpha_of_c(w / h, p) * w)
    return z_new, q_new[2] * min(max(keep, 0.0), 1.0)


@nb.njit(cache=True, error_model="numpy")
def half_step_bed(q0, q_half, q_minus, q_plus, p, dt, dx, floor, z_minus, z_plus):
    """The static bed at t + dt/2 for the second-order source step of a cell that moves (q0 its
    state at the start of the step, q_half its predicted state at t + dt/2): ``bed_update`` over
    dt/2 with q_half's layer and the start's drive, a first-order estimate, which is what the
    explicit midpoint rule needs. The friction and gravity of the step act on the layer above
    that bed: with the bed of the step's start, the flowing layer's weight lags the erosion by
    half a step, and the scheme is first order in time wherever the bed erodes (the layer failing
    on an erodible plane: order 1.1 at second order). Cells at rest keep their bed (their static
    test does not weigh it)."""
    if q0[2] == 0.0 or q_half[2] == 0.0:
        return p[P_GEOMETRY]
    z, q3 = bed_update(q_half, q_minus, q_plus, p, 0.5 * dt, dx, floor, z_minus, z_plus)
    return z


@nb.njit(cache=True, error_model="numpy")
def initial_bed(q, p, geometry, out):
    """Initial z_s of each row of q (geometry rows: width, rigid base): the bed of the initial
    state (for material at rest eta - h_r: the flowing depth then grows only by erosion)."""
    for i in range(q.shape[0]):
        pi = with_geometry(p, geometry[i, 0], geometry[i, 1])
        qi = (q[i, 0], q[i, 1], q[i, 2])
        h, w, regime = _recover(qi, pi)
        out[i] = max(geometry[i, 1], qi[1] - h)
