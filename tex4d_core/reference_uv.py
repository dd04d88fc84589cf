"""Reference UV blending (paper Sec. 3.4, Eq. 9).

Combine: the keyframe textures, in time order, each fill only the texels still empty, so
every texel of the reference holds its value from the first keyframe that sees it.
Blend: texels visible in keyframe k become (1 - lambda) own + lambda reference; texels not
visible in keyframe k take the reference.
"""

from __future__ import annotations

import torch


def combine_reference(textures: torch.Tensor, visible: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(K, T, C) keyframe textures and (K, T) visibility -> ((T, C) reference, (T,) filled).

    Texels no keyframe sees stay 0 and unfilled."""
    filled = visible.any(dim=0)
    first = visible.to(torch.uint8).argmax(dim=0)  # first keyframe that sees each texel (0 where none)
    reference = textures.gather(0, first[None, :, None].expand(1, -1, textures.shape[-1]))[0]
    return torch.where(filled[:, None], reference, torch.zeros_like(reference)), filled


def blend_with_reference(textures: torch.Tensor, reference: torch.Tensor, visible: torch.Tensor, weight: float) -> torch.Tensor:
    """Eq. 9: (K, T, C) textures blended with the (T, C) reference under (K, T) visibility."""
    mixed = torch.lerp(textures, reference.expand_as(textures), weight) if weight != 0 else textures
    return torch.where(visible[..., None], mixed, reference.expand_as(textures))
