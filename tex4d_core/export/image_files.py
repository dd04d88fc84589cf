"""Encoding float images (H, W, 3) in 0..1 as 8-bit PNG/JPEG files or bytes."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch

from .png_encoder import encode_png

# ComfyUI's own savers use level 4: much faster than the default 6 for a few percent of size.
PNG_COMPRESS_LEVEL = 4
IMAGE_FORMATS = {"png": ("PNG", "image/png"), "jpeg": ("JPEG", "image/jpeg")}


def to_uint8(image: torch.Tensor, overwrite: bool = False) -> np.ndarray:
    """(H, W, 3) float in 0..1 -> (H, W, 3) uint8, rounded. overwrite=True scales `image` itself in
    place, saving a frame-sized copy: for a temporary of the caller's own."""
    if image.dim() != 3 or image.shape[-1] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got {tuple(image.shape)}")
    scaled = image.detach().float()
    scaled = scaled.clamp_(0, 1) if overwrite else scaled.clamp(0, 1)  # the steps after it work in place
    scaled.mul_(255).round_()
    if scaled.device.type == "cpu":  # numpy casts whole numbers to uint8 ~5x faster than torch on the CPU
        return scaled.numpy().astype(np.uint8)
    return scaled.to(torch.uint8).cpu().numpy()  # on a device: convert there, move a quarter of the bytes


def _pil_image(image: torch.Tensor):
    from PIL import Image

    return Image.fromarray(to_uint8(image), mode="RGB")


def save_png(
    path: Path, image: torch.Tensor, text: dict[str, str] | None = None, compress_level: int = PNG_COMPRESS_LEVEL
) -> None:
    """Write an RGB PNG (zlib level 0-9, lossless at every level); `text` entries become text
    chunks (ComfyUI's workflow metadata)."""
    Path(path).write_bytes(encode_png(to_uint8(image), text, compress_level))


def encode_image(image: torch.Tensor, image_format: str = "png", jpeg_quality: int = 92) -> tuple[bytes, str]:
    """The encoded file bytes and their MIME type."""
    if image_format not in IMAGE_FORMATS:
        raise ValueError(f"image_format must be one of {tuple(IMAGE_FORMATS)}, got {image_format!r}")
    pil_format, mime_type = IMAGE_FORMATS[image_format]
    buffer = io.BytesIO()
    if pil_format == "PNG":
        _pil_image(image).save(buffer, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    else:
        _pil_image(image).save(buffer, format="JPEG", quality=jpeg_quality)
    return buffer.getvalue(), mime_type
