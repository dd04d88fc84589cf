"""The pack's compiled CPU loops (numba kernel modules), loaded where they run, and what happens
without numba: each stage that has such loops runs its torch (or open3d) form instead, after one
warning per process.

numba failing to import (missing, or built for another numpy) is the only failure that falls back;
an error in a kernel module itself is a bug and is raised.
"""

from __future__ import annotations

import functools
import importlib
import warnings
from types import ModuleType

NUMBA_MISSING_WARNING = (
    "Tex4D: numba is not available ({error}); the bake, G-buffers, depth images and UV layouts run on "
    "their slower torch and open3d paths on the CPU. Install it into the Python that runs the pack for "
    "the fast ones: pip install numba"
)


def kernel_module(name: str) -> ModuleType | None:
    """The kernel module tex4d_core.`name` (e.g. "views.depth_image_kernel"), or None where numba
    cannot be loaded."""
    if not _numba_loads():
        return None
    return importlib.import_module(f"{__package__}.{name}")


@functools.cache
def _numba_loads() -> bool:
    try:
        with warnings.catch_warnings():
            # numba tries TBB first and says so where an old TBB is installed; it then runs on OpenMP.
            warnings.filterwarnings("ignore", message="The TBB threading layer requires")
            import numba  # noqa: F401
    except Exception as error:  # missing or broken (e.g. built for another numpy)
        warnings.warn(NUMBA_MISSING_WARNING.format(error=error), RuntimeWarning, stacklevel=4)
        return False
    return True
