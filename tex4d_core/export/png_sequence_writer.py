"""Writing a sequence of PNG frames on worker threads (cpu_threads.map_on_workers).

Each worker makes its frame (e.g. interpolates a texture), converts it to 8 bits, filters,
compresses and writes it: torch, numpy and zlib release the GIL, so frames are made and encoded in
parallel, and a frame exists only while its worker handles it, so memory stays a few frames'
worth however long the sequence. Progress and interruption stay on the calling thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from ..cpu_threads import map_on_workers
from .image_files import to_uint8
from .png_encoder import encode_png


def write_png_sequence(
    paths: Sequence[Path],
    image: Callable[[int, torch.Tensor | None], torch.Tensor],
    compress_level: int,
    text: dict[str, str] | None = None,
    on_written: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> int:
    """Writes paths[i] as a PNG of image(i, out), an (H, W, 3) image in 0..1 that the worker thread makes:
    a new one when `out` is None, else written into `out`, the worker's previous image (reused: a worker
    thread's fresh frame-sized allocations cost it page faults every time). The worker then overwrites it.
    Calls on_written(n) as the first n files are complete. Returns the number written."""
    previous = threading.local()

    def write(index: int) -> None:
        previous.image = image(index, getattr(previous, "image", None))
        pixels = to_uint8(previous.image, overwrite=True)
        Path(paths[index]).write_bytes(encode_png(pixels, text, compress_level))

    return len(map_on_workers(write, len(paths), on_written, workers))
