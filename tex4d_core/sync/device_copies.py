"""Copies of the sampler's frozen dataclasses with their tensors on another device.

The operators of a run are built on the CPU (the texel maps come from CPU ray casts) and go
to the run's device once per run; a finished result comes back to the CPU, where node outputs
live (ComfyUI caches them, and a cached output should hold no device memory).
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import torch

Record = TypeVar("Record", bound=Any)


def with_tensors_on(record: Record, device: torch.device) -> Record:
    """`record` (a dataclass) with each tensor field on `device`; other fields, and tensors already
    there, are shared with it, not copied."""
    moved = {
        field.name: value.to(device)
        for field in dataclasses.fields(record)
        if isinstance(value := getattr(record, field.name), torch.Tensor)
    }
    return dataclasses.replace(record, **moved)
