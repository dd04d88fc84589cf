"""How the pack uses the CPU's threads: torch's own thread count, worker threads of our own, and
compiled loops (numba kernel modules) where torch ops would be many passes over the data.

Torch's idle OpenMP workers spin for a while after each parallel op and compete with other
threads for the cores: with the ray caster's threads, or with worker threads that each run torch,
numpy, zlib or image-encoder calls. On a 2-core machine that also runs other jobs, small and
mid-sized ops (a frame's normals, a texture's conversion to 8 bits) then run several times slower
than on one thread (the vertex normals of a 6k-face frame: 0.7 ms on one thread, 8-30 ms on two).
So work that parallelises by itself runs inside one_torch_thread(), and per-item work that
releases the GIL (torch, numpy, zlib and Pillow's encoders do) runs on map_on_workers' threads.

Kernel modules are loaded where they run (kernel_module). numba failing to import (missing, or built
for another numpy) is the only failure that falls back: each stage with compiled loops runs its torch
(or open3d) form instead, after one warning per process; an error in a kernel module is a bug and is
raised. Kernels are cached on disk in a folder for the name the pack is imported under
(kernel_cache_folder); where none is writable, they are compiled once per process instead.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import os
import threading
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from types import ModuleType
from typing import TypeVar

import torch

from . import host_hooks

T = TypeVar("T")
QUEUED_PER_WORKER = 2  # items submitted ahead of the first unfinished one, per worker
# numba tries TBB first and says so where an old TBB is installed; it then runs on OpenMP.
TBB_WARNING = "The TBB threading layer requires"
NUMBA_MISSING_WARNING = (
    "Tex4D: numba is not available ({error}); the bake, G-buffers, depth images, UV layouts and occlusion "
    "rays run on their slower torch and open3d paths on the CPU. Install it into the Python that runs the pack for "
    "the fast ones: pip install numba"
)


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """Torch ops on one CPU thread inside the block (threads started inside it inherit that),
    the previous count restored after it."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def default_workers() -> int:
    return max(1, min(8, os.cpu_count() or 1))


def map_on_workers(
    work: Callable[[int], T],
    count: int,
    on_done: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> list[T]:
    """[work(0), ..., work(count - 1)], run on worker threads with one torch thread each. Only a few
    items per worker are submitted ahead, so work that makes something large (a frame) holds a
    few at a time however many there are. on_done(n) is called as the first n are finished;
    interruption is checked before each item is submitted, both on the calling thread. The workers
    run in the caller's autograd modes (hosts run nodes under inference mode, which is per thread)."""
    workers = default_workers() if workers is None else max(1, int(workers))
    pending: deque[Future[T]] = deque()
    results: list[T] = []
    inference, grad = torch.is_inference_mode_enabled(), torch.is_grad_enabled()

    def run(index: int) -> T:
        with torch.inference_mode(inference), torch.set_grad_enabled(grad):
            return work(index)

    def finish_first() -> None:
        results.append(pending.popleft().result())
        if on_done is not None:
            on_done(len(results))

    with one_torch_thread(), ThreadPoolExecutor(max_workers=workers, thread_name_prefix="tex4d-worker") as pool:
        for index in range(count):
            host_hooks.check_interrupted()
            pending.append(pool.submit(run, index))
            while len(pending) >= QUEUED_PER_WORKER * workers or (pending and pending[0].done()):
                finish_first()
        while pending:
            finish_first()
    return results


@functools.cache
def start_loading_kernels() -> None:
    """Loads numba and the first kernel module that the pipeline needs (the G-buffers' rasteriser) on
    a daemon thread, once per process: for a caller about to wait on a child process. numba's
    first load takes most of a second (numba checks for BLAS by importing scipy.linalg), and it
    then runs while the caller's thread waits, without the GIL; a thread that imports the module
    meanwhile waits for it at the import lock."""
    threading.Thread(target=kernel_module, args=("views.raster_kernel",), name="tex4d-kernels", daemon=True).start()


def kernel_module(name: str) -> ModuleType | None:
    """The kernel module tex4d_core.`name` (e.g. "views.depth_image_kernel"), or None where numba
    cannot be loaded."""
    if not _numba_loads():
        return None
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=TBB_WARNING)
        return importlib.import_module(f"{__package__}.{name}")


@functools.cache
def _numba_loads() -> bool:
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=TBB_WARNING)
            import numba  # noqa: F401
    except Exception as error:  # missing or broken (e.g. built for another numpy)
        warnings.warn(NUMBA_MISSING_WARNING.format(error=error), RuntimeWarning, stacklevel=4)
        return False
    return True


def compiled(signature: str, function, parallel: bool = False):
    """function compiled now by numba for `signature` (for kernel modules, which numba has loaded),
    cached on disk in kernel_cache_folder() when there is one, else compiled in every process."""
    import numba
    from numba.core import config

    options = {"parallel": parallel, "nogil": True, "error_model": "numpy"}
    folder = kernel_cache_folder()
    if folder is None:
        return numba.njit(signature, **options)(function)
    # numba picks a function's cache folder when caching is switched on, from its CACHE_DIR setting
    # (NUMBA_CACHE_DIR, read into its config module at run time), so it is set for this call alone
    settings = config.__dict__
    own_setting = settings["CACHE_DIR"]
    settings["CACHE_DIR"] = str(folder)
    try:
        return numba.njit(signature, cache=True, **options)(function)
    except RuntimeError:  # numba's "cannot cache function ...: no locator available" (no source file)
        return numba.njit(signature, **options)(function)
    finally:
        settings["CACHE_DIR"] = own_setting


@functools.cache
def kernel_cache_folder() -> Path | None:
    """A writable folder for the compiled kernels of the pack as this process imports it, or None.

    numba's cache entries name the module they were compiled in, and loading one into a module of
    another name fails: ComfyUI imports the pack under its folder's path, the command line and the
    tests as tex4d_core, so each name gets a folder of its own (under NUMBA_CACHE_DIR where that is
    set, else beside the package in __pycache__, else in the user's cache folder)."""
    name = hashlib.sha256(str(__package__).encode()).hexdigest()[:16]
    bases = [os.environ.get("NUMBA_CACHE_DIR"), Path(__file__).parent / "__pycache__"]
    bases.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tex4d")
    for base in bases:
        if not base:
            continue
        folder = Path(base) / f"kernels-{name}"
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(folder, os.W_OK):
            return folder
    return None
