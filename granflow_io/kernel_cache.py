"""numba's on-disk cache, in a folder named after the source of every kernel package.

numba keys a cached kernel by its own source file only. A kernel that calls (and inlines) a
function of another module keeps its old machine code when only that module changes: after an
edit, or a ``git pull``, the granular step ran the previous erosion law's bed update until its
own cache was deleted (found on this project's checkout, 2026-12-21). So unless the user sets
NUMBA_CACHE_DIR, the cache lives in ``~/.cache/granflow/numba/<key>`` (``XDG_CACHE_HOME``
respected), the key a hash of the paths and contents of every ``.py`` file of the kernel
packages: any change of any kernel starts a fresh cache, and a checkout that did not change
reuses its own. The variable is set in the environment too, so MPI ranks and worker
processes use the same folder. The newest few keyed folders are kept; older ones are removed.
"""
from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("continuum", "dem")
KEEP = 4          # keyed cache folders kept (the newest by modification time)


def source_key(root: Path = ROOT, packages=KERNEL_PACKAGES) -> str:
    """A hash of the relative paths and contents of every .py file of ``packages`` under ``root``."""
    digest = hashlib.sha256()
    for pkg in packages:
        for path in sorted((Path(root) / pkg).rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(b"\0")
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_base() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "granflow" / "numba"


def configure() -> str:
    """Point numba's cache at the keyed folder (unless NUMBA_CACHE_DIR is already set); returns
    the folder in use. Call before any kernel module is imported."""
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given:
        return given
    base = cache_base()
    path = base / source_key()
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    try:
        from numba.core import config
        config.CACHE_DIR = str(path)     # numba may already be imported (it reads the variable once)
    except ImportError:
        pass
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.utime(path)                   # the folder's time says when a checkout last used it
    except OSError:
        pass
    _prune(base, keep=path)
    return str(path)


def _prune(base: Path, keep: Path) -> None:
    try:
        folders = sorted((p for p in base.iterdir() if p.is_dir() and p != keep),
                         key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    for old in folders[KEEP - 1:]:
        shutil.rmtree(old, ignore_errors=True)
