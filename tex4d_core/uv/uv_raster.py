"""Which texels of a square UV texture lie on the mesh, and where each one sits on the surface.

Texture convention (the same as MeshSequence): texel (row, col) of an S x S texture covers
u in [col/S, (col+1)/S] and v in [1 - (row+1)/S, 1 - row/S]; row 0 is v = 1 (the top).
In continuous texel coordinates x = u * S, y = (1 - v) * S a texel is the unit square
[col, col+1] x [row, row+1]. A UV outside [0, 1] is looked up in the nearest border texel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..cpu_threads import kernel_module
from ..errors import Tex4DInputError
from ..mesh import MeshSequence, vertex_normals

# A UV this close to a texel (in texels) counts as touching it: the per-pixel UVs the
# G-buffer interpolates in float32 may stray from their triangle by ~1e-3 texels.
TOUCH_TOLERANCE_TEXELS = 0.01
# Vertices closer than this fraction of the mesh's extent share one normal.
WELD_TOLERANCE = 1e-6
# Candidate (face, texel) pairs tested per batch, which bounds the rasteriser's memory (~0.5 GB).
CANDIDATES_PER_BATCH = 2_000_000


@dataclass(frozen=True, eq=False)
class TexelLayout:
    """The texels of a square UV texture that lie on the mesh's charts, in a compact order."""

    texture_size: int  # S
    texel_index: torch.Tensor  # (T,) int64 flat index row * S + col; row 0 is v = 1 (top), col 0 is u = 0
    face_ids: torch.Tensor  # (T,) int64 face each texel lies on
    barycentrics: torch.Tensor  # (T, 3) float32 weights of that face's vertices at the texel centre
    lookup: torch.Tensor  # (S*S,) int64: compact id of a flat texel, -1 off the charts
    faces: torch.Tensor  # (M, 3) int64 the mesh's faces (positions() and normals() need them)

    @property
    def num_texels(self) -> int:
        return int(self.texel_index.shape[0])

    def positions(self, vertices: torch.Tensor, texels: torch.Tensor | None = None) -> torch.Tensor:
        """(N, 3) vertex positions of one frame -> (T, 3) surface points of the texels, or
        (n, 3) of the compact ids `texels` only."""
        return self._interpolate(vertices, *self._sample_points(texels))

    def normals(
        self, vertices: torch.Tensor, texels: torch.Tensor | None = None, vertex_normals: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(N, 3) -> (T, 3) unit normals: area-weighted vertex normals interpolated at the texels,
        or (n, 3) at the compact ids `texels` only. `vertex_normals` may pass this frame's
        welded_vertex_normals(vertices), when the caller asks for several sets of texels.

        Where the interpolated normal vanishes, the face's own normal is used.
        """
        smooth_per_vertex = self.welded_vertex_normals(vertices) if vertex_normals is None else vertex_normals
        face_ids, barycentrics = self._sample_points(texels)
        chosen = self._interpolate(smooth_per_vertex, face_ids, barycentrics)
        vanished = (~(chosen.norm(dim=-1) > 1e-6)).nonzero()[:, 0]
        if vanished.numel():
            corners = vertices[self.faces[face_ids[vanished]]]
            chosen[vanished] = torch.linalg.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = chosen.norm(dim=-1, keepdim=True)
        return torch.where(length > 0, chosen / length.clamp_min(1e-30), 0.0)

    def welded_vertex_normals(self, vertices: torch.Tensor) -> torch.Tensor:
        """(N, 3) -> (N, 3) area-weighted vertex normals (not normalised) in which vertices at the
        same position (split by a UV seam, or a pole) share one normal, so the cosine weights do
        not jump across seams."""
        extent = float((vertices.amax(0) - vertices.amin(0)).max()) if vertices.numel() else 0.0
        quantised = torch.round(vertices.double() / max(extent * WELD_TOLERANCE, 1e-30)).long()
        # Each coordinate spans at most 1 / WELD_TOLERANCE quanta from its minimum (< 2^21): packed
        # into one int64 in (x, y, z) order, the positions sort and group as rows would, and a flat
        # unique is 25x faster than one over rows.
        offsets = quantised - quantised.amin(0)
        packed = (offsets[:, 0] << 42) | (offsets[:, 1] << 21) | offsets[:, 2]
        _, vertex_of_position = torch.unique(packed, return_inverse=True)
        representative = torch.zeros(int(vertex_of_position.max()) + 1, 3, dtype=vertices.dtype)
        representative[vertex_of_position] = vertices
        return vertex_normals(representative, vertex_of_position[self.faces])[vertex_of_position]

    def _sample_points(self, texels: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        if texels is None:
            return self.face_ids, self.barycentrics
        return self.face_ids.index_select(0, texels), self.barycentrics.index_select(0, texels)

    def _interpolate(
        self, per_vertex: torch.Tensor, face_ids: torch.Tensor, barycentrics: torch.Tensor
    ) -> torch.Tensor:
        """(N, C) per-vertex values -> (n, C) at the points (face_ids, barycentrics), corner by
        corner (gathering whole (n, 3, C) corner tables was 3x slower)."""
        corners = self.faces.index_select(0, face_ids)
        weights = barycentrics.to(per_vertex)
        values = per_vertex.index_select(0, corners[:, 0]) * weights[:, 0:1]
        values += per_vertex.index_select(0, corners[:, 1]) * weights[:, 1:2]
        values += per_vertex.index_select(0, corners[:, 2]) * weights[:, 2:3]
        return values

    def to_image(self, values: torch.Tensor, fill: float = 0.0) -> torch.Tensor:
        """(T, C) texel values -> (S, S, C) texture image, `fill` off the charts."""
        size = self.texture_size
        image = values.new_full((size * size, values.shape[-1]), fill)
        image[self.texel_index] = values
        return image.reshape(size, size, values.shape[-1])

    def from_image(self, image: torch.Tensor) -> torch.Tensor:
        """(S, S, C) texture image -> (T, C) values of the layout's texels."""
        size = self.texture_size
        if image.shape[:2] != (size, size):
            raise ValueError(f"expected a {size}x{size} texture image, got {tuple(image.shape)}")
        return image.reshape(size * size, -1)[self.texel_index]

    def subset(self, compact_ids: torch.Tensor) -> TexelLayout:
        """The layout restricted to the texels `compact_ids` (unique), in that order: texel i of
        the result is texel compact_ids[i] of this layout."""
        ids = compact_ids.long()
        if ids.numel() != torch.unique(ids).numel():
            raise ValueError("subset() needs unique compact texel ids")
        texel_index = self.texel_index[ids]
        lookup = torch.full_like(self.lookup, -1)
        lookup[texel_index] = torch.arange(ids.numel(), dtype=torch.int64)
        return TexelLayout(
            texture_size=self.texture_size,
            texel_index=texel_index,
            face_ids=self.face_ids[ids],
            barycentrics=self.barycentrics[ids],
            lookup=lookup,
            faces=self.faces,
        )


def nearest_texel_of_uv(uv: torch.Tensor, texture_size: int) -> torch.Tensor:
    """(..., 2) UV -> (...,) flat texel index, the lookup used to render noisy latents."""
    size = int(texture_size)
    col = torch.floor(uv[..., 0] * size).clamp(0, size - 1).long()
    row = torch.floor((1 - uv[..., 1]) * size).clamp(0, size - 1).long()
    return row * size + col


def rasterize_uv_layout(mesh: MeshSequence, texture_size: int) -> TexelLayout:
    """Conservative: every texel that the nearest-texel lookup of any pixel UV can reach
    (floor((1-v)*S), floor(u*S)) is included, with the face/barycentrics of the nearest surface point.

    A texel is included when its square touches a UV triangle (the border texels' squares reach
    to infinity, as the lookup clamps). Its face is the triangle nearest to the texel centre
    (distance 0 when the centre is inside; ties go to the lowest face id) and its barycentrics
    are those of that triangle's point nearest to the centre, so they always lie in the face.
    """
    if mesh.uvs is None:
        raise Tex4DInputError("mesh_sequence", "the mesh has no UV coordinates.", "Run UnwrapUV on it first.")
    size = int(texture_size)
    if size < 1:
        raise Tex4DInputError("texture_size", f"must be at least 1, got {size}.", "Use a texture size such as 1024.")
    if mesh.num_faces == 0:
        raise Tex4DInputError("mesh_sequence", "the mesh has no faces.", "Load a mesh with at least one triangle.")
    faces = mesh.faces.detach().cpu().long()
    uv = mesh.uvs.detach().cpu().double()
    if not torch.isfinite(uv).all():
        raise Tex4DInputError(
            "mesh_sequence", "some UV coordinates are NaN or infinite.", "Unwrap the mesh again with UnwrapUV."
        )
    # Continuous texel coordinates of every face corner, (M, 3) each.
    corner_x = (uv[:, 0] * size)[faces]
    corner_y = ((1 - uv[:, 1]) * size)[faces]

    best_key = torch.full((size * size,), _NO_FACE, dtype=torch.int64)
    best_face = torch.zeros(size * size, dtype=torch.int64)
    best_weights = torch.zeros(size * size, 3, dtype=torch.float32)
    kernel = _layout_kernel()
    if kernel is not None:
        kernel.nearest_faces(
            corner_x.contiguous().numpy(),
            corner_y.contiguous().numpy(),
            size,
            TOUCH_TOLERANCE_TEXELS,
            _DISTANCE_QUANTUM,
            float(_MAX_QUANTA),
            _FACE_BITS,
            best_key.numpy(),
            best_face.numpy(),
            best_weights.numpy(),
        )
    else:
        _nearest_faces_torch(corner_x, corner_y, size, best_key, best_face, best_weights)

    texel_index = (best_key != _NO_FACE).nonzero()[:, 0]
    lookup = torch.full((size * size,), -1, dtype=torch.int64)
    lookup[texel_index] = torch.arange(texel_index.numel(), dtype=torch.int64)
    return TexelLayout(
        texture_size=size,
        texel_index=texel_index,
        face_ids=best_face[texel_index],
        barycentrics=best_weights[texel_index],
        lookup=lookup,
        faces=faces,
    )


# The choice of face per texel minimises key = quantised distance << _FACE_BITS | face id.
_FACE_BITS = 36
_DISTANCE_QUANTUM = 1e-6  # texels
# Saturating the distance (at 67 texels, reached only by UVs far outside the texture) keeps the key in range.
_MAX_QUANTA = 2 ** (62 - _FACE_BITS)
_NO_FACE = torch.iinfo(torch.int64).max


def _layout_kernel():
    """The uv.layout_kernel module, or None where numba cannot be loaded (the torch form then runs)."""
    return kernel_module("uv.layout_kernel")


def _nearest_faces_torch(corner_x, corner_y, size: int, best_key, best_face, best_weights) -> None:
    """layout_kernel.nearest_faces as torch ops, over batches of (face, texel) candidates."""
    face, row, col0, col1 = _row_spans(corner_x, corner_y, size)
    for span in _batches(col1 - col0 + 1):
        texel, texel_face, key, weights = _touching_texels(
            corner_x, corner_y, face[span], row[span], col0[span], col1[span], size
        )
        best_key.scatter_reduce_(0, texel, key, reduce="amin")
        won = key == best_key[texel]
        best_face[texel[won]] = texel_face[won]
        best_weights[texel[won]] = weights[won]


def _row_spans(corner_x: torch.Tensor, corner_y: torch.Tensor, size: int):
    """For every texel row a triangle reaches: (face, row, first col, last col) of the texels the
    triangle touches in that row. The triangle's part inside the row's strip is convex and the
    texels span the strip's full height, so the touched columns are exactly those overlapping
    the x-extent of the triangle's edges clipped to the strip."""
    slack = TOUCH_TOLERANCE_TEXELS
    first_row = torch.floor(corner_y.amin(1) - slack).clamp(0, size - 1).long()
    last_row = torch.floor(corner_y.amax(1) + slack).clamp(0, size - 1).long()
    counts = last_row - first_row + 1
    face = torch.repeat_interleave(torch.arange(corner_x.shape[0]), counts)
    row = (
        first_row[face]
        + torch.arange(int(counts.sum()))
        - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
    )
    # The border rows own everything beyond the texture's edge, because the lookup clamps.
    strip_low = torch.where(row == 0, -torch.inf, row.double() - slack)
    strip_high = torch.where(row == size - 1, torch.inf, row.double() + 1 + slack)

    x_min = torch.full(row.shape, torch.inf, dtype=torch.float64)
    x_max = torch.full(row.shape, -torch.inf, dtype=torch.float64)
    for i in range(3):
        start_x, start_y = corner_x[face, i], corner_y[face, i]
        delta_x, delta_y = corner_x[face, (i + 1) % 3] - start_x, corner_y[face, (i + 1) % 3] - start_y
        flat = delta_y == 0
        safe_dy = torch.where(flat, torch.ones_like(delta_y), delta_y)
        t_low, t_high = (strip_low - start_y) / safe_dy, (strip_high - start_y) / safe_dy
        t_enter = torch.minimum(t_low, t_high).clamp_min(0)
        t_leave = torch.maximum(t_low, t_high).clamp_max(1)
        # A horizontal edge lies wholly inside the strip or wholly outside it.
        flat_inside = (start_y >= strip_low) & (start_y <= strip_high)
        crosses = torch.where(flat, flat_inside, t_enter <= t_leave)
        t_enter = torch.where(flat, 0.0, t_enter.clamp(0, 1))
        t_leave = torch.where(flat, 1.0, t_leave.clamp(0, 1))
        x_enter, x_leave = start_x + t_enter * delta_x, start_x + t_leave * delta_x
        x_min = torch.where(crosses, torch.minimum(x_min, torch.minimum(x_enter, x_leave)), x_min)
        x_max = torch.where(crosses, torch.maximum(x_max, torch.maximum(x_enter, x_leave)), x_max)
    col0 = torch.floor(x_min - slack).clamp(0, size - 1).long()
    col1 = torch.floor(x_max + slack).clamp(0, size - 1).long()
    reached = col1 >= col0  # false only where a strip merely grazes the triangle within the slack
    return face[reached], row[reached], col0[reached], col1[reached]


def _batches(counts: torch.Tensor):
    """Slices of consecutive spans holding about CANDIDATES_PER_BATCH texels each."""
    ends = torch.cumsum(counts, 0).numpy()
    first = 0
    while first < len(ends):
        before = ends[first - 1] if first else 0
        last = max(int(np.searchsorted(ends, before + CANDIDATES_PER_BATCH, side="right")), first + 1)
        yield slice(first, last)
        first = last


def _touching_texels(corner_x, corner_y, face, row, col0, col1, size: int):
    """Expands row spans into (flat texel, face, key, barycentrics) candidates."""
    counts = col1 - col0 + 1
    span = torch.repeat_interleave(torch.arange(counts.numel()), counts)
    col = (
        col0[span] + torch.arange(int(counts.sum())) - torch.repeat_interleave(torch.cumsum(counts, 0) - counts, counts)
    )
    face, row = face[span], row[span]
    # Corners relative to the texel centre keep float32 exact enough (texel coordinates reach 1e3).
    relative_x = (corner_x[face] - (col.double()[:, None] + 0.5)).float()
    relative_y = (corner_y[face] - (row.double()[:, None] + 0.5)).float()
    distance, weights = _nearest_point_to_origin(relative_x, relative_y)
    quanta = (distance.double() / _DISTANCE_QUANTUM).round().clamp_max(_MAX_QUANTA).long()
    key = quanta << _FACE_BITS | face
    return row * size + col, face, key, weights


def _nearest_point_to_origin(corner_x: torch.Tensor, corner_y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Distance from the origin to triangles given by corners (P, 3) each, and the barycentrics
    (P, 3) of the triangle's nearest point: the origin's own when inside, else those of the
    nearest point of the nearest edge. Degenerate triangles fall to the edge case."""
    ax, ay, bx, by, cx, cy = (
        t.contiguous()
        for t in (corner_x[:, 0], corner_y[:, 0], corner_x[:, 1], corner_y[:, 1], corner_x[:, 2], corner_y[:, 2])
    )
    # Signed double areas of the sub-triangles opposite each corner, and of the whole.
    area_a = bx * cy - by * cx
    area_b = cx * ay - cy * ax
    area_c = ax * by - ay * bx
    area = area_a + area_b + area_c
    weights = torch.stack([area_a, area_b, area_c], -1) / torch.where(area == 0, torch.ones_like(area), area)[:, None]
    inside = (area.abs() > 1e-9) & (weights >= 0).all(-1)
    distance = torch.zeros_like(area)

    outside = (~inside).nonzero()[:, 0]
    xs, ys = corner_x[outside], corner_y[outside]
    edge_distance = torch.full((outside.numel(),), torch.inf)
    edge_weights = torch.zeros(outside.numel(), 3)
    for i in range(3):
        j = (i + 1) % 3
        start_x, start_y = xs[:, i], ys[:, i]
        delta_x, delta_y = xs[:, j] - start_x, ys[:, j] - start_y
        length_sq = delta_x * delta_x + delta_y * delta_y
        along = (
            -(start_x * delta_x + start_y * delta_y) / torch.where(length_sq > 0, length_sq, torch.ones_like(length_sq))
        ).clamp(0, 1)
        here = torch.hypot(start_x + along * delta_x, start_y + along * delta_y)
        closer = here < edge_distance
        edge_distance = torch.where(closer, here, edge_distance)
        candidate = torch.zeros_like(edge_weights)
        candidate[:, i], candidate[:, j] = 1 - along, along
        edge_weights = torch.where(closer[:, None], candidate, edge_weights)
    distance[outside] = edge_distance
    weights[outside] = edge_weights
    return distance, weights
