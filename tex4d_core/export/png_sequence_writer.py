"""Writing a sequence of PNG frames on worker threads (cpu_threads.map_on_workers).

Each worker makes its frame (e.g. interpolates a texture) a block of rows at a time, converting
each block to 8 bits while it is in cache, then filters, compresses and writes it: torch, numpy and
zlib release the GIL, so frames are made and encoded in parallel, and only a frame's 8-bit pixels
exist while its worker handles it, so memory stays a few frames' worth however long the sequence.
Progress and interruption stay on the calling thread.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import torch

from ..cpu_threads import map_on_workers
from .image_files import to_uint8_by_rows
from .png_encoder import encode_png


def write_png_sequence(
    paths: Sequence[Path],
    image_rows: Callable[[int, slice, torch.Tensor | None], torch.Tensor],
    size: tuple[int, int],
    compress_level: int,
    text: dict[str, str] | None = None,
    on_written: Callable[[int], None] | None = None,
    workers: int | None = None,
    on_cpu: bool = True,
) -> int:
    """Writes paths[i] as a PNG of the (height, width) = `size` RGB image in 0..1 whose rows
    image_rows(i, rows, out) makes on the worker thread, a block of rows at a time
    (image_files.to_uint8_by_rows): a new tensor when `out` is None, else written into `out`, the
    block before (reused: its values are overwritten). on_cpu False: the images are made on a device,
    whole. Calls on_written(n) as the first n files are complete. Returns the number written."""
    height, width = size

    def write(index: int) -> None:
        pixels = to_uint8_by_rows(height, width, lambda rows, out: image_rows(index, rows, out), on_cpu)
        Path(paths[index]).write_bytes(encode_png(pixels, text, compress_level))

    return len(map_on_workers(write, len(paths), on_written, workers))
