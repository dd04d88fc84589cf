"""G-buffers of a mesh sequence: per view and keyframe, what every pixel's ray hits first.

The engine is open3d's RaycastingScene (Embree on the CPU, deterministic). Rays come from
CameraRig.rays(), so perspective and orthographic rigs follow the same OpenCV conventions
as CameraRig.project(): pixel (row i, column j) is the ray through (x, y) = (j + 0.5, i + 0.5).
One scene is built per keyframe and all views' rays are cast through it at once.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .. import host_hooks
from ..cpu_threads import one_torch_thread
from ..mesh import MeshSequence, vertex_normals
from .cameras import CameraRig
from .rendered_views import GBuffer

# Bytes each pixel of a G-buffer holds (see GBuffer's fields).
LEAN_BYTES_PER_PIXEL = 4 + 1  # depth float32, mask bool
FULL_BYTES_PER_PIXEL = LEAN_BYTES_PER_PIXEL + 12 + 4 + 8 + 12  # normals, cosine, face_ids, barycentrics
UV_BYTES_PER_PIXEL = 8
# Transient bytes per pixel of one keyframe (all views) while it is cast: the ray grids (origins,
# directions, both together: 48), depth terms (8), the gathered rays (24), open3d's answer (t_hit, ids,
# uvs, normals: 32), hit flags, box temporaries and allocator slack (48; 1 GB measured against this
# estimate's 1.1 GB for 7 x 24 views at 768); full buffers add the surface attributes' temporaries.
CAST_BYTES_PER_PIXEL = 48 + 8 + 24 + 32 + 48
SURFACE_BYTES_PER_PIXEL = 96


def estimate_gbuffer_bytes(num_views: int, num_keyframes: int, image_size: int, full: bool, with_uv: bool) -> int:
    """Peak bytes render_gbuffers needs: the finished buffers plus one keyframe's cast."""
    per_pixel = FULL_BYTES_PER_PIXEL + (UV_BYTES_PER_PIXEL if with_uv else 0) if full else LEAN_BYTES_PER_PIXEL
    transient = CAST_BYTES_PER_PIXEL + (SURFACE_BYTES_PER_PIXEL if full else 0)
    return num_views * image_size * image_size * (num_keyframes * per_pixel + transient)


def raycasting_scene(vertices: torch.Tensor, faces: torch.Tensor | np.ndarray):
    """An open3d ray-casting scene of one frame; faces as a torch tensor or a numpy array
    (a contiguous uint32 array, which open3d needs, is used without a copy)."""
    import open3d as o3d

    faces = faces.detach().cpu().numpy() if isinstance(faces, torch.Tensor) else faces
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(vertices.detach().cpu().numpy(), dtype=np.float32)),
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(faces, dtype=np.uint32)),
    )
    return scene


@dataclass(frozen=True)
class _RayBoxes:
    """Per view, the image rectangle of rays worth casting: (first row, first column, rows, columns).
    The cast holds the boxes' pixels view after view, each box row-major."""

    boxes: tuple[tuple[int, int, int, int], ...]

    def spans(self) -> Iterator[tuple[int, slice, slice, slice]]:
        """Per view: (view, its rows, its columns, its rays' span in the cast)."""
        start = 0
        for view, (row, col, rows, cols) in enumerate(self.boxes):
            yield view, slice(row, row + rows), slice(col, col + cols), slice(start, start + rows * cols)
            start += rows * cols

    def gather(self, values: torch.Tensor) -> torch.Tensor:
        """(V, H, W, C) per-pixel values -> (R, C) in cast order."""
        gathered = torch.empty(
            sum(rows * cols for _, _, rows, cols in self.boxes), values.shape[-1], dtype=values.dtype
        )
        for view, rows, cols, cast in self.spans():
            gathered[cast].view(rows.stop - rows.start, cols.stop - cols.start, -1).copy_(values[view, rows, cols])
        return gathered


def _ray_boxes(rig: CameraRig, points: torch.Tensor, size: int) -> _RayBoxes:
    """Each view's bounding box of the projected points, one pixel wider. Rays outside it cannot hit
    the mesh: a triangle in front of the camera projects to the triangle of its projected corners.
    A view that has points at or behind its camera plane keeps every pixel."""
    xy, depth = rig.project(points, size)  # (V, P, 2), (V, P)
    first = torch.floor(xy.amin(1) - 1.5).long().clamp(0, size - 1)
    last = torch.ceil(xy.amax(1) + 0.5).long().clamp(0, size - 1)
    if rig.projection == "perspective":
        behind = depth.amin(1) <= 1e-6
        first[behind], last[behind] = 0, size - 1
    return _RayBoxes(
        tuple((y0, x0, y1 - y0 + 1, x1 - x0 + 1) for (x0, y0), (x1, y1) in zip(first.tolist(), last.tolist()))
    )


