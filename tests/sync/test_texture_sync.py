import pytest
import torch

from tests.devices import DEVICES
from tests.sampler_scenes import render_views, ring_rig, wobbling_sphere
from tex4d_core.errors import Tex4DInputError
from tex4d_core.sync.background import shared_background_mix, shared_background_x0
from tex4d_core.sync.reference_uv import combine_reference
from tex4d_core.sync.texture_sync import MIN_COSINE, build_texture_sync


def channel_last(images: torch.Tensor) -> torch.Tensor:
    """(V, K, C, h, w) images laid out channel-last in memory, as the sampler's renders are."""
    return images.permute(0, 1, 3, 4, 2).contiguous().permute(0, 1, 4, 2, 3)


@pytest.fixture(scope="module")
def scene():
    # a coarse sphere: some rendered texels are hidden from the texel-centric ray test at silhouettes
    views = render_views(wobbling_sphere(6, segments=8, rings=4), ring_rig(3), [0, 2, 4], 32, 1)
    return views, build_texture_sync(views, 256, torch.arange(3))


def test_render_is_the_texel_maps_render_with_the_background_composited(scene):
    views, sync = scene
    rows = torch.randn(sync.num_rows, 3)
    shared = torch.randn(3, 32, 32, 3)
    assert torch.equal(sync.render(rows, shared), sync.texel_map.render_entries(rows, shared.permute(0, 3, 1, 2)[None]))
    per_view = torch.randn(3, 3, 32, 32, 3)
    assert torch.equal(
        sync.render(rows, per_view), sync.texel_map.render_entries(rows, per_view.permute(0, 1, 4, 2, 3))
    )


def test_aggregate_weights_each_pixel_by_its_cosine(scene):
    views, sync = scene
    tm = sync.texel_map
    images = torch.randn(3, 3, 2, 32, 32, dtype=torch.float64)
    alpha = 3.0
    ours = sync.aggregate(images, alpha)
    # the sampler's images are channel-last in memory: the same values, gathered without a copy
    assert torch.equal(sync.aggregate(channel_last(images), alpha), ours)
    cosine = views.latent.cosine.double().clamp(MIN_COSINE, 1)
    rows = torch.searchsorted(tm.entries, tm.pair_keyframe * tm.layout.num_texels + tm.pair_texel)
    for row in torch.unique(rows)[::37].tolist():
        total, weight = torch.zeros(2, dtype=torch.float64), 0.0
        for p in (rows == row).nonzero()[:, 0].tolist():
            v, k = int(tm.pair_view[p]), int(tm.pair_keyframe[p])
            for tap, w in zip(tm.pair_taps[p].tolist(), tm.pair_tap_weights[p].tolist()):
                i, j = divmod(tap, 32)
                c = float(cosine[v, k, i, j]) ** alpha * w
                total += c * images[v, k, :, i, j]
                weight += c
        assert torch.allclose(ours[row], total / weight, atol=1e-5)
    # alpha = 0 is the texel map's plain mean over the views
    plain, _ = tm.aggregate_entries(images.float(), 0.0)
    seen = tm.visible_entries()
    assert torch.allclose(sync.aggregate(images.float(), 0.0)[seen], plain[seen], atol=1e-5)


def test_hidden_rows_take_the_pixels_that_read_them(scene):
    views, sync = scene
    tm = sync.texel_map
    assert sync.hidden_rows > 0 and bool(sync.covered.all())
    images = torch.randn(3, 3, 2, 32, 32)
    ours = sync.aggregate(images, 2.0)
    cosine = views.latent.cosine.clamp(MIN_COSINE, 1) ** 2.0
    hidden = (~tm.visible_entries()).nonzero()[:, 0]
    assert hidden.numel() == sync.hidden_rows
    for row in hidden.tolist():
        k, t = int(tm.entry_keyframe[row]), int(tm.entry_texel[row])
        readers = tm.pixel_texel[:, k] == t  # (V, h, w)
        weights = cosine[:, k][readers]
        expected = (images[:, k].permute(0, 2, 3, 1)[readers] * weights[:, None]).sum(0) / weights.sum()
        assert torch.allclose(ours[row], expected, atol=1e-5)


@pytest.mark.parametrize("x0_gather", ["bilinear", "nearest"])
def test_the_gather_lists_taps_then_hidden_pixels_row_by_row_in_their_order(scene, x0_gather):
    """Entry for entry what a stable sort by row of the taps and the hidden pixels gives (the order
    within a row fixes the rounding of the sums), built here by sorting."""
    views, bilinear = scene
    sync = bilinear if x0_gather == "bilinear" else build_texture_sync(views, 256, torch.arange(3), x0_gather)
    tm = sync.texel_map
    texels, keyframes, pixels_per_image = tm.layout.num_texels, tm.num_keyframes, 32 * 32
    pair_row = torch.searchsorted(tm.entries, tm.pair_keyframe * texels + tm.pair_texel)
    weights = tm.pair_tap_weights
    if x0_gather == "nearest":
        weights = torch.zeros_like(weights).scatter_(1, weights.argmax(dim=1, keepdim=True), 1.0)
    tap_pixel = (tm.pair_view * keyframes + tm.pair_keyframe)[:, None] * pixels_per_image + tm.pair_taps
    keyframe = torch.arange(keyframes).view(1, -1, 1, 1).expand_as(tm.pixel_texel)
    pixel_row = torch.searchsorted(tm.entries, keyframe * texels + tm.pixel_texel.clamp_min(0)).reshape(-1)
    hidden_pixel = (
        (tm.pixel_texel >= 0).reshape(-1) & ~tm.visible_entries()[pixel_row.clamp_max(tm.num_entries - 1)]
    ).nonzero()[:, 0]
    rows = torch.cat([pair_row[:, None].expand_as(tap_pixel).reshape(-1), pixel_row[hidden_pixel]])
    pixels = torch.cat([tap_pixel.reshape(-1), hidden_pixel])
    values = torch.cat([weights.reshape(-1), torch.ones(hidden_pixel.numel())])
    keep = values > 0
    order = torch.argsort(rows[keep], stable=True)
    rows, pixels, values = rows[keep][order], pixels[keep][order], values[keep][order]
    crow = torch.cat(
        [torch.zeros(1, dtype=torch.int64), torch.cumsum(torch.bincount(rows, minlength=tm.num_entries), 0)]
    )
    assert hidden_pixel.numel() > 0 and torch.equal(sync.gather.crow_indices().long(), crow)
    assert torch.equal(sync.gathered_pixel, torch.unique(pixels))
    assert torch.equal(sync.gathered_pixel[sync.gather.col_indices().long()], pixels)
    assert torch.equal(sync.gather.values(), values)


