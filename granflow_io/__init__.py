"""Small file-writing helpers shared by dem, continuum and workflows (which stay independent of each other)."""
from granflow_io.atomic import atomic_path, save_figure, temporary_path, write_csv, write_text

__all__ = ["atomic_path", "save_figure", "temporary_path", "write_csv", "write_text"]
