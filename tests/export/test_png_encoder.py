import io
import zlib

import numpy as np
import pytest
from PIL import Image

from tex4d_core.export import png_encoder
from tex4d_core.export.png_encoder import encode_png


def _pixels() -> np.ndarray:
    """Smooth gradients plus noise, with wrap-around row differences (0 next to 255)."""
    rows, cols = np.mgrid[0:37, 0:53]
    image = np.stack([rows * 7, cols * 5, (rows * cols) % 256], -1) % 256
    image[::5] = 255 - image[::5]
    return (image + np.random.default_rng(0).integers(0, 9, image.shape)).astype(np.uint8)


@pytest.mark.parametrize("level", [0, 1, 9])
def test_every_compression_level_decodes_to_the_same_pixels(level):
    pixels = _pixels()
    decoded = Image.open(io.BytesIO(encode_png(pixels, compress_level=level)))
    assert decoded.mode == "RGB"
    np.testing.assert_array_equal(np.asarray(decoded), pixels)


def test_level_0_stores_and_levels_2_to_9_get_smaller():
    pixels = _pixels()
    sizes = [len(encode_png(pixels, compress_level=level)) for level in range(10)]
    assert sizes[0] > pixels.size and all(size < pixels.size for size in sizes[1:])
    assert all(smaller <= larger for larger, smaller in zip(sizes[2:], sizes[3:]))


def test_level_1_runs_zlibs_run_length_strategy(monkeypatch):
    strategies = []
    compressobj = zlib.compressobj
    monkeypatch.setattr(png_encoder, "run_length_zlib", zlib)  # Python's own, whose calls are recorded
    monkeypatch.setattr(zlib, "compressobj", lambda *args: strategies.append(args[4]) or compressobj(*args))
    for level in (1, 2):
        encode_png(_pixels(), compress_level=level)
    assert strategies == [zlib.Z_RLE, zlib.Z_DEFAULT_STRATEGY]


def test_text_entries_are_readable_latin1_or_not():
    text = {"prompt": '{"3": {}}', "workflow": "naïve → ünïcode ✓"}
    assert Image.open(io.BytesIO(encode_png(_pixels(), text))).text == text


def test_refuses_what_is_not_rgb_bytes():
    with pytest.raises(ValueError, match="uint8"):
        encode_png(np.zeros((4, 4, 3), dtype=np.float32))


def test_level_1_writes_the_same_file_with_zlib_ng_as_with_pythons_zlib(monkeypatch):
    assert png_encoder.run_length_zlib.__name__ == "zlib_ng.zlib_ng"  # installed by the project's requirements
    pixels = np.concatenate([_pixels(), np.zeros((40, 53, 3), np.uint8)])  # long runs too
    with_zlib_ng = encode_png(pixels, compress_level=1)
    monkeypatch.setattr(png_encoder, "run_length_zlib", zlib)
    assert encode_png(pixels, compress_level=1) == with_zlib_ng
