"""Contact model: formulas against independent checks, and real LAMMPS impacts.

The impacts use the exact contact words granflow generates (ContactCoefficients),
so the test covers the generated model, not a hand-written copy.
"""

import pytest

from dem.simulation import contact
from dem.simulation.scene import Particles, Walls

lammps_session = pytest.importorskip("dem.simulation.lammps_session")


def test_effective_moduli_of_identical_bodies():
    e, nu = 5e6, 0.35
    assert contact.effective_modulus(e, nu, e, nu) == pytest.approx(e / (2 * (1 - nu ** 2)))
    assert contact.effective_shear_modulus(e, nu, e, nu) == pytest.approx(e / (4 * (2 - nu) * (1 + nu)))


def test_wall_equivalent_reproduces_true_moduli_under_lammps_mixing():
    p = Particles(youngs_modulus=5e6, poisson_ratio=0.35)
    w = Walls(youngs_modulus=3e9, poisson_ratio=0.4)
    eq = contact.wall_equivalent(p, w)
    # LAMMPS mixes a wall as if it were the same material (gran_sub_mod.cpp, *_wall).
    e_lammps = eq.youngs_modulus / (2 * (1 - eq.poisson_ratio ** 2))
    g_lammps = eq.youngs_modulus / (4 * (2 - eq.poisson_ratio) * (1 + eq.poisson_ratio))
    assert e_lammps == pytest.approx(contact.effective_modulus(5e6, 0.35, 3e9, 0.4), rel=1e-12)
    assert g_lammps == pytest.approx(contact.effective_shear_modulus(5e6, 0.35, 3e9, 0.4), rel=1e-12)


def test_wall_equivalent_of_same_material_is_identity():
    p, w = Particles(), Walls(youngs_modulus=5e6, poisson_ratio=0.35)
    eq = contact.wall_equivalent(p, w)
    assert eq.youngs_modulus == pytest.approx(5e6)
    assert eq.poisson_ratio == pytest.approx(0.35)


def test_contact_time_scaling():
    p = Particles()
    t1, t2 = contact.hertz_contact_time(p, 1.0), contact.hertz_contact_time(p, 32.0)
    assert t1 / t2 == pytest.approx(2.0)  # t_c ~ v^(-1/5)


def _impact(setup: str, probe: str, steps: int) -> float:
    lmp = lammps_session.open_lammps(None)
    try:
        lmp.commands_string(setup)
        lmp.command(f"run {steps}")
        return lmp.extract_variable(probe)
    finally:
        lmp.close()


COMMON = """
units si
atom_style sphere
atom_modify map array
comm_modify vel yes
boundary f f f
region box block -0.01 0.01 -0.01 0.01 0 0.02 units box
create_box 1 box
"""


@pytest.mark.parametrize("e", [0.5, 0.87, 0.95])
def test_binary_collision_returns_requested_restitution(e):
    p = Particles(restitution=e, diameter_spread=0.0)
    d, v = p.diameter, 0.5
    dt = 0.02 * contact.hertz_contact_time(p, 2 * v)
    steps = int(3 * contact.hertz_contact_time(p, 2 * v) / dt) + int(0.6 * d / v / dt)
    setup = COMMON + f"""
create_atoms 1 single {-0.6 * d} 0 0.01 units box
create_atoms 1 single {0.6 * d} 0 0.01 units box
set type 1 diameter {d}
set type 1 density {p.density}
set atom 1 vx {v}
set atom 2 vx {-v}
pair_style granular
pair_coeff * * {contact.particle_coefficients(p).lammps_args()}
fix move all nve/sphere
timestep {dt}
variable ratio equal (vx[2]-vx[1])/{2 * v}
"""
    assert _impact(setup, "ratio", steps) == pytest.approx(e, rel=0.02)


@pytest.mark.parametrize("e_wall", [0.6, 0.92])
def test_wall_impact_returns_requested_restitution(e_wall):
    p = Particles(diameter_spread=0.0)
    w = Walls(restitution=e_wall, youngs_modulus=2e7, poisson_ratio=0.3)
    d, v = p.diameter, 0.5
    t_c = contact.hertz_contact_time(p, v, wall=w)
    dt = 0.02 * t_c
    steps = int(3 * t_c / dt) + int(0.2 * d / v / dt)
    setup = COMMON + f"""
create_atoms 1 single 0 0 {0.6 * d} units box
set type 1 diameter {d}
set type 1 density {p.density}
set atom 1 vz {-v}
pair_style granular
pair_coeff * * {contact.particle_coefficients(p).lammps_args()}
fix move all nve/sphere
fix base all wall/gran granular {contact.wall_equivalent(p, w).lammps_args()} zplane 0.0 NULL
timestep {dt}
variable ratio equal vz[1]/{v}
"""
    assert _impact(setup, "ratio", steps) == pytest.approx(e_wall, rel=0.02)


def test_wall_contact_stress_of_a_grain_resting_on_the_base():
    from dem.simulation.contact_stress import wall_part
    import numpy as np
    r, weight = 0.5e-3, 2e-6
    x = np.array([[1e-3, 2e-3, r]])
    contacts = np.array([[1.0, 0.0, 0.0, weight, 1e-3, 2e-3, 0.0, r]])
    s = wall_part(contacts, x, width=5e-3, length=5e-3)
    # Branch (0, 0, -r), force (0, 0, +W): S_zz = -r W (compressive), nothing else.
    assert np.allclose(s, [[0, 0, -r * weight, 0, 0, 0]])
    contacts[0, 0] = 0.0
    assert np.all(wall_part(contacts, x, 5e-3, 5e-3) == 0)
