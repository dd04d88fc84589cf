import math

import pytest
import torch
import trimesh

from tex4d_core.mesh.mesh_sequence import MeshSequence
from tex4d_core.views.cameras import CameraRig, framed_rig
from tex4d_core.views.depth_image import depth_images
from tex4d_core.views.gbuffer import SurfaceCaster, estimate_gbuffer_bytes, render_gbuffers


def sequence(vertex_frames, faces, uvs=None) -> MeshSequence:
    vertices = torch.stack([torch.as_tensor(v, dtype=torch.float32) for v in vertex_frames])
    frames = vertices.shape[0]
    return MeshSequence(
        vertices=vertices,
        faces=torch.as_tensor(faces, dtype=torch.int64),
        fps=24.0,
        frame_times=torch.arange(frames, dtype=torch.float64) / 24.0,
        name="test",
        uvs=None if uvs is None else torch.as_tensor(uvs, dtype=torch.float32),
    )


def quad(x0, x1, y0, y1, z):
    """Two counter-clockwise triangles (seen from +z) covering [x0, x1] x [y0, y1] at height z."""
    vertices = [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]
    return vertices, [[0, 1, 2], [0, 2, 3]]


def plane_with_square():
    """A large wall at z = 0 and a small square nearer the +z camera, in the world's upper right."""
    wall_v, wall_f = quad(-5, 5, -5, 5, 0.0)
    square_v, square_f = quad(0.3, 0.6, 0.3, 0.6, 0.5)
    faces = wall_f + [[a + 4, b + 4, c + 4] for a, b, c in square_f]
    return sequence([wall_v + square_v], faces)


def front_camera(projection: str) -> CameraRig:
    return CameraRig((0.0,), (0.0,), (3.0,), projection=projection, fov_deg=40.0, ortho_half_extent=1.0)


