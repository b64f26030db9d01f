"""Where ``granflow dem analyze`` gets its particles: a run folder, ``particles.h5`` (H5MD or the
previous layout), a LAMMPS ``dump custom`` text file (our float64 reader), or any trajectory
MDAnalysis reads (a topology/trajectory pair or a single file), with its units and radii stated."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dem.particles.errors import ParticleDataError
from dem.particles.frames import ParticleFrames
from dem.particles.lammps_dump import read_lammps_dump


@dataclass(frozen=True)
class SourceSpec:
    """How to open the particle data (all optional for our own files)."""

    timestep: float | None = None  # s per step, for dumps without TIME and MDAnalysis readers that know steps
    topology: Path | None = None  # MDAnalysis: topology file (the target is then the trajectory)
    units: str | None = None  # MDAnalysis: "si" or "mdanalysis" (see dem.particles.mdanalysis_input)
    radius: float | None = None  # m, one radius for every particle
    radius_by_type: dict | None = None  # {type: m}
    radius_column: str | None = None  # a per-atom attribute or column, in the file's length unit
    format: str | None = None  # MDAnalysis format name, when the suffix does not tell it
    scene: Path | dict | None = None  # a scene TOML (or its dict) with the channel and material

    @property
    def through_mdanalysis(self) -> bool:
        return self.topology is not None or self.units is not None


def add_arguments(p) -> None:
    g = p.add_argument_group("input (other than a run folder or particles.h5)")
    g.add_argument("--timestep", type=float, help="timestep (s) when a dump has no TIME item; "
                                                  "MDAnalysis input: time = step x timestep")
    g.add_argument("--topology", type=Path, help="MDAnalysis input: topology file; RUN_DIR is then the trajectory")
    g.add_argument("--units", choices=("si", "mdanalysis"),
                   help="MDAnalysis input: 'si' = the file's numbers are m, m/s, s (LAMMPS units si), read "
                        "unconverted; 'mdanalysis' = let MDAnalysis convert to Angstrom, Angstrom/ps, ps, then "
                        "1 A = 1e-10 m, 1 A/ps = 100 m/s, 1 ps = 1e-12 s")
    r = g.add_mutually_exclusive_group()
    r.add_argument("--radius", type=float, help="MDAnalysis input: one particle radius for all, m")
    r.add_argument("--radius-table", nargs="+", metavar="TYPE=R", help="MDAnalysis input: radius per type, m")
    r.add_argument("--radius-column", metavar="NAME",
                   help="MDAnalysis input: per-atom radius attribute or column (e.g. radii), in the file's unit")
    g.add_argument("--format", dest="md_format", help="MDAnalysis input: trajectory format (e.g. LAMMPSDUMP, DCD)")
    g.add_argument("--scene", type=Path, help="scene TOML giving channel and material for files without one")


def spec_from_args(args) -> SourceSpec:
    table = None
    if args.radius_table:
        table = {}
        for item in args.radius_table:
            key, _, value = item.partition("=")
            try:
                table[int(key)] = float(value)
            except ValueError:
                raise ParticleDataError(f"--radius-table: {item!r} is not TYPE=RADIUS (e.g. 1=5e-4)") from None
    return SourceSpec(timestep=args.timestep, topology=args.topology, units=args.units, radius=args.radius,
                      radius_by_type=table, radius_column=args.radius_column, format=args.md_format,
                      scene=args.scene)


def open_source(target, spec: SourceSpec | None = None) -> ParticleFrames:
    """The ParticleFrames behind ``target`` (a folder or a file); a one-line error if unusable."""
    spec = spec or SourceSpec()
    target = Path(target)
    scene = _scene(spec.scene)
    if spec.through_mdanalysis:
        return _mdanalysis(target, spec, scene)
    if target.is_dir():
        h5 = target / "particles.h5"
        if h5.exists() or (target / "particles.h5.tmp").exists():
            return _with_scene(ParticleFrames.open(h5), scene)
        dumps = sorted(target.glob("*.dump")) + sorted(target.glob("dump.*"))
        if dumps:
            return read_lammps_dump(dumps[0], timestep=spec.timestep, scene=scene)
        raise ParticleDataError(f"{target}: no particles.h5 (or *.dump) in this folder")
    if not target.exists():
        raise ParticleDataError(f"{target}: no such run folder or particle file")
    if target.suffix in (".h5", ".hdf5"):
        return _with_scene(ParticleFrames.open(target), scene)
    with open(target, "rb") as fh:
        is_dump = fh.read(5) == b"ITEM:"
    if is_dump:
        return read_lammps_dump(target, timestep=spec.timestep, scene=scene)
    raise ParticleDataError(f"{target}: neither particles.h5 nor a LAMMPS dump custom text file; to read it through "
                            "MDAnalysis give --units si|mdanalysis and --radius, --radius-table or --radius-column")


def _mdanalysis(target: Path, spec: SourceSpec, scene):
    from dem.particles.mdanalysis_input import read_mdanalysis  # MDAnalysis loads only when asked for

    if spec.units is None:
        raise ParticleDataError("--units: required for MDAnalysis input (si or mdanalysis): the SI conversion "
                                "must be stated, not guessed")
    kwargs = {"format": spec.format} if spec.format else {}
    topology, trajectory = (spec.topology, target) if spec.topology is not None else (target, None)
    return read_mdanalysis(topology, trajectory, units=spec.units, radius=spec.radius,
                           radius_by_type=spec.radius_by_type, radius_column=spec.radius_column,
                           timestep=spec.timestep, scene=scene, **kwargs)


def _scene(path):
    if path is None or isinstance(path, dict):
        return path
    from dem.simulation.scene import Scene  # the value that describes the geometry

    return Scene.from_toml(path).to_dict()


def _with_scene(frames: ParticleFrames, scene):
    if scene is not None:
        frames.scene = scene
    return frames
