"""Start the LAMMPS library from the PyPI wheel and turn its failures into clear errors.

The wheel's ``liblammps.so`` links against ``libmpi.so.12`` from the ``mpich``
wheel, which is not on the loader path: it must be loaded with RTLD_GLOBAL
before ``lammps`` is imported (setting LD_LIBRARY_PATH inside a running process
does not help). Only ``dem.simulation.run`` and this module touch LAMMPS.
"""
from __future__ import annotations

import ctypes
import importlib.metadata
import re
import signal
from pathlib import Path


class LammpsError(RuntimeError):
    """LAMMPS stopped with an error; the message is LAMMPS's own, with phase and step."""


# the signals an operator (kill, Ctrl-C, a closed terminal, a batch system's time limit) stops a
# run with: a run they stop is not a failure, it resumes from its restart files
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


class RunStopped(LammpsError):
    """The ranks of a multi-rank run were stopped by one of STOP_SIGNALS."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(f"the ranks were stopped by signal {signal.Signals(signum).name}")


_MPI_LOADED = False


def mpich_file(suffix: str) -> Path:
    """A file installed by the mpich wheel whose path ends with ``suffix``."""
    for f in importlib.metadata.files("mpich") or ():
        if str(f).endswith(suffix):
            return Path(f.locate()).resolve()
    raise RuntimeError(f"the mpich wheel has no file ending in {suffix!r}; reinstall requirements.txt")


def load_mpi() -> None:
    global _MPI_LOADED
    if not _MPI_LOADED:
        ctypes.CDLL(str(mpich_file("libmpi.so.12")), mode=ctypes.RTLD_GLOBAL)
        _MPI_LOADED = True


def open_lammps(log_path: Path | None):
    """A ``lammps.lammps`` instance printing nothing to the screen."""
    load_mpi()
    import lammps  # noqa: PLC0415 -- must follow load_mpi()
    args = ["-screen", "none", "-nocite", "-log", str(log_path) if log_path else "none"]
    return lammps.lammps(cmdargs=args)


def lammps_version(lmp) -> str:
    try:
        wheel = importlib.metadata.version("lammps")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        wheel = "unknown"
    return f"LAMMPS {lmp.version()} (python wheel {wheel})"


def clean_message(exc: BaseException) -> str:
    """LAMMPS's error line without the source-file location."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return re.sub(r"\s*\(src/[^)]*\)\s*$", "", text)
