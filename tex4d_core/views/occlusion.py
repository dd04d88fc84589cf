"""Whether segments from a rig's cameras meet one frame of a mesh: the occlusion test behind the
texel maps' and the bake's rays.

On the CPU's compiled loops (views.occlusion_kernel) where numba loads; else through an open3d
RaycastingScene of the frame, built at the first test. The two agree but for segments that graze a
triangle's edge or end on it, where float32 (open3d) and float64 (the kernel) round differently: a
few in 10^5 (tests/views/test_occlusion.py). The kernel spares a process open3d's import (0.5 s)
where nothing else needs it.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..cpu_threads import kernel_module
from .cameras import CameraRig


class FrameOcclusion:
    """The occlusion test of one frame (vertices (N, 3), faces (M, 3)) seen from `rig`'s cameras;
    what it needs of the frame (the kernel's grids, or open3d's scene) is built at its first test."""

    def __init__(self, rig: CameraRig, vertices: torch.Tensor, faces: torch.Tensor, use_kernel: bool = True):
        self.rig = rig
        self.vertices = vertices.detach().cpu().float()
        self.faces = faces.detach().cpu()
        self.kernel = kernel_module("views.occlusion_kernel") if use_kernel else None
        self.grids = None  # the kernel's FrameGrids
        self.scene = None  # or open3d's RaycastingScene

    def segments_blocked(self, origins: torch.Tensor, reaches: torch.Tensor, views: torch.Tensor) -> torch.Tensor:
        """(P,) bool on the CPU: the segment origins[i] .. origins[i] + reaches[i] (P, 3) meets the
        mesh. Segment i must lie on a line through view views[i]'s camera centre (perspective) or
        along its forward axis (orthographic), as the rays from a camera to points do."""
        origins, reaches, views = origins.cpu(), reaches.cpu(), views.cpu()
        if self.kernel is None:
            return self._open3d_blocked(origins, reaches)
        if self.grids is None:
            perspective = self.rig.projection == "perspective"
            window = math.tan(math.radians(self.rig.fov_deg) / 2) if perspective else self.rig.ortho_half_extent
            self.grids = self.kernel.FrameGrids(
                self.vertices.numpy(),
                self.faces.numpy(),
                self.rig.rotations().numpy(),
                self.rig.positions().numpy(),
                perspective,
                window,
            )
        return torch.from_numpy(self.grids.segments_blocked(origins.numpy(), reaches.numpy(), views.numpy()))

    def _open3d_blocked(self, origins: torch.Tensor, reaches: torch.Tensor) -> torch.Tensor:
        import open3d as o3d

        from .gbuffer import raycasting_scene

        if self.scene is None:
            self.scene = raycasting_scene(self.vertices, self.faces)
        rays = o3d.core.Tensor.from_numpy(torch.cat([origins, reaches], -1).float().contiguous().numpy())
        return torch.from_numpy(self.scene.test_occlusions(rays, tnear=0.0, tfar=1.0).numpy().astype(np.bool_))
