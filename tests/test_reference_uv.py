import torch

from tex4d_core.reference_uv import blend_with_reference, combine_reference


def test_combine_fills_only_empty_texels_in_time_order():
    textures = torch.arange(3 * 5, dtype=torch.float32).reshape(3, 5, 1)
    visible = torch.tensor([
        [1, 0, 0, 1, 0],
        [1, 1, 0, 0, 0],
        [0, 1, 1, 1, 0],
    ], dtype=torch.bool)
    reference, filled = combine_reference(textures, visible)
    # sequential definition: start empty, each keyframe fills only what is still empty
    expected = torch.zeros(5, 1)
    empty = torch.ones(5, dtype=torch.bool)
    for k in range(3):
        take = empty & visible[k]
        expected[take] = textures[k][take]
        empty &= ~take
    assert torch.equal(reference, expected)
    assert filled.tolist() == [True, True, True, True, False]
    assert reference[0, 0] == textures[0, 0, 0] and reference[1, 0] == textures[1, 1, 0] and reference[2, 0] == textures[2, 2, 0]


def test_blend_is_equation_9():
    generator = torch.Generator().manual_seed(1)
    textures = torch.randn(4, 6, 3, generator=generator)
    reference = torch.randn(6, 3, generator=generator)
    visible = torch.rand(4, 6, generator=generator) > 0.4
    lam = 0.2
    m = visible[..., None].float()
    expected = ((1 - lam) * textures + lam * reference) * m + reference * (1 - m)
    assert torch.allclose(blend_with_reference(textures, reference, visible, lam), expected, atol=1e-6)
    unblended = blend_with_reference(textures, reference, visible, 0.0)
    assert torch.equal(unblended[visible], textures[visible])
    assert torch.equal(unblended[~visible], reference.expand_as(textures)[~visible])
