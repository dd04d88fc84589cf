"""How the pack compiles its CPU loops with numba (sync.gather_kernel, texture.fill_kernel).

Imported only by those kernel modules, where the CPU path runs (numba is slow to load and may be
missing). Kernels are cached on disk where numba finds a writable place (beside their source in
__pycache__, else NUMBA_CACHE_DIR or the user's cache folder); where it finds none, they are
compiled once per process instead.
"""

from __future__ import annotations

import numba


def compiled(signature: str, function, parallel: bool = False):
    """function compiled now by numba for `signature`, cached on disk when numba has somewhere
    writable to cache it, else compiled in every process."""
    options = {"parallel": parallel, "nogil": True, "error_model": "numpy"}
    try:
        return numba.njit(signature, cache=True, **options)(function)
    except RuntimeError:  # numba's "cannot cache function ...: no locator available"
        return numba.njit(signature, **options)(function)
