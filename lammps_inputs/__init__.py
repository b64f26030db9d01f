"""LAMMPS input fragments (one per concern), read by dem.simulation.inputs."""
