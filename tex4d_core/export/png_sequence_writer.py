"""Writing a sequence of PNG frames on worker threads.

Each worker makes its frame (e.g. interpolates a texture), converts it to 8 bits, filters,
compresses and writes it: torch, numpy and zlib release the GIL, so frames are made and encoded in
parallel, one torch thread per worker (torch_threads). A few frames per worker are queued, and
a frame exists only while its worker handles it, so memory stays a few frames' worth however long
the sequence. Progress and interruption stay on the calling thread.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import torch

from .. import host_hooks
from ..torch_threads import one_torch_thread
from .image_files import to_uint8
from .png_encoder import encode_png

QUEUED_PER_WORKER = 2


def default_workers() -> int:
    return max(1, min(8, os.cpu_count() or 1))


def write_png_sequence(
    paths: Sequence[Path],
    image: Callable[[int], torch.Tensor],
    compress_level: int,
    text: dict[str, str] | None = None,
    on_written: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> int:
    """Writes paths[i] as a PNG of image(i), a new (H, W, 3) image in 0..1 that the worker thread makes
    (and then overwrites); calls on_written(n) as the first n files are complete. Returns the number written."""
    workers = default_workers() if workers is None else max(1, int(workers))
    pending: deque[Future] = deque()
    written = 0

    def finish_first() -> None:
        nonlocal written
        pending.popleft().result()
        written += 1
        if on_written is not None:
            on_written(written)

    with one_torch_thread(), ThreadPoolExecutor(max_workers=workers, thread_name_prefix="tex4d-png") as pool:
        for index, path in enumerate(paths):
            host_hooks.check_interrupted()
            pending.append(pool.submit(_write_one, path, image, index, text, compress_level))
            while len(pending) >= QUEUED_PER_WORKER * workers or (pending and pending[0].done()):
                finish_first()
        while pending:
            finish_first()
    return written


def _write_one(
    path: Path, image: Callable[[int], torch.Tensor], index: int, text: dict[str, str] | None, compress_level: int
) -> None:
    path.write_bytes(encode_png(to_uint8(image(index), overwrite=True), text, compress_level))
