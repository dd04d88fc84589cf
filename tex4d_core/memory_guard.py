"""Refusing work whose estimated peak memory is above the limit, before anything is allocated.

A stage that allocates in proportion to its inputs estimates its peak in bytes and calls
`check_memory`, which raises Tex4DInputError naming the input to lower, the estimate and the limit.
The limit is the lowest of:
- the memory the system says is available now (MemAvailable on Linux; the machine's physical
  memory where that is not known): earlier stages' outputs are still held, since a host keeps them
  for the nodes after them, so the machine's size says little about what a stage can still get;
- the TEX4D_MAX_MEMORY_GB environment variable, when set (whoever runs a server caps every
  stage of every run with it);
- a node's own limit for its stage (RenderDepthViews' max_memory_gb), when it passes one.
"""

from __future__ import annotations

import math
import os

from .errors import Tex4DInputError

MAX_MEMORY_VARIABLE = "TEX4D_MAX_MEMORY_GB"
AVAILABLE_MEMORY = "the memory available now"
MEMINFO = "/proc/meminfo"
CGROUP_SELF = "/proc/self/cgroup"
CGROUP_ROOT = "/sys/fs/cgroup"


def memory_limit() -> tuple[int | None, str]:
    """(limit in bytes or None for no known limit, where the limit comes from)."""
    available, cap = available_memory_bytes(), memory_cap()
    if cap is not None and (available is None or cap <= available):
        return cap, MAX_MEMORY_VARIABLE
    return available, AVAILABLE_MEMORY


def memory_cap() -> int | None:
    """TEX4D_MAX_MEMORY_GB in bytes, or None when it is not set."""
    text = os.environ.get(MAX_MEMORY_VARIABLE, "").strip()
    if not text:
        return None
    try:
        gigabytes = float(text)
    except ValueError:
        gigabytes = math.nan
    if not (math.isfinite(gigabytes) and gigabytes > 0):
        raise Tex4DInputError(
            MAX_MEMORY_VARIABLE,
            f"the environment variable is '{text}', not a number of gigabytes.",
            "Set it to a positive number such as 16, or unset it.",
        )
    return int(gigabytes * 2**30)


def available_memory_bytes() -> int | None:
    """Memory this process can still get without swapping: the system's MemAvailable, lowered to
    what the container's cgroup (v2) limit leaves; the physical memory where neither is known."""
    available = [room for room in (_meminfo_available(), _cgroup_room()) if room is not None]
    if available:
        return min(available)
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows) or the name is unknown
        return None


def _meminfo_available() -> int | None:
    try:
        with open(MEMINFO) as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_room() -> int | None:
    """memory.max - memory.current of this process's cgroup, None where there is no limit."""
    try:
        with open(CGROUP_SELF) as cgroup:
            path = next(line.split(":", 2)[2].strip() for line in cgroup if line.startswith("0::"))
        folder = os.path.join(CGROUP_ROOT, path.lstrip("/"))
        with open(os.path.join(folder, "memory.max")) as maximum:
            text = maximum.read().strip()
        if text == "max":
            return None
        with open(os.path.join(folder, "memory.current")) as current:
            return max(int(text) - int(current.read().strip()), 0)
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def check_memory(
    needed_bytes: int,
    what: str,
    input_name: str,
    lower: str,
    own_limit_bytes: int | None = None,
    own_limit_name: str = "",
) -> None:
    """Tex4DInputError when `what` (e.g. '72 frames of 512x512 from 2 views') needs more than the limit.
    `lower` says which inputs to lower, as a sentence without its full stop."""
    limit, source = memory_limit()
    if own_limit_bytes is not None and (limit is None or own_limit_bytes < limit):
        limit, source = own_limit_bytes, own_limit_name
    if limit is None or needed_bytes <= limit:
        return
    if source == AVAILABLE_MEMORY:
        above, raise_what = f"{AVAILABLE_MEMORY}, {_size(limit)}", "the free memory (close other programs)"
    else:
        above, raise_what = f"the memory limit of {_size(limit)} ({source})", source
    raise Tex4DInputError(
        input_name,
        f"{what} would need about {_size(needed_bytes)}, above {above}.",
        f"{lower}, or raise {raise_what} if the memory is there.",
    )


def _size(count: int) -> str:
    return f"{count / 2**30:.2f} GB" if count >= 2**30 else f"{count / 2**20:.1f} MB"
