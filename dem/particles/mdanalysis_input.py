"""Trajectories of other codes, read through MDAnalysis, as :class:`ParticleFrames` (SI).

Any topology/trajectory pair or single file MDAnalysis understands (H5MD, a
LAMMPS data file with a DCD, TRR, NetCDF, XYZ, GRO, LAMMPS dumps, ...) can be
analysed, provided its frames carry velocities. Our own readers stay for
``particles.h5`` (float64) and ``dump custom`` text (float64, the TIME item).

Units, said explicitly (``units=``):

- ``"si"``: the numbers in the file are already SI (m, m/s, s), as LAMMPS
  writes them under ``units si``; MDAnalysis is told not to convert them
  (``convert_units=False``) and they are used as read;
- ``"mdanalysis"``: MDAnalysis converts the file's units to its base units
  (Angstrom, Angstrom/ps, ps), which we map to SI exactly:
  1 Angstrom = 1e-10 m, 1 Angstrom/ps = 100 m/s, 1 ps = 1e-12 s.

MDAnalysis holds coordinates in float32 (about 7 significant digits), so
values read this way carry that round-off.

The radius of each particle comes from one of: ``radius`` (one value, m),
``radius_by_type`` ({type: radius in m}), or ``radius_column`` (a per-atom
attribute of the topology, e.g. ``radii``, or an extra per-frame column such
as a LAMMPS dump's ``radius``; in the file's length unit, converted like the
positions).

MDAnalysis 2.10 knows no metre: :func:`register_si_units` teaches its H5MD
reader the unit ``m`` (1 m = 1e10 Angstrom) so our ``particles.h5`` opens with
it; :func:`universe` does that and builds the Universe (types, radii, ids).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from dem.particles.errors import Frame, ParticleDataError
from dem.particles.frames import ParticleFrames

SI_PER_MDANALYSIS = {"length": 1e-10, "velocity": 1e2, "time": 1e-12}  # m/Angstrom, (m/s)/(Angstrom/ps), s/ps
UNIT_CHOICES = ("si", "mdanalysis")


def register_si_units() -> None:
    """Let MDAnalysis's H5MD reader accept (and convert) lengths in metres. Idempotent."""
    from MDAnalysis import units
    from MDAnalysis.coordinates.H5MD import H5MDReader

    H5MDReader._unit_translation["length"].setdefault("m", "m")
    H5MDReader._unit_translation["velocity"].setdefault("m s-1", "m/s")
    if "m" not in units.lengthUnit_factor:
        units.lengthUnit_factor["m"] = SI_PER_MDANALYSIS["length"]  # metres per Angstrom
        units.unit_types["m"] = "length"


def universe(path, **kwargs):
    """An MDAnalysis Universe of our ``particles.h5`` (H5MD): positions, velocities, box through
    MDAnalysis's H5MD reader; atom ids, types (our species) and radii from the file (radii in
    Angstrom like the positions, or in m with ``convert_units=False``)."""
    import h5py
    import MDAnalysis as mda

    from dem.particles import h5md

    register_si_units()
    with h5py.File(path, "r") as f:
        if not h5md.is_h5md(f):
            raise ParticleDataError(f"{path}: not an H5MD particle file")
        g = f[h5md.GROUP]
        ids, types, radius = g["id"][...], g["species"][...], g["radius"][...]
    u = mda.Universe.empty(ids.size, trajectory=False)
    u.add_TopologyAttr("ids", ids)
    u.add_TopologyAttr("types", [str(t) for t in types])
    # Radii in the unit of the positions: Angstrom when MDAnalysis converts (its default), else m.
    converting = kwargs.get("convert_units", True)
    u.add_TopologyAttr("radii", radius / SI_PER_MDANALYSIS["length"] if converting else radius)
    u.load_new(str(path), format="H5MD", **kwargs)
    return u


class _Source:
    """Frames of an MDAnalysis trajectory, converted to SI float64 and sorted by id."""

    def __init__(self, u, order, scale):
        self.u, self.order, self.scale = u, order, scale

    def iter_frames(self, frames, indices):
        traj = self.u.trajectory
        for t in indices:
            ts = traj[t]
            yield Frame(float(frames.times[t]), int(frames.steps[t]),
                        ts.positions[self.order].astype(np.float64) * self.scale["length"],
                        ts.velocities[self.order].astype(np.float64) * self.scale["velocity"], None)


