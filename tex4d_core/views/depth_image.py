"""Depth images in the depth ControlNet convention, from a G-buffer's depth and mask.

On the CPU the two passes are compiled loops (views.depth_image_kernel); on other devices, and where
numba cannot be loaded, the same arithmetic runs as torch ops, a view at a time.
"""

from __future__ import annotations

import torch

from ..cpu_threads import kernel_module, one_torch_thread


def depth_images(
    depth: torch.Tensor, mask: torch.Tensor, far_level: float = 0.1, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """(V, K, H, W) depth and mask -> ComfyUI IMAGE (V*K, H, W, 3), view-major, in the depth
    ControlNet convention: inverse depth, near = white, background 0.

    Each view is normalised over its foreground in all its keyframes (so its video does not
    flicker): the nearest point is 1, the farthest `far_level`, which keeps the far side of
    the object distinct from the background.

    The three channels are one grey level: the image is a read-only expanded view of one channel
    (a third of the memory: 1.6 GB instead of 5 GB for 7 views x 100 keyframes at 768 px).
    """
    num_views, num_keyframes, height, width = depth.shape
    kernel = _depth_image_kernel() if depth.device.type == "cpu" and mask.device.type == "cpu" else None
    if kernel is None:
        grey = _grey_levels_torch(depth, mask, far_level)
    else:
        grey = torch.empty(num_views, num_keyframes, height, width, dtype=torch.float32)
        kernel.grey_depth_levels(
            mask.contiguous().numpy(), depth.float().contiguous().numpy(), float(far_level), grey.numpy()
        )
    return grey.to(dtype).reshape(num_views * num_keyframes, height, width, 1).expand(-1, -1, -1, 3)


def _grey_levels_torch(depth: torch.Tensor, mask: torch.Tensor, far_level: float) -> torch.Tensor:
    """(V, K, H, W) grey levels of depth_images, float32, as torch ops on depth's device."""
    grey = torch.zeros(depth.shape, dtype=torch.float32, device=depth.device)
    # gathers of the foreground on one thread: 7 x 24 views at 768 px (three-channel images then)
    # took 1.0 s on one, 1.3-4.5 s on two under load
    with one_torch_thread():
        for view in range(depth.shape[0]):  # one view at a time keeps the temporaries small
            foreground = mask[view]
            inverse = 1.0 / depth[view][foreground].float().clamp_min(1e-12)
            if inverse.numel() == 0:
                continue
            near, far = inverse.max(), inverse.min()
            fraction = (inverse - far) / (near - far) if near > far else torch.ones_like(inverse)
            grey[view][foreground] = far_level + (1.0 - far_level) * fraction
    return grey


def _depth_image_kernel():
    """The views.depth_image_kernel module, or None where numba cannot be loaded."""
    return kernel_module("views.depth_image_kernel")
