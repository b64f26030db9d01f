# numba's cache keyed by the kernels' sources, before any kernel module compiles or loads
# (granflow_io/kernel_cache.py says why)
from granflow_io.kernel_cache import configure as _configure_kernel_cache

_configure_kernel_cache()
