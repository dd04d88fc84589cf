"""The command line's allocator setting: large freed blocks go back to the system at once."""

import subprocess
import sys
import textwrap

import pytest

# Allocates, touches and frees a 24 MB block twice (the first free is what raises glibc's own
# threshold), then prints how much of the second block the process still holds.
HELD_AFTER_FREE = textwrap.dedent(
    """
    import ctypes, os, sys
    from tex4d_host.freed_memory import give_large_blocks_back_when_freed
    if sys.argv[1] == "fixed" and not give_large_blocks_back_when_freed():
        print("unsupported")
        raise SystemExit
    libc = ctypes.CDLL(None)
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, (ctypes.c_size_t,)
    libc.free.argtypes = (ctypes.c_void_p,)
    def resident():
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    size = 24 << 20
    for _ in range(2):
        before = resident()
        block = libc.malloc(size)
        ctypes.memset(block, 1, size)
        libc.free(block)
    print((resident() - before) / size)
    """
)


def held_after_free(mode: str) -> str:
    return subprocess.run(
        [sys.executable, "-c", HELD_AFTER_FREE, mode], check=True, capture_output=True, text=True
    ).stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="measures resident memory through /proc")
def test_a_freed_block_above_the_threshold_leaves_the_process():
    held = held_after_free("fixed")
    if held == "unsupported":
        pytest.skip("the C library is not glibc: the command line leaves its allocator as it is")
    assert float(held) < 0.1  # with glibc 2.36's own rule, "default" holds all of it (0.99)
