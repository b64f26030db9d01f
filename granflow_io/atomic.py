"""Write a file under a temporary name beside it, then rename it onto the real name.

A reader (or a job that checks "does the output exist?") must never find a
half-written file under the real name after a crash, a kill or a full disk.
``os.replace`` within one directory is atomic on POSIX and Windows, so the real
name holds either the old complete file or the new complete one.

>>> with atomic_path(out / "fields.h5") as tmp:
...     with h5py.File(tmp, "w") as f: ...
>>> write_text(out / "run.json", text)
>>> write_csv(df, out / "results.csv", index=False)
>>> save_figure(fig, out / "map.png", dpi=110)
"""
from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def temporary_path(path, *, suffix_last: bool = False) -> Path:
    """The temporary name used for ``path``: ``NAME.tmp`` in the same directory.

    Same directory, so the final ``os.replace`` is a rename on one file system
    (atomic), never a copy. ``suffix_last=True`` gives ``STEM.tmp.SUFFIX``
    instead, for writers that infer the format from the suffix (matplotlib).
    """
    path = Path(path)
    if suffix_last:
        return path.with_name(path.stem + ".tmp" + path.suffix)
    return path.with_name(path.name + ".tmp")


@contextmanager
def atomic_path(path, *, suffix_last: bool = False) -> Iterator[Path]:
    """Yield the temporary path to write; on success rename it onto ``path``.

    On any exception (including KeyboardInterrupt) the temporary file is
    deleted and the exception re-raised, so neither a half-written file under
    the real name nor a stale temporary one is left behind; an existing file at
    ``path`` is untouched.
    """
    path = Path(path)
    tmp = temporary_path(path, suffix_last=suffix_last)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; returns ``path`` as a Path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def write_csv(df, path, **to_csv_kw) -> Path:
    """``df.to_csv(path, **to_csv_kw)`` atomically (pandas writes CSV whatever the suffix)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        df.to_csv(tmp, **to_csv_kw)
    return path


def save_figure(fig, path, **savefig_kw) -> Path:
    """``fig.savefig(path, **savefig_kw)`` atomically; the figure is not closed.

    The temporary name keeps the real suffix last (``map.tmp.png``) because
    matplotlib picks the format from it.
    """
    path = Path(path)
    with atomic_path(path, suffix_last=True) as tmp:
        fig.savefig(tmp, **savefig_kw)
    return path