def _interpolate(per_vertex: torch.Tensor, corners: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """(N, C) vertex values at (P, 3) triangle corners with (P, 3) barycentric weights -> (P, C)."""
    at_corners = per_vertex.index_select(0, corners.reshape(-1)).view(*corners.shape, per_vertex.shape[-1])
    return torch.bmm(weights[:, None, :], at_corners)[:, 0]


def _surface_at_hits(
    hit: dict,
    hit_rays: torch.Tensor,
    vertices: torch.Tensor,
    faces: torch.Tensor,
    towards_camera: torch.Tensor,
    uvs: torch.Tensor | None,
):
    """Face ids, barycentrics, camera-facing interpolated normals, cosines and (when `uvs`) UVs at the hits.
    Gathers use index_select and bmm: on the CPU several times faster than fancy indexing and sums."""
    hit_faces = torch.from_numpy(hit["primitive_ids"].numpy().astype(np.int64)).index_select(0, hit_rays)
    hit_uv = torch.from_numpy(hit["primitive_uvs"].numpy()).index_select(0, hit_rays)
    weights = torch.stack([1 - hit_uv[:, 0] - hit_uv[:, 1], hit_uv[:, 0], hit_uv[:, 1]], dim=-1)
    corners = faces.index_select(0, hit_faces)  # (P, 3)
    smooth = _interpolate(vertex_normals(vertices, faces), corners, weights)
    length = smooth.norm(dim=-1, keepdim=True)
    # Where the interpolated normal vanishes (opposite normals meeting), use the face's own.
    geometric = torch.from_numpy(hit["primitive_normals"].numpy()).index_select(0, hit_rays)
    normal = torch.where(length > 1e-6, smooth / length.clamp_min(1e-30), geometric)
    facing = (normal * towards_camera).sum(-1)
    normal = torch.where(facing[:, None] < 0, -normal, normal)
    uv = _interpolate(uvs, corners, weights) if uvs is not None else None
    return hit_faces, weights, normal, facing.abs().clamp(0, 1), uv


@dataclass(frozen=True)
class _Cast:
    """One frame's rays through its scene: the rays cast (box by box), their hits and open3d's answer."""

    boxes: _RayBoxes
    rays: torch.Tensor  # (R, 6) origins and directions, in cast order
    t_hit: torch.Tensor  # (R,) ray parameter of the hit, inf where the ray misses
    hits: torch.Tensor  # (R,) bool
    answer: dict  # open3d's cast_rays result (primitive ids, barycentrics, face normals)


class _RayCaster:
    """The rays of every camera of a rig at one image size, cast frame after frame through each
    frame's own scene, only inside the box around the frame's projection."""

    def __init__(self, mesh: MeshSequence, rig: CameraRig, image_size: int):
        self.rig, self.size = rig, int(image_size)
        self.faces = mesh.faces.detach().cpu().long()
        self.faces_uint32 = np.ascontiguousarray(self.faces.numpy(), dtype=np.uint32)
        self.used_vertices = torch.zeros(mesh.num_vertices, dtype=torch.bool)
        self.used_vertices[self.faces.reshape(-1)] = True
        origins, directions = rig.rays(self.size)  # (V, H, W, 3)
        self.rays = torch.cat([origins, directions], dim=-1)
        forward = rig.rotations()[:, 2][:, None, None]
        # camera z of origin + t * direction = depth_offset + t * depth_rate
        self.depth_offset = ((origins - rig.positions()[:, None, None]) * forward).sum(-1)
        self.depth_rate = (directions * forward).sum(-1)

    def cast(self, vertices: torch.Tensor) -> _Cast:
        import open3d as o3d

        boxes = _ray_boxes(self.rig, vertices[self.used_vertices], self.size)
        rays = boxes.gather(self.rays)
        answer = raycasting_scene(vertices, self.faces_uint32).cast_rays(o3d.core.Tensor.from_numpy(rays.numpy()))
        t_hit = torch.from_numpy(answer["t_hit"].numpy())
        return _Cast(boxes, rays, t_hit, torch.isfinite(t_hit), answer)


@dataclass(frozen=True)
class SurfaceHits:
    """What one frame's rays hit, one row per hit pixel, pixels in order (view, row, column)."""

    pixels: torch.Tensor  # (P,) int64 index of each hit pixel among the (V, H, W) pixels, flattened, increasing
    normals: torch.Tensor  # (P, 3) float32 interpolated unit normals, turned to face the camera
    uv: torch.Tensor | None  # (P, 2) float32 interpolated UVs, when the mesh has them


class SurfaceCaster:
    """What every camera of a rig sees of a mesh sequence, frame by frame, at the hit pixels only: the
    sparse form of a full G-buffer's normals and UVs, for work that needs no full buffer (the
    preview). The rays are built once; frames may be cast from several threads at once (open3d
    releases the GIL while it casts)."""

    def __init__(self, mesh: MeshSequence, rig: CameraRig, image_size: int):
        self.mesh = mesh
        with one_torch_thread():  # the rays of every pixel: a few large ops
            self._caster = _RayCaster(mesh, rig, image_size)
        size = self._caster.size
        self._pixel_ids = torch.arange(rig.num_views * size * size).view(rig.num_views, size, size, 1)
        self._uvs = mesh.uvs.detach().cpu().float() if mesh.uvs is not None else None

    def hits(self, frame: int) -> SurfaceHits:
        vertices = self.mesh.vertices[int(frame)].detach().cpu().float()
        cast = self._caster.cast(vertices)
        hit_rays = cast.hits.nonzero()[:, 0]
        towards_camera = -cast.rays[:, 3:].index_select(0, hit_rays)
        _, _, normals, _, uv = _surface_at_hits(
            cast.answer, hit_rays, vertices, self._caster.faces, towards_camera, self._uvs
        )
        # The cast holds the views in order and each box row-major: its hits come in pixel order.
        return SurfaceHits(cast.boxes.gather(self._pixel_ids)[:, 0].index_select(0, hit_rays), normals, uv)


def render_gbuffers(
    mesh: MeshSequence,
    rig: CameraRig,
    keyframes: Sequence[int] | torch.Tensor,
    image_size: int,
    full: bool = True,
    device: torch.device | str = "cpu",
) -> GBuffer:
    """G-buffers (V, K, H, W, ...) of `mesh` at frames `keyframes` seen by every camera of `rig`.

    full=False gives depth and mask only (the lean buffer for the RGB resolution). With
    full=True also normals (the keyframe's interpolated vertex normals, turned to face the
    camera), cosine, face ids, barycentrics, and uv when the mesh has UVs.
    """
    frames = [int(k) for k in (keyframes.tolist() if isinstance(keyframes, torch.Tensor) else keyframes)]
    if not frames:
        raise ValueError("render_gbuffers needs at least one keyframe")
    num_views, num_keyframes, size = rig.num_views, len(frames), int(image_size)
    with one_torch_thread():  # the rays of every pixel: a few large ops
        caster = _RayCaster(mesh, rig, size)

    shape = (num_views, num_keyframes, size, size)
    depth = torch.zeros(shape, dtype=torch.float32)
    mask = torch.zeros(shape, dtype=torch.bool)
    surface_outputs = {}  # in _surface_at_hits' order
    if full:
        surface_outputs = dict(
            face_ids=torch.full(shape, -1, dtype=torch.int64),
            barycentrics=torch.zeros(shape + (3,), dtype=torch.float32),
            normals=torch.zeros(shape + (3,), dtype=torch.float32),
            cosine=torch.zeros(shape, dtype=torch.float32),
            uv=torch.zeros(shape + (2,), dtype=torch.float32) if mesh.uvs is not None else None,
        )

    uvs = mesh.uvs.detach().cpu().float() if mesh.uvs is not None else None
    # one torch thread: the per-keyframe torch work is small gathers beside the ray caster's own threads
    with host_hooks.progress(num_keyframes, "G-buffers") as progress, one_torch_thread():
        for k, frame in enumerate(frames):
            host_hooks.check_interrupted()
            frame_vertices = mesh.vertices[frame].detach().cpu().float()
            cast = caster.cast(frame_vertices)
            # Box by box, dense writes: far cheaper than scattering every hit to its pixel.
            for view, rows, cols, span in cast.boxes.spans():
                box_hits = cast.hits[span].view(rows.stop - rows.start, -1)
                mask[view, k, rows, cols] = box_hits
                depth[view, k, rows, cols] = torch.where(
                    box_hits,
                    caster.depth_offset[view, rows, cols]
                    + cast.t_hit[span].view_as(box_hits) * caster.depth_rate[view, rows, cols],
                    0.0,
                )
            if full:
                hit_rays = cast.hits.nonzero()[:, 0]
                surface = _surface_at_hits(
                    cast.answer,
                    hit_rays,
                    frame_vertices,
                    caster.faces,
                    -cast.rays[:, 3:].index_select(0, hit_rays),
                    uvs,
                )
                # The cast holds the views in order and each box row-major, so the hits come in
                # the order of the keyframe's mask pixels.
                hit_pixels = mask[:, k].nonzero(as_tuple=True)
                for output, values in zip(surface_outputs.values(), surface):
                    if output is not None and values is not None:  # uv: both None without mesh UVs
                        output[:, k].index_put_(hit_pixels, values)
            progress.update(k + 1)

    depth, mask = depth.to(device), mask.to(device)
    surface = {name: None if tensor is None else tensor.to(device) for name, tensor in surface_outputs.items()}
    return GBuffer(image_size=size, depth=depth, mask=mask, **surface)
