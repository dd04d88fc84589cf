import pytest
import torch

from tex4d_core.texture.texture_sequence import TextureSequence


def _keys(*levels: float, size: int = 4) -> torch.Tensor:
    """One constant-ish texture per level, with a spatial pattern so that blends are checked per texel."""
    pattern = torch.linspace(0, 0.1, size * size * 3).reshape(size, size, 3)
    return torch.stack([torch.full((size, size, 3), level) + pattern for level in levels]).float()


def _sequence(keys, indices, num_frames, after_last="hold"):
    return TextureSequence(keys, torch.tensor(indices, dtype=torch.int64), num_frames, after_last)


def test_keyframes_return_their_own_texture_exactly():
    keys = _keys(0.1, 0.5, 0.8)
    seq = _sequence(keys, [0, 3, 6], 9)
    for k, index in enumerate([0, 3, 6]):
        assert seq.blend_weights(index) == (k, k, 0.0)
        assert torch.equal(seq.frame(index), keys[k])


def test_midpoints_and_thirds_are_linear_in_time():
    keys = _keys(0.1, 0.5, 0.8)
    seq = _sequence(keys, [0, 4, 6], 7)
    assert seq.blend_weights(2) == (0, 1, 0.5)
    torch.testing.assert_close(seq.frame(2), 0.5 * keys[0] + 0.5 * keys[1])
    torch.testing.assert_close(seq.frame(1), 0.75 * keys[0] + 0.25 * keys[1])
    torch.testing.assert_close(seq.frame(3), 0.25 * keys[0] + 0.75 * keys[1])
    torch.testing.assert_close(seq.frame(5), 0.5 * keys[1] + 0.5 * keys[2])


def test_weight_moves_towards_the_next_keyframe_not_away():
    keys = _keys(0.0, 0.9)
    seq = _sequence(keys, [0, 10], 11)
    levels = [float(seq.frame(f)[0, 0, 0]) for f in range(11)]
    assert levels == sorted(levels)
    assert levels[0] == pytest.approx(0.0) and levels[10] == pytest.approx(0.9)


def test_frames_before_the_first_keyframe_hold_it():
    keys = _keys(0.2, 0.6)
    seq = _sequence(keys, [2, 5], 8)
    assert seq.blend_weights(0) == (0, 0, 0.0)
    assert torch.equal(seq.frame(1), keys[0])


def test_hold_after_last_keyframe():
    keys = _keys(0.2, 0.6)
    seq = _sequence(keys, [0, 3], 6, "hold")
    for f in (3, 4, 5):
        assert torch.equal(seq.frame(f), keys[1])


def test_extrapolate_continues_the_last_slope_and_clamps():
    keys = _keys(0.2, 0.6)
    seq = _sequence(keys, [0, 2], 6, "extrapolate")
    assert torch.equal(seq.frame(2), keys[1])  # the last keyframe itself is exact
    assert seq.blend_weights(3) == (0, 1, 1.5)
    torch.testing.assert_close(seq.frame(3), keys[1] + 0.5 * (keys[1] - keys[0]))
    far = seq.frame(5)  # 0.6 + 1.5 * 0.4 = 1.2 before clamping, plus the pattern
    assert float(far.max()) == 1.0 and torch.allclose(far[0, 0, 0], torch.tensor(1.0))


def test_extrapolate_with_one_keyframe_holds():
    keys = _keys(0.4)
    seq = _sequence(keys, [0], 3, "extrapolate")
    assert torch.equal(seq.frame(2), keys[0])


def test_frames_iterates_lazily_over_a_range_and_never_hands_out_internal_storage():
    keys = _keys(0.1, 0.5)
    seq = _sequence(keys, [0, 2], 4)
    frames = list(seq.frames(1, 4))
    assert len(frames) == 3
    torch.testing.assert_close(frames[0], 0.5 * keys[0] + 0.5 * keys[1])
    frames[1].zero_()
    assert torch.equal(seq.frame(2), keys[1])
    assert len(list(seq.frames())) == 4
    assert seq.texture_size == 4 and seq.num_keyframes == 2


@pytest.mark.parametrize(
    "keys, indices, num_frames, after_last",
    [
        (_keys(0.1, 0.2), [0, 0], 3, "hold"),  # not increasing
        (_keys(0.1, 0.2), [0, 3], 3, "hold"),  # beyond the sequence
        (_keys(0.1, 0.2), [0], 3, "hold"),  # count mismatch
        (_keys(0.1, 0.2), [0, 1], 3, "loop"),  # unknown mode
        (torch.zeros(2, 4, 5, 3), [0, 1], 3, "hold"),  # not square
    ],
)
def test_invalid_sequences_are_refused(keys, indices, num_frames, after_last):
    with pytest.raises(ValueError):
        _sequence(keys, indices, num_frames, after_last)


def test_frames_outside_the_sequence_are_refused():
    seq = _sequence(_keys(0.1, 0.2), [0, 1], 3)
    with pytest.raises(IndexError):
        seq.frame(3)
    with pytest.raises(IndexError):
        seq.blend_weights(-1)
    with pytest.raises(IndexError):
        list(seq.frames(2, 5))


def test_float16_keyframes_give_float32_frames_equal_to_the_float32_sequence():
    """With fp16 intermediates the bake hands over float16 textures; frames still come out float32."""
    keys = torch.rand(3, 8, 8, 3)
    wide = TextureSequence(keys, torch.tensor([0, 3, 6]), 9, "extrapolate")
    half = TextureSequence(keys.half(), torch.tensor([0, 3, 6]), 9, "extrapolate")
    for index in range(9):
        frame = half.frame(index)
        assert frame.dtype == torch.float32
        assert torch.allclose(frame, wide.frame(index), atol=2e-3)
    assert torch.equal(half.frame(3), keys[1].half().float())
    half.frame(3).fill_(0.0)  # a frame is the caller's own: the keyframes stay as they were
    assert torch.equal(half.keyframe_textures[1], keys[1].half())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float16])
def test_frames_written_into_a_given_tensor_equal_new_ones(dtype):
    keys = torch.rand(3, 8, 8, 3).to(dtype)
    seq = TextureSequence(keys, torch.tensor([0, 3, 6]), 9, "extrapolate")  # keyframes, blends, clamped frames
    out = torch.full((8, 8, 3), -1.0)
    for index in range(9):
        written = seq.frame(index, out=out)
        assert written.data_ptr() == out.data_ptr()
        assert torch.equal(written, seq.frame(index))
    out.fill_(0.0)
    assert torch.equal(seq.keyframe_textures, keys)  # the keyframes are never handed out


@pytest.mark.parametrize("dtype", [torch.float32, torch.float16])
def test_a_frames_rows_are_those_rows_of_the_whole_frame(dtype):
    keys = (torch.rand(3, 8, 8, 3) * 1.2).to(dtype)
    seq = TextureSequence(keys, torch.tensor([0, 3, 6]), 9, "extrapolate")  # keyframes, blends, clamped frames
    for index in range(9):
        assert torch.equal(seq.frame(index, rows=slice(2, 5)), seq.frame(index)[2:5])
        out = torch.full((3, 8, 3), -1.0)
        assert torch.equal(seq.frame(index, out, slice(5, 8)), seq.frame(index)[5:])
        assert torch.equal(out, seq.frame(index)[5:])
