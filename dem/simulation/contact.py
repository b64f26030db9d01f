"""Hertz-Mindlin contact coefficients from material parameters, contact time and safe timestep.

The model (model-notes, "DEM contact model") is LAMMPS ``pair_style granular``
with ``hertz/material E e nu``, ``damping coeff_restitution`` and
``tangential mindlin NULL 1.0 mu``: a Hertz spring with a dashpot tuned to the
restitution coefficient and a Coulomb-limited Mindlin tangential spring whose
stiffness follows from E and nu.

Particle-wall contacts need care: LAMMPS's wall fixes take one (E, nu) pair and
mix it as if the wall were made of that same material,
E* = E / (2 (1 - nu^2)) and G* = E / (4 (2 - nu)(1 + nu)). To model a wall of
another material we solve for the (E, nu) pair that gives LAMMPS the true
effective moduli of the two materials (``wall_equivalent``).

Effective moduli (the thesis prints nu^2 inside the G* terms: a typo):

    1/E* = (1 - nu_i^2)/E_i + (1 - nu_j^2)/E_j
    1/G* = 2 (2 - nu_i)(1 + nu_i)/E_i + 2 (2 - nu_j)(1 + nu_j)/E_j
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# t_c = HERTZ_TIME_FACTOR (m*^2 / (R* E*^2 v))^(1/5): the duration of an elastic
# Hertz impact at relative speed v (Johnson, Contact Mechanics, 11.2).
HERTZ_TIME_FACTOR = 2.868


def effective_modulus(e1: float, nu1: float, e2: float, nu2: float) -> float:
    """E* (Pa) of two elastic bodies."""
    return 1.0 / ((1.0 - nu1 ** 2) / e1 + (1.0 - nu2 ** 2) / e2)


def effective_shear_modulus(e1: float, nu1: float, e2: float, nu2: float) -> float:
    """G* (Pa) of two elastic bodies, as the Mindlin tangential stiffness uses it."""
    return 1.0 / (2.0 * (2.0 - nu1) * (1.0 + nu1) / e1 + 2.0 * (2.0 - nu2) * (1.0 + nu2) / e2)


@dataclass(frozen=True)
class ContactCoefficients:
    """Arguments of one LAMMPS granular contact model (pair_coeff or wall fix)."""

    youngs_modulus: float
    restitution: float
    poisson_ratio: float
    friction: float

    def lammps_args(self) -> str:
        """The model words shared by ``pair_coeff`` and ``fix wall/gran granular``."""
        return (f"hertz/material {self.youngs_modulus:.10g} {self.restitution:.10g} "
                f"{self.poisson_ratio:.10g} damping coeff_restitution "
                f"tangential mindlin NULL 1.0 {self.friction:.10g}")


def particle_coefficients(particles) -> ContactCoefficients:
    """Grain-grain (and grain-frozen grain) contact: both bodies of the grain material."""
    return ContactCoefficients(particles.youngs_modulus, particles.restitution,
                               particles.poisson_ratio, particles.friction)


def wall_equivalent(particles, walls) -> ContactCoefficients:
    """The (E, nu) LAMMPS needs so that its same-material wall mixing reproduces the
    true E* and G* of grain against wall.

    LAMMPS gives E*_L = E / (2(1 - nu^2)) and G*_L = E / (4(2 - nu)(1 + nu)), so
    G*_L / E*_L = (1 - nu) / (2 (2 - nu)) =: r, hence nu = (1 - 4r) / (1 - 2r) and
    E = 2 (1 - nu^2) E*.
    """
    e_star = effective_modulus(particles.youngs_modulus, particles.poisson_ratio,
                               walls.youngs_modulus, walls.poisson_ratio)
    g_star = effective_shear_modulus(particles.youngs_modulus, particles.poisson_ratio,
                                     walls.youngs_modulus, walls.poisson_ratio)
    ratio = g_star / e_star
    nu = (1.0 - 4.0 * ratio) / (1.0 - 2.0 * ratio)
    # Real materials keep the ratio in LAMMPS's admissible range; clamp for the extremes.
    nu = min(max(nu, -0.99), 0.499)
    return ContactCoefficients(2.0 * (1.0 - nu ** 2) * e_star, walls.restitution, nu,
                               walls.friction)


def hertz_contact_time(particles, impact_speed: float, *, wall=None) -> float:
    """Duration (s) of a Hertz impact of two grains of mean size (or grain on wall) at
    ``impact_speed`` (m/s). Smallest grains collide fastest, so the minimum diameter is used."""
    d = particles.min_diameter
    radius = 0.5 * d
    mass = particles.density * math.pi / 6.0 * d ** 3
    if wall is None:
        e_star = effective_modulus(particles.youngs_modulus, particles.poisson_ratio,
                                   particles.youngs_modulus, particles.poisson_ratio)
        m_eff, r_eff = 0.5 * mass, 0.5 * radius
    else:
        e_star = effective_modulus(particles.youngs_modulus, particles.poisson_ratio,
                                   wall.youngs_modulus, wall.poisson_ratio)
        m_eff, r_eff = mass, radius
    speed = max(impact_speed, 1e-6)
    return HERTZ_TIME_FACTOR * (m_eff ** 2 / (r_eff * e_star ** 2 * speed)) ** 0.2


def hertz_overlap(particles, force: float) -> float:
    """Overlap (m) of two mean grains pressed together by ``force`` (N): F = 4/3 E* sqrt(R*) delta^1.5."""
    e_star = effective_modulus(particles.youngs_modulus, particles.poisson_ratio,
                               particles.youngs_modulus, particles.poisson_ratio)
    r_eff = 0.25 * particles.diameter
    return (3.0 * force / (4.0 * e_star * math.sqrt(r_eff))) ** (2.0 / 3.0)


def timestep(scene) -> float:
    """The run's timestep (s): the given one, else a fraction of the shortest contact time
    (grain-grain or grain-wall) at the scene's largest expected impact speed."""
    if scene.run.timestep > 0:
        return scene.run.timestep
    t_pair = hertz_contact_time(scene.particles, scene.impact_speed)
    t_wall = hertz_contact_time(scene.particles, scene.impact_speed, wall=scene.walls)
    return scene.run.timestep_fraction * min(t_pair, t_wall)


def static_overlap(scene, packing: float = 0.6) -> float:
    """Estimated overlap / d at the bottom of the settled pile under its own weight.

    The weight above one grain's footprint d^2 is carried by about one contact.
    """
    p = scene.particles
    depth = (scene.channel.fill_height + scene.channel.bed_thickness * (scene.channel.base == "bed"))
    pressure = packing * p.density * 9.81 * depth * p.diameter
    return hertz_overlap(p, pressure * p.diameter ** 2) / p.diameter
