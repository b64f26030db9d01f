"""Checks a scene must pass before LAMMPS starts (one-line SceneErrors), and warnings.

The Scene validates each field and the cross-field geometry; these checks need
the contact model: a pile too soft to carry its own weight, a scene so stiff
its run would take more steps than ``run.max_steps``.
"""
from __future__ import annotations

from dem.simulation import contact
from dem.simulation.scene import Scene, SceneError

# A restitution this close to 1 barely dissipates: the pile may not settle in settle_time.
NEARLY_ELASTIC = 0.98
# Below this the dashpot is overdamped enough that the coeff_restitution mapping loses accuracy.
VERY_DISSIPATIVE = 0.1


def estimated_steps(scene: Scene) -> int:
    rc = scene.run
    dt = contact.timestep(scene)
    return int((rc.settle_time + rc.tilt_time + rc.start_time + rc.flow_time + rc.sample_time) / dt)


def check(scene: Scene) -> None:
    rc = scene.run
    overlap = contact.static_overlap(scene)
    if overlap > rc.max_overlap:
        raise SceneError(
            f"particles.youngs_modulus = {scene.particles.youngs_modulus:g} Pa is too soft: the settled "
            f"pile would overlap by {overlap:.3f} d at its base (limit run.max_overlap = {rc.max_overlap:g})")
    steps = estimated_steps(scene)
    if steps > rc.max_steps:
        raise SceneError(
            f"particles.youngs_modulus = {scene.particles.youngs_modulus:g} Pa needs a timestep of "
            f"{contact.timestep(scene):.3g} s, {steps:.3g} steps in all (run.max_steps = {rc.max_steps}):"
            " soften the grains (model-notes: E of 1e6-1e7 Pa) or shorten the run")


def warnings(scene: Scene) -> list[str]:
    out = []
    for label, e in (("particles", scene.particles.restitution), ("walls", scene.walls.restitution)):
        if e >= NEARLY_ELASTIC:
            out.append(f"{label}.restitution = {e:g} is nearly elastic: settling may not finish and "
                       "the flow behaves as a granular gas")
        if e < VERY_DISSIPATIVE:
            out.append(f"{label}.restitution = {e:g} is very low: LAMMPS's coeff_restitution damping "
                       "reproduces it only to about 5 %")
    return out
