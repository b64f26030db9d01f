"""numba's cache folder is keyed by the kernels' sources (granflow_io/kernel_cache.py): an edit of
any kernel module, even one whose callers' files did not change, gets a fresh cache."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from granflow_io import kernel_cache

ROOT = Path(__file__).resolve().parents[1]


def test_the_key_changes_with_any_kernel_source_and_only_with_them(tmp_path):
    for pkg in ("continuum", "dem"):
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    key = kernel_cache.source_key(tmp_path)
    assert key == kernel_cache.source_key(ROOT)            # the same sources, another folder
    erosion = tmp_path / "continuum" / "models" / "granular_erosion.py"
    erosion.write_text(erosion.read_text() + "\n# an edit of a module the step inlines\n")
    edited = kernel_cache.source_key(tmp_path)
    assert edited != key
    (tmp_path / "notes.md").write_text("not a kernel")
    assert kernel_cache.source_key(tmp_path) == edited


def run_python(code: str, env: dict) -> str:
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_numba_uses_the_keyed_folder_unless_the_user_names_one(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    code = "import continuum, numba.core.config as c, os; print(c.CACHE_DIR); print(os.environ['NUMBA_CACHE_DIR'])"
    folder, inherited = run_python(code, env).splitlines()
    assert folder == inherited == str(tmp_path / "xdg" / "granflow" / "numba" / kernel_cache.source_key())
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    assert run_python(code, env).splitlines() == [str(tmp_path / "mine")] * 2


def test_older_keyed_folders_are_pruned(tmp_path, monkeypatch):
    base = tmp_path / "xdg" / "granflow" / "numba"
    for i in range(6):
        (base / f"old{i}").mkdir(parents=True)
        os.utime(base / f"old{i}", (1e9 + i, 1e9 + i))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr("numba.core.config.CACHE_DIR", "", raising=False)
    used = Path(kernel_cache.configure())
    assert sorted(p.name for p in base.iterdir()) == sorted([used.name, "old5", "old4", "old3"])
