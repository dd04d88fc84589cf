"""Image batches: NaN and infinity are refused with the likely cause; one colour or black is warned about."""

import logging

import pytest
import torch

from tex4d_core.errors import Tex4DInputError
from tex4d_core.texture import image_health, one_colour, refuse_non_finite, warn_if_one_colour


def test_finite_images_pass_and_any_non_finite_value_is_counted():
    refuse_non_finite(torch.rand(2, 4, 4, 3), "images", "unused")
    images = torch.zeros(2, 4, 4, 3)
    images[0, 1, 1] = torch.tensor([float("nan"), float("inf"), float("-inf")])
    with pytest.raises(Tex4DInputError) as error:
        refuse_non_finite(images, "images", "the decoder overflowed.")
    assert error.value.input_name == "images"
    assert error.value.problem == "3 of its 96 values are NaN or infinite, so no image can be made from them."
    assert error.value.fix == "Likely cause: the decoder overflowed."


def test_finite_values_whose_sum_overflows_pass():
    huge = torch.full((1, 2, 2, 3), 3e38)  # finite, but their float32 sum is infinite
    refuse_non_finite(huge, "images", "unused")
    huge[0, 1, 1, 2] = float("nan")
    with pytest.raises(Tex4DInputError, match="1 of its 12 values"):
        refuse_non_finite(huge, "images", "unused")


def test_float16_batches_whose_sum_overflows_pass_and_bad_values_are_counted_in_chunks(monkeypatch):
    monkeypatch.setattr(image_health, "COUNT_CHUNK_VALUES", 1000)
    ones = torch.ones(40, 40, 50, 3, dtype=torch.float16)  # 240000 values: their float16 sum is infinite
    refuse_non_finite(ones, "images", "unused")
    ones[3, 2, 1, 0] = ones[39, 39, 49, 2] = float("inf")
    with pytest.raises(Tex4DInputError, match="2 of its 240000 values"):
        refuse_non_finite(ones, "images", "unused")


def test_one_colour_reads_every_pixel_when_a_sample_agrees():
    images = torch.full((1, 250, 400, 3), 0.25)  # 100k pixels, more than are sampled first
    assert one_colour(images) == (0.25, 0.25, 0.25)
    images[0, 0, 1, 2] = 0.75  # the second pixel, between the sampled ones
    assert one_colour(images) is None


def test_one_colour_is_within_one_8_bit_step():
    flat = torch.full((3, 5, 5, 3), 0.5)
    assert one_colour(flat) == (0.5, 0.5, 0.5)
    flat[1, 2, 2, 0] += 0.5 / 255
    assert one_colour(flat) is not None
    flat[1, 2, 2, 0] += 1.0 / 255
    assert one_colour(flat) is None
    assert one_colour(torch.zeros(0, 4, 4, 3)) is None


def test_warnings_name_black_and_other_colours(caplog):
    with caplog.at_level(logging.WARNING):
        black = warn_if_one_colour(torch.zeros(1, 2, 2, 3), "the preview frames", "nothing in view.")
        red = warn_if_one_colour(torch.tensor([1.0, 0.0, 0.0]).expand(1, 2, 2, 3), "the textures", "a flat prompt.")
        varied = warn_if_one_colour(torch.rand(1, 8, 8, 3), "the textures", "unused")
    assert black == "Tex4D: the preview frames: all black. Likely cause: nothing in view."
    assert red == "Tex4D: the textures: all one colour (1.0, 0.0, 0.0). Likely cause: a flat prompt."
    assert varied is None
    assert [r.getMessage() for r in caplog.records] == [black, red]


def test_one_colour_is_settled_by_its_sample_when_only_some_columns_differ(monkeypatch):
    frames = torch.ones(8, 64, 1024, 3)  # 524288 pixels: a stride of P // 4096 = 128 would divide the width
    frames[:, 10:50, 10:100] = 0.5  # between every 128th column
    rows_read = []
    channel_range = image_health._channel_range
    monkeypatch.setattr(
        image_health,
        "_channel_range",
        lambda rows, channels: rows_read.append(len(rows)) or channel_range(rows, channels),
    )
    assert one_colour(frames) is None
    assert len(rows_read) == 1 and rows_read[0] <= image_health.ONE_COLOUR_SAMPLE  # no pass over every pixel