def pixel_centres(size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(H, W) continuous x and y of every pixel centre."""
    centres = torch.arange(size, dtype=torch.float64) + 0.5
    y, x = torch.meshgrid(centres, centres, indexing="ij")
    return x, y


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_fronto_parallel_plane_and_square_in_the_upper_right(projection):
    size = 64
    rig = front_camera(projection)
    g = render_gbuffers(plane_with_square(), rig, [0], size)
    depth, mask = g.depth[0, 0].double(), g.mask[0, 0]
    assert mask.all(), "the wall fills the whole image"
    on_square = (depth - 2.5).abs() < 1e-4
    on_wall = (depth - 3.0).abs() < 1e-4
    assert (on_square | on_wall).all(), "camera-space z is constant on fronto-parallel planes"

    # Where each pixel centre's ray meets the plane z = 0.5 (camera z = 2.5), independently of rays().
    x, y = pixel_centres(size)
    c = size / 2
    if projection == "perspective":
        f = (size / 2) / math.tan(math.radians(40.0) / 2)
        world_x, world_y = (x - c) / f * 2.5, -(y - c) / f * 2.5
    else:
        world_x, world_y = (x - c) / c * 1.0, -(y - c) / c * 1.0
    expected = (world_x > 0.3) & (world_x < 0.6) & (world_y > 0.3) & (world_y < 0.6)
    assert expected.sum() > 4
    assert torch.equal(on_square, expected)
    rows, cols = on_square.nonzero(as_tuple=True)
    assert rows.max() < size / 2 and cols.min() > size / 2, "upper right: small rows, large columns"


def projected_silhouette(mesh: MeshSequence, rig: CameraRig, size: int, edge_margin: float):
    """Per view: pixel centres inside some projected triangle, and those within edge_margin pixels of
    a projected edge (where ray casting and this test may legitimately disagree)."""
    xy, _ = rig.project(mesh.vertices[0], size)  # (V, N, 2)
    x, y = pixel_centres(size)
    points = torch.stack([x, y], -1).reshape(-1, 2)  # (P, 2)
    inside = torch.zeros(rig.num_views, points.shape[0], dtype=torch.bool)
    near_edge = torch.zeros_like(inside)
    for v in range(rig.num_views):
        tri = xy[v].double()[mesh.faces]  # (M, 3, 2)
        for i in range(3):
            a, b = tri[:, i], tri[:, (i + 1) % 3]
            edge = b - a
            t = (((points[:, None] - a) * edge).sum(-1) / (edge * edge).sum(-1).clamp_min(1e-12)).clamp(0, 1)
            distance = (points[:, None] - (a + t[..., None] * edge)).norm(dim=-1)
            near_edge[v] |= (distance < edge_margin).any(1)
        cross = []
        for i in range(3):
            a, b = tri[:, i], tri[:, (i + 1) % 3]
            rel = points[:, None] - a
            cross.append((b - a)[..., 0] * rel[..., 1] - (b - a)[..., 1] * rel[..., 0])
        cross = torch.stack(cross, -1)
        inside[v] = ((cross > 0).all(-1) | (cross < 0).all(-1)).any(1)
    return inside.reshape(-1, size, size), near_edge.reshape(-1, size, size)


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_mask_matches_projected_triangles(projection):
    shape = trimesh.creation.icosphere(subdivisions=1)
    vertices = torch.tensor(shape.vertices) * torch.tensor([1.0, 0.6, 0.8]) + torch.tensor([0.2, 0.0, 0.0])
    mesh = sequence([vertices], shape.faces)
    rig = framed_rig(
        mesh.vertices, azimuths_deg=(0.0, 50.0, 180.0), elevations_deg=(0.0, 20.0, -40.0), projection=projection
    )
    size = 48
    g = render_gbuffers(mesh, rig, [0], size, full=False)
    inside, near_edge = projected_silhouette(mesh, rig, size, edge_margin=1e-3)
    mask = g.mask[:, 0]
    assert mask.any(1).any(1).all()
    assert torch.equal(mask[~near_edge], inside[~near_edge])


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_barycentrics_reproduce_the_hit_points(projection):
    shape = trimesh.creation.torus(major_radius=0.7, minor_radius=0.25)
    frames = [shape.vertices, shape.vertices * 0.9 + [0.1, 0.2, 0.0]]
    mesh = sequence(frames, shape.faces)
    rig = framed_rig(mesh.vertices, projection=projection)
    size = 32
    g = render_gbuffers(mesh, rig, [0, 1], size)
    origins, directions = rig.rays(size)
    for k in range(2):
        m = g.mask[:, k]
        corners = mesh.vertices[k][mesh.faces[g.face_ids[:, k][m]]]  # (P, 3, 3)
        points = (g.barycentrics[:, k][m][..., None] * corners).sum(1)
        assert torch.allclose(g.barycentrics[:, k][m].sum(-1), torch.ones(()), atol=1e-5)
        assert (g.barycentrics[:, k][m] >= -1e-5).all()
        # on the pixel's ray ...
        offset = points - origins[m]
        along = (offset * directions[m]).sum(-1, keepdim=True)
        assert (offset - along * directions[m]).norm(dim=-1).max() < 1e-4
        # ... at the stored camera-space depth
        view_of_pixel = torch.arange(rig.num_views)[:, None, None].expand(-1, size, size)[m]
        cam = torch.einsum("pij,pj->pi", rig.world_to_camera()[view_of_pixel][:, :3, :3], points)
        cam = cam + rig.world_to_camera()[view_of_pixel][:, :3, 3]
        assert torch.allclose(cam[:, 2], g.depth[:, k][m], atol=1e-4)
    assert (g.face_ids[~g.mask] == -1).all() and (g.depth[~g.mask] == 0).all()


def test_normals_face_the_camera_and_cosine_matches():
    shape = trimesh.creation.icosphere(subdivisions=4)
    mesh = sequence([shape.vertices], shape.faces)
    rig = framed_rig(mesh.vertices)
    g = render_gbuffers(mesh, rig, [0], 48)
    m = g.mask[:, 0]
    normals = g.normals[:, 0][m]
    assert torch.allclose(normals.norm(dim=-1), torch.ones(()), atol=1e-4)
    _, directions = rig.rays(48)
    assert torch.allclose(g.cosine[:, 0][m], -(normals * directions[m]).sum(-1), atol=1e-5)
    assert (g.cosine >= 0).all() and (g.cosine <= 1).all()
    # a sphere's smooth normal is its radial direction
    corners = mesh.vertices[0][mesh.faces[g.face_ids[:, 0][m]]]
    radial = (g.barycentrics[:, 0][m][..., None] * corners).sum(1)
    radial = radial / radial.norm(dim=-1, keepdim=True)
    assert (normals * radial).sum(-1).min() > 0.999
    assert (g.normals[:, 0][~m] == 0).all()


def test_inside_of_an_open_surface_gets_normals_turned_to_the_camera():
    vertices, faces = quad(-1, 1, -1, 1, 0.0)  # front faces +z
    mesh = sequence([vertices], faces)
    rig = CameraRig((180.0,), (0.0,), (3.0,))  # looks at its back side
    g = render_gbuffers(mesh, rig, [0], 16)
    m = g.mask[0, 0]
    assert m.any()
    assert torch.allclose(g.normals[0, 0][m], torch.tensor([0.0, 0.0, -1.0]), atol=1e-6)


def test_uv_interpolates_the_vertex_uvs():
    shape = trimesh.creation.icosphere(subdivisions=2)
    vertices = torch.tensor(shape.vertices, dtype=torch.float32)
    uvs = (vertices[:, :2] + 1) / 2  # a linear function of position: interpolation is exact
    mesh = sequence([vertices], shape.faces, uvs=uvs)
    rig = framed_rig(mesh.vertices)
    g = render_gbuffers(mesh, rig, [0], 32)
    m = g.mask[:, 0]
    corners = mesh.vertices[0][mesh.faces[g.face_ids[:, 0][m]]]
    points = (g.barycentrics[:, 0][m][..., None] * corners).sum(1)
    assert torch.allclose(g.uv[:, 0][m], (points[:, :2] + 1) / 2, atol=1e-5)
    assert (g.uv[:, 0][~m] == 0).all()


def test_lean_buffer_matches_full_and_rendering_is_deterministic():
    shape = trimesh.creation.icosphere(subdivisions=3)
    frames = [shape.vertices + [0.1 * i, 0.0, 0.0] for i in range(4)]
    mesh = sequence(frames, shape.faces)
    rig = framed_rig(mesh.vertices)
    full = render_gbuffers(mesh, rig, [0, 3], 40)
    lean = render_gbuffers(mesh, rig, torch.tensor([0, 3]), 40, full=False)
    again = render_gbuffers(mesh, rig, [0, 3], 40)
    assert lean.normals is None and lean.face_ids is None and lean.uv is None
    assert lean.depth.dtype == torch.float32 and lean.mask.dtype == torch.bool
    assert lean.depth.shape == (7, 2, 40, 40)
    assert torch.equal(lean.depth, full.depth) and torch.equal(lean.mask, full.mask)
    assert torch.equal(again.face_ids, full.face_ids) and torch.equal(again.barycentrics, full.barycentrics)
    assert not torch.equal(full.mask[:, 0], full.mask[:, 1]), "the keyframes differ"


def test_surface_hits_are_the_full_buffers_hit_pixels():
    shape = trimesh.creation.icosphere(subdivisions=3)
    vertices = torch.tensor(shape.vertices, dtype=torch.float32)
    frames = [vertices * torch.tensor([1.0 + 0.2 * i, 1.0, 1.0]) for i in range(3)]  # each frame wider
    mesh = sequence(frames, shape.faces, uvs=(vertices[:, :2] + 1) / 2)
    rig = framed_rig(mesh.vertices, (0.0, 90.0, 200.0), (0.0, 10.0, -30.0))
    full = render_gbuffers(mesh, rig, [2, 0], 40)
    caster = SurfaceCaster(mesh, rig, 40)
    for k, hits in enumerate(map(caster.hits, [2, 0])):
        mask = full.mask[:, k].reshape(-1)
        assert torch.equal(hits.pixels, mask.nonzero()[:, 0])
        assert torch.equal(hits.normals, full.normals[:, k].reshape(-1, 3)[mask])
        assert torch.equal(hits.uv, full.uv[:, k].reshape(-1, 2)[mask])
    assert not torch.equal(full.mask[:, 0], full.mask[:, 1]), "the frames differ"


def test_memory_estimate_covers_the_buffers():
    shape = trimesh.creation.icosphere(subdivisions=2)
    mesh = sequence([shape.vertices], shape.faces, uvs=torch.zeros(len(shape.vertices), 2))
    rig = framed_rig(mesh.vertices)
    g = render_gbuffers(mesh, rig, [0], 24)
    stored = sum(
        t.nelement() * t.element_size()
        for t in (g.depth, g.mask, g.normals, g.cosine, g.face_ids, g.barycentrics, g.uv)
    )
    assert stored <= estimate_gbuffer_bytes(7, 1, 24, full=True, with_uv=True)
    assert estimate_gbuffer_bytes(7, 24, 768, full=False, with_uv=False) < estimate_gbuffer_bytes(
        7, 24, 768, full=True, with_uv=False
    )


def test_depth_images_convention():
    # view 0 sees the object approach over two keyframes; view 1 sees a flat object
    depth = torch.zeros(2, 2, 4, 4)
    mask = torch.zeros(2, 2, 4, 4, dtype=torch.bool)
    depth[0, 0, 1, 1], depth[0, 0, 1, 2] = 4.0, 2.0  # keyframe 0: far 4, near 2
    depth[0, 1, 1, 1] = 1.0  # keyframe 1: nearer still
    depth[1, :, 2, 2] = 3.0
    mask = depth > 0
    image = depth_images(depth, mask, far_level=0.1)
    assert image.shape == (4, 4, 4, 3) and image.dtype == torch.float32
    assert torch.equal(image[..., 0], image[..., 2])
    # normalised over all keyframes of view 0: inverse depths 0.25, 0.5, 1
    assert image[0, 1, 1, 0] == pytest.approx(0.1)
    assert image[0, 1, 2, 0] == pytest.approx(0.1 + 0.9 * (0.5 - 0.25) / 0.75)
    assert image[1, 1, 1, 0] == pytest.approx(1.0)  # index 1 = view 0, keyframe 1 (view-major)
    assert image[2, 2, 2, 0] == pytest.approx(1.0) and image[3, 2, 2, 0] == pytest.approx(1.0)
    assert (image[~mask.reshape(4, 4, 4)] == 0).all()
    assert image.stride(-1) == 0  # one grey channel shown three times: a third of the memory


def test_camera_inside_a_closed_box_sees_a_wall_through_every_pixel():
    # Corners behind the camera make projected bounding boxes meaningless: every ray must be cast.
    box = trimesh.creation.box(extents=(4.0, 4.0, 4.0))
    mesh = sequence([box.vertices], box.faces)
    rig = CameraRig((0.0, 90.0), (0.0, 30.0), (1.0, 1.0), fov_deg=90.0)
    g = render_gbuffers(mesh, rig, [0], 24)
    assert g.mask.all()
    assert (g.depth > 0).all() and (g.normals.norm(dim=-1) > 0.99).all()


def test_a_keyframe_that_no_pixel_hits_gives_empty_full_buffers():
    # a sliver between the pixel centres of a 2 x 2 image: every ray misses it
    vertices, faces = quad(0.05, 0.1, 0.05, 0.1, 0.0)
    mesh = sequence([vertices], faces, uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])
    buffer = render_gbuffers(mesh, front_camera("orthographic"), torch.tensor([0]), 2, full=True)
    assert not bool(buffer.mask.any())
    assert bool((buffer.face_ids == -1).all()) and buffer.uv is not None and bool((buffer.uv == 0).all())