def read_mdanalysis(topology, trajectory=None, *, units: str, radius: float | None = None,
                    radius_by_type: dict | None = None, radius_column: str | None = None,
                    timestep: float | None = None, scene: dict | None = None, **universe_kwargs) -> ParticleFrames:
    """Open ``topology`` (and ``trajectory``) with MDAnalysis as a streaming :class:`ParticleFrames` in SI.

    ``units`` is ``"si"`` or ``"mdanalysis"`` (see the module docstring); exactly one of
    ``radius``, ``radius_by_type``, ``radius_column`` gives the radii. ``timestep`` (s per
    step), when given and the reader knows each frame's step, sets time = step x timestep.
    """
    if units not in UNIT_CHOICES:
        raise ParticleDataError(f"units: {units!r} is not one of {', '.join(UNIT_CHOICES)}")
    given = [k for k, v in (("radius", radius), ("radius_by_type", radius_by_type),
                            ("radius_column", radius_column)) if v is not None]
    if len(given) != 1:
        raise ParticleDataError("radius: give exactly one of a single radius, a per-type table or a column "
                                f"(got {', '.join(given) or 'none'})")
    if radius is not None and not (np.isfinite(radius) and radius > 0):
        raise ParticleDataError(f"radius: {radius!r} m is not finite and > 0")
    path = Path(trajectory if trajectory is not None else topology)
    for p in (topology, trajectory):
        if p is not None and not Path(p).exists():
            raise ParticleDataError(f"{p}: no such trajectory or topology file")
    import MDAnalysis as mda

    args = (str(topology),) + ((str(trajectory),) if trajectory is not None else ())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # MDAnalysis warns about guessed masses and elements
            if trajectory is None and Path(topology).suffix in (".h5", ".h5md", ".hdf5"):
                u = universe(topology, convert_units=(units == "mdanalysis"), **universe_kwargs)
            else:
                u = mda.Universe(*args, convert_units=(units == "mdanalysis"), **universe_kwargs)
    except Exception as exc:  # MDAnalysis raises many types; say which file and why, in one line
        raise ParticleDataError(f"{path}: MDAnalysis cannot open it: {type(exc).__name__}: "
                                f"{str(exc).splitlines()[0] if str(exc) else ''}") from None
    scale = SI_PER_MDANALYSIS if units == "mdanalysis" else {"length": 1.0, "velocity": 1.0, "time": 1.0}
    traj = u.trajectory
    if not traj.ts.has_velocities:
        raise ParticleDataError(f"{path}: the trajectory ({traj.format}) has no velocities; the analysis needs "
                                "them (DCD and XTC store positions only: write H5MD, TRR, NetCDF or a dump with "
                                "vx vy vz)")
    atoms = u.atoms
    ids = np.asarray(atoms.ids, dtype=np.int64) if hasattr(atoms, "ids") else np.arange(1, atoms.n_atoms + 1)
    if np.unique(ids).size != ids.size:
        raise ParticleDataError(f"{path}: duplicate atom ids")
    order = np.argsort(ids, kind="stable")
    types = _int_types(atoms)[order]
    times, steps = [], []
    first = None
    for k, ts in enumerate(traj):
        if first is None:
            first = ts.copy()
        step = ts.data.get("step") if traj.format != "DCD" else None  # DCD's 'step' is a byte offset
        steps.append(int(step) if step is not None else k)
        times.append(float(ts.time) * scale["time"])
    steps_a, times_a = np.asarray(steps, dtype=np.int64), np.asarray(times)
    if timestep is not None:
        times_a = steps_a * float(timestep)
    r = _radii(path, u, first, order, types, radius, radius_by_type, radius_column) * (
        scale["length"] if radius_column else 1.0)
    box = None
    if first.dimensions is not None and np.all(first.dimensions[:3] > 0):
        edges = np.asarray(first.dimensions[:3], dtype=np.float64) * scale["length"]
        box = np.column_stack([np.zeros(3), edges])
    return ParticleFrames(path=path, ids=ids[order], radius=r, types=types, times=times_a, steps=steps_a,
                          scene=dict(scene or {}), has_stress=False,
                          lammps_version=f"unknown ({traj.format} through MDAnalysis)", source="mdanalysis",
                          box=box, dump_index=_Source(u, order, scale))


def _int_types(atoms) -> np.ndarray:
    if not hasattr(atoms, "types"):
        return np.ones(atoms.n_atoms, dtype=np.int32)
    names = np.asarray(atoms.types).astype(str)
    try:
        return names.astype(np.int64).astype(np.int32)
    except ValueError:  # named types (e.g. 'Ar'): numbered 1.. in sorted order
        return (np.searchsorted(np.unique(names), names) + 1).astype(np.int32)


def _radii(path, u, first, order, types, radius, radius_by_type, radius_column) -> np.ndarray:
    n = types.size
    if radius is not None:
        return np.full(n, float(radius))
    if radius_by_type is not None:
        table = {int(k): float(v) for k, v in radius_by_type.items()}
        missing = sorted(set(np.unique(types).tolist()) - set(table))
        if missing:
            raise ParticleDataError(f"radius_by_type: no radius for type(s) {missing} (table has {sorted(table)})")
        bad = {k: v for k, v in table.items() if not (np.isfinite(v) and v > 0)}
        if bad:
            raise ParticleDataError(f"radius_by_type: radii must be finite and > 0, got {bad}")
        return np.array([table[int(t)] for t in types])
    if hasattr(u.atoms, radius_column):
        values = np.asarray(getattr(u.atoms, radius_column), dtype=np.float64)[order]
    elif radius_column in first.data:
        values = np.asarray(first.data[radius_column], dtype=np.float64).reshape(-1)[order]
    else:
        raise ParticleDataError(f"radius_column: {radius_column!r} is neither a topology attribute nor a "
                                f"per-frame column of {path} (frame columns: {sorted(first.data)})")
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ParticleDataError(f"radius_column: {radius_column!r} holds values that are not finite and > 0")
    return values