def test_dense_textures_keep_rows_and_fill_the_reference(scene):
    _, sync = scene
    rows = torch.randn(sync.num_rows, 2)
    reference = combine_reference(rows, sync.first_rows)
    dense = sync.to_dense(rows, reference)
    tm = sync.texel_map
    assert torch.equal(dense[tm.entry_keyframe, tm.entry_texel], rows)
    kept = torch.zeros(dense.shape[:2], dtype=torch.bool)
    kept[tm.entry_keyframe, tm.entry_texel] = True
    assert torch.equal(dense[~kept], reference.expand_as(dense)[~kept])
    assert 0 < sync.coverage() <= 1 and 0 <= sync.shared_pixel_fraction() < 1


def test_shared_background_x0_averages_the_views_that_see_background(scene):
    views, _ = scene
    mask = views.latent.mask
    x0 = torch.randn(3, 3, 2, 32, 32)
    background = (~mask).float()
    count = background.sum(0, keepdim=True)
    weights = torch.where(count > 0, background / count.clamp_min(1), 1.0 / 3)[:, :, None]
    expected = (x0 * weights).sum(0).permute(0, 2, 3, 1)
    mix = shared_background_mix(mask)
    assert torch.allclose(shared_background_x0(x0, mix), expected, atol=1e-6)
    assert torch.equal(shared_background_x0(channel_last(x0), mix), shared_background_x0(x0, mix))


def test_nearest_gather_takes_the_largest_bilinear_tap(scene):
    views, _ = scene
    nearest = build_texture_sync(views, 256, torch.arange(3), "nearest")
    tm = nearest.texel_map
    images = torch.randn(3, 3, 1, 32, 32)
    ours = nearest.aggregate(images, 0.0)
    rows = torch.searchsorted(tm.entries, tm.pair_keyframe * tm.layout.num_texels + tm.pair_texel)
    picked = tm.pair_taps.gather(1, tm.pair_tap_weights.argmax(1, keepdim=True))[:, 0]
    values = images.reshape(9, 1024)[tm.pair_view * 3 + tm.pair_keyframe, picked]
    expected = torch.zeros(nearest.num_rows).index_add_(0, rows, values) / torch.bincount(
        rows, minlength=nearest.num_rows
    ).clamp_min(1)
    seen = tm.visible_entries()
    assert torch.allclose(ours[seen, 0], expected[seen], atol=1e-5)
    with pytest.raises(ValueError):
        build_texture_sync(views, 256, torch.arange(3), "cubic")


def test_views_that_see_nothing_are_refused_with_the_fix():
    mesh = wobbling_sphere(2)
    views = render_views(mesh, ring_rig(2, distance=40.0), [0, 1], latent_size=2, compression=2)
    assert not bool(views.latent.mask.any())  # far away: the sphere falls between the pixel centres
    with pytest.raises(Tex4DInputError, match="resolution"):
        build_texture_sync(views, 16, torch.tensor([0, 1]))


@pytest.mark.parametrize("device", DEVICES)
def test_the_operators_move_to_a_device_and_give_the_cpus_values_there(scene, device):
    _, sync = scene
    moved = sync.to(torch.device(device))
    tensors = [value for value in vars(moved).values() if isinstance(value, torch.Tensor)]
    assert len(tensors) == 10 and all(tensor.device.type == device for tensor in tensors)  # the sparse gather too
    assert moved.texel_map is sync.texel_map  # the build's record stays on the CPU
    rows, images = torch.randn(sync.num_rows, 3), torch.randn(3, 3, 2, 32, 32)
    for background in (torch.randn(3, 32, 32, 3), torch.randn(3, 3, 32, 32, 3)):
        rendered = moved.render(rows.to(device), background.to(device))
        assert rendered.device.type == device
        assert torch.equal(rendered.cpu(), sync.render(rows, background))  # a gather: exact on any device
    aggregated = moved.aggregate(images.to(device), 3.0)
    assert aggregated.device.type == device
    assert torch.allclose(aggregated.cpu(), sync.aggregate(images, 3.0), rtol=0, atol=1e-5)
    reference = combine_reference(rows, sync.first_rows)
    dense = moved.to_dense(rows.to(device), combine_reference(rows.to(device), moved.first_rows))
    assert torch.equal(dense.cpu(), sync.to_dense(rows, reference))
    statistics = (sync.coverage(), sync.rows_read_by_several_views(), sync.shared_pixel_fraction())
    assert (moved.coverage(), moved.rows_read_by_several_views(), moved.shared_pixel_fraction()) == statistics
