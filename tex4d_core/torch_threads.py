"""Torch's CPU thread count for work that runs its own parallelism.

Torch's idle OpenMP workers spin for a while after each parallel op and compete with other
threads for the cores: with the ray caster's threads, or with our own worker threads that each run
single-threaded torch, numpy and zlib calls. On a 2-core machine that also runs other jobs, small
and mid-sized ops (a frame's normals, a texture's conversion to 8 bits) then run several times
slower than on one thread (the vertex normals of a 6k-face frame: 0.7 ms on one thread, 8-30 ms
on two). Work that parallelises by itself runs inside one_torch_thread().
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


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
