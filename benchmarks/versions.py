"""The library versions every benchmark prints with its figures (the kernels' speed depends
on numba's version: docs/continuum-core.md, "numba versions")."""
from __future__ import annotations

import platform


def library_versions() -> dict:
    import numba
    import numpy

    return {"numba": numba.__version__, "numpy": numpy.__version__, "python": platform.python_version()}
