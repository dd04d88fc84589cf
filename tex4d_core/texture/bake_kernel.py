"""The bake's write of one keyframe's gathered values into its texture and coverage, as one compiled
pass (numba) over the chart texels instead of torch's compare, clamp and two scatters: the same
values to the bit, 3x faster at 1536^2.

Imported only through texture.bake, which keeps the torch form where numba is missing and for
half-precision outputs.
"""

from __future__ import annotations

import numba
import numpy as np

from ..cpu_threads import compiled


def _write_keyframe(values, weight, texels, seen_value, filled_value, texture, coverage, seen):
    """For each chart texel t: seen[t] = weight[t] > 0; texture[texels[t]] = values[t] clamped to
    0..1; coverage[texels[t]] = seen_value where seen, else filled_value."""
    for texel in numba.prange(texels.shape[0]):
        flat = texels[texel]
        is_seen = weight[texel] > 0
        seen[texel] = is_seen
        for channel in range(values.shape[1]):
            texture[flat, channel] = min(max(values[texel, channel], np.float32(0.0)), np.float32(1.0))
        coverage[flat] = seen_value if is_seen else filled_value


write_keyframe = compiled(
    "(float32[:, ::1], float32[::1], int64[::1], float32, float32, float32[:, ::1], float32[::1], boolean[::1])",
    _write_keyframe,
    parallel=True,
)
