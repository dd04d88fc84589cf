"""depth_images' compiled CPU loops give the torch form's images bit for bit."""

import torch

from tex4d_core.views import depth_image


def test_compiled_and_torch_forms_agree_bit_for_bit(monkeypatch):
    generator = torch.Generator().manual_seed(3)
    depth = 0.5 + 4 * torch.rand(4, 3, 16, 20, generator=generator)
    mask = torch.rand(4, 3, 16, 20, generator=generator) < 0.4
    mask[2] = False  # a view that sees nothing stays black
    depth[3] = 2.0  # a view whose foreground is all at one depth is white
    depth = torch.where(mask, depth, 0.0)
    assert depth_image._depth_image_kernel() is not None  # numba is installed here
    compiled = depth_image.depth_images(depth, mask, far_level=0.2)
    monkeypatch.setattr(depth_image, "_depth_image_kernel", lambda: None)
    torch_form = depth_image.depth_images(depth, mask, far_level=0.2)
    assert torch.equal(compiled, torch_form)
    assert (compiled[6:9] == 0).all() and (compiled[9:12][mask[3].reshape(3, 16, 20)] == 1).all()
    assert compiled.amin() == 0 and torch.isclose(compiled[mask.reshape(12, 16, 20)].amin(), torch.tensor(0.2))
