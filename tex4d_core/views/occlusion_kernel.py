"""Whether segments that start at a camera meet a frame's triangles, as compiled CPU loops (numba).

Every segment of one view lies on a line through the camera's centre (perspective) or along its
forward axis (orthographic), so it projects to a single image point, and only triangles whose
projection covers that point can meet it. Per view, the triangles are binned into a grid of cells
over the box of the segments' projections (a triangle in every cell its projected bounding box
touches), nearest first, and each segment is tested exactly (Moller-Trumbore, float64) against its
cell's triangles up to the first that lies wholly beyond its end, and against those that cross the
camera plane (perspective), which do not project. Both faces of a triangle block.

Imported only where segments are tested on the CPU (numba is slow to load and may be missing);
compiled and cached as cpu_threads.compiled says.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..cpu_threads import compiled

# A triangle's projected bounding box is widened by this fraction of the grid's extent, and a
# triangle is beyond a segment's end only where its nearest corner is deeper by this fraction of
# the end's depth: rounding never leaves out a triangle that meets a segment.
_SLACK = 1e-9
# Grid cells per triangle of the mesh, and the most cells along a side.
_CELLS_PER_TRIANGLE = 4
_MAX_GRID_SIDE = 1024
# _face_box's first column for a face in no cell, and for one that crosses the camera plane.
_NO_CELL, _UNBINNED = -1, -2

_inlined = numba.njit(inline="always", error_model="numpy")


@_inlined
def _cell(value, low, width, side):
    """The grid column (or row) of a projected coordinate, clamped to the grid."""
    return min(max(int(math.floor((value - low) / width)), 0), side - 1)


@_inlined
def _projected(px, py, pz, rotation, centre, perspective):
    """(x, y, depth, finite) of a world point in a camera: its projected coordinates (x, y in
    orthographic, x/z, y/z in perspective), its camera depth and whether the coordinates are finite
    (not so for a point at or behind a perspective camera's plane)."""
    dx, dy, dz = px - centre[0], py - centre[1], pz - centre[2]
    x = rotation[0, 0] * dx + rotation[0, 1] * dy + rotation[0, 2] * dz
    y = rotation[1, 0] * dx + rotation[1, 1] * dy + rotation[1, 2] * dz
    z = rotation[2, 0] * dx + rotation[2, 1] * dy + rotation[2, 2] * dz
    if perspective:
        if not z > 0:
            return x, y, z, False
        x, y = x / z, y / z
    return x, y, z, math.isfinite(x + y)


@_inlined
def _face_box(camera_vertices, faces, face, perspective, extents, view, side):
    """(first column, first row, last column, last row, nearest depth) of the cells that the face's
    projection may cover in view `view`'s grid of side x side cells over extents[view] (x0, y0, x1,
    y1); first column _NO_CELL where it covers none (wholly behind the camera plane, outside the
    grid, broken vertices), _UNBINNED where it crosses a perspective camera's plane."""
    near, far = np.inf, -np.inf
    low_x, low_y, high_x, high_y = np.inf, np.inf, -np.inf, -np.inf
    for corner in range(3):
        vertex = faces[face, corner]
        x, y, z = camera_vertices[vertex, 0], camera_vertices[vertex, 1], camera_vertices[vertex, 2]
        near, far = min(near, z), max(far, z)
        if perspective and z > 0:
            x, y = x / z, y / z
        low_x, low_y, high_x, high_y = min(low_x, x), min(low_y, y), max(high_x, x), max(high_y, y)
    if not far > 0 or not math.isfinite(low_x + low_y + high_x + high_y):
        return _NO_CELL, 0, 0, 0, near
    if perspective and not near > 0:
        return _UNBINNED, 0, 0, 0, near
    x0, y0, x1, y1 = extents[view, 0], extents[view, 1], extents[view, 2], extents[view, 3]
    margin_x, margin_y = _SLACK * (x1 - x0), _SLACK * (y1 - y0)
    low_x, low_y, high_x, high_y = low_x - margin_x, low_y - margin_y, high_x + margin_x, high_y + margin_y
    if high_x < x0 or high_y < y0 or low_x > x1 or low_y > y1:
        return _NO_CELL, 0, 0, 0, near
    width_x, width_y = (x1 - x0) / side, (y1 - y0) / side
    first_col, first_row = _cell(low_x, x0, width_x, side), _cell(low_y, y0, width_y, side)
    return first_col, first_row, _cell(high_x, x0, width_x, side), _cell(high_y, y0, width_y, side), near


@_inlined
def _segment_meets(triangles, face, ox, oy, oz, dx, dy, dz):
    """Whether the segment o .. o + d meets triangle `face` (a row of corner a, b - a, c - a;
    Moller-Trumbore with its barycentrics and distance multiplied by the determinant, so without a
    division; edges and ends included)."""
    e1x, e1y, e1z = triangles[face, 3], triangles[face, 4], triangles[face, 5]
    e2x, e2y, e2z = triangles[face, 6], triangles[face, 7], triangles[face, 8]
    px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
    determinant = e1x * px + e1y * py + e1z * pz
    sx, sy, sz = ox - triangles[face, 0], oy - triangles[face, 1], oz - triangles[face, 2]
    if determinant < 0:
        determinant, sx, sy, sz = -determinant, -sx, -sy, -sz
    if determinant == 0:
        return False  # the segment runs parallel to the triangle's plane
    u = sx * px + sy * py + sz * pz
    if u < 0 or u > determinant:
        return False
    qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
    v = dx * qx + dy * qy + dz * qz
    if v < 0 or u + v > determinant:
        return False
    t = e2x * qx + e2y * qy + e2z * qz
    return 0 <= t <= determinant


def _segments_blocked(vertices, faces, rotations, centres, perspective, origins, reaches, views, side, out):
    """out[s] = whether the segment origins[s] .. origins[s] + reaches[s] (world space) of view
    views[s] meets a triangle (module docstring). The segments are read in their given order:
    sorted by view, their reads were random, which cost more than the grids' lookups."""
    num_views, num_faces, num_segments, cells = rotations.shape[0], faces.shape[0], views.shape[0], side * side
    triangles = np.empty((num_faces, 9))  # corner a, b - a, c - a: one row read per test
    for face in numba.prange(num_faces):
        a, b, c = faces[face, 0], faces[face, 1], faces[face, 2]
        for axis in range(3):
            corner = np.float64(vertices[a, axis])
            triangles[face, axis] = corner
            triangles[face, 3 + axis] = np.float64(vertices[b, axis]) - corner
            triangles[face, 6 + axis] = np.float64(vertices[c, axis]) - corner

    # The segments' ends in their views, and per view the box of those that project.
    ends = np.empty((num_segments, 3))  # projected x, y, camera depth
    projects = np.empty(num_segments, np.bool_)
    for segment in numba.prange(num_segments):
        view = views[segment]
        x, y, z, finite = _projected(
            np.float64(origins[segment, 0]) + reaches[segment, 0],
            np.float64(origins[segment, 1]) + reaches[segment, 1],
            np.float64(origins[segment, 2]) + reaches[segment, 2],
            rotations[view],
            centres[view],
            perspective,
        )
        ends[segment, 0], ends[segment, 1], ends[segment, 2], projects[segment] = x, y, z, finite
    extents = np.empty((num_views, 4))
    extents[:, :2], extents[:, 2:] = np.inf, -np.inf
    for segment in range(num_segments):
        if projects[segment]:
            view, x, y = views[segment], ends[segment, 0], ends[segment, 1]
            extents[view, 0], extents[view, 1] = min(extents[view, 0], x), min(extents[view, 1], y)
            extents[view, 2], extents[view, 3] = max(extents[view, 2], x), max(extents[view, 3], y)
    for view in range(num_views):
        if not extents[view, 0] <= extents[view, 2]:
            extents[view, 0], extents[view, 1], extents[view, 2], extents[view, 3] = 0.0, 0.0, 1.0, 1.0
        extents[view, 2] = max(extents[view, 2], extents[view, 0] + 1e-12)  # cells of positive width
        extents[view, 3] = max(extents[view, 3], extents[view, 1] + 1e-12)

    # Per view and face its cells (_face_box); the cells' faces, nearest first, at cell_faces[cell_starts[cell]:].
    boxes = np.empty((num_views, num_faces, 4), np.int64)
    nearest = np.empty((num_views, num_faces))
    for view in numba.prange(num_views):
        camera_vertices = np.empty((vertices.shape[0], 3))
        for vertex in range(vertices.shape[0]):
            for axis in range(3):
                camera_vertices[vertex, axis] = (
                    rotations[view, axis, 0] * (vertices[vertex, 0] - centres[view, 0])
                    + rotations[view, axis, 1] * (vertices[vertex, 1] - centres[view, 1])
                    + rotations[view, axis, 2] * (vertices[vertex, 2] - centres[view, 2])
                )
        for face in range(num_faces):
            first_col, first_row, last_col, last_row, near = _face_box(
                camera_vertices, faces, face, perspective, extents, view, side
            )
            boxes[view, face, 0], boxes[view, face, 1], boxes[view, face, 2], boxes[view, face, 3] = (
                first_col, first_row, last_col, last_row
            )  # fmt: skip
            nearest[view, face] = near
    # Each view's faces nearest first, and each view's cells counted and filled in that order (the
    # views' cells are disjoint ranges of the tables): each cell's faces come nearest first.
    order = np.empty((num_views, num_faces), np.int64)
    counts = np.zeros(num_views * cells + 1, np.int64)
    unbinned_counts = np.zeros(num_views + 1, np.int64)
    for view in numba.prange(num_views):
        order[view] = np.argsort(nearest[view])
        for face in range(num_faces):
            if boxes[view, face, 0] == _UNBINNED:
                unbinned_counts[view + 1] += 1
            elif boxes[view, face, 0] != _NO_CELL:
                for row in range(boxes[view, face, 1], boxes[view, face, 3] + 1):
                    for col in range(boxes[view, face, 0], boxes[view, face, 2] + 1):
                        counts[view * cells + row * side + col + 1] += 1
    cell_starts, unbinned_starts = np.cumsum(counts), np.cumsum(unbinned_counts)
    cell_faces = np.empty(cell_starts[-1], np.int32)
    cell_near = np.empty(cell_starts[-1])
    unbinned_faces = np.empty(unbinned_starts[-1], np.int32)
    filled, unbinned_filled = cell_starts[:-1].copy(), unbinned_starts[:-1].copy()
    for view in numba.prange(num_views):
        for face in order[view]:
            if boxes[view, face, 0] == _UNBINNED:
                unbinned_faces[unbinned_filled[view]] = face
                unbinned_filled[view] += 1
            elif boxes[view, face, 0] != _NO_CELL:
                for row in range(boxes[view, face, 1], boxes[view, face, 3] + 1):
                    for col in range(boxes[view, face, 0], boxes[view, face, 2] + 1):
                        cell = view * cells + row * side + col
                        cell_faces[filled[cell]], cell_near[filled[cell]] = face, nearest[view, face]
                        filled[cell] += 1

    for segment in numba.prange(num_segments):
        view = views[segment]
        ox, oy, oz = np.float64(origins[segment, 0]), np.float64(origins[segment, 1]), np.float64(origins[segment, 2])
        dx, dy, dz = np.float64(reaches[segment, 0]), np.float64(reaches[segment, 1]), np.float64(reaches[segment, 2])
        blocked = False
        if projects[segment]:
            x0, y0, x1, y1 = extents[view, 0], extents[view, 1], extents[view, 2], extents[view, 3]
            row = _cell(ends[segment, 1], y0, (y1 - y0) / side, side)
            cell = view * cells + row * side + _cell(ends[segment, 0], x0, (x1 - x0) / side, side)
            beyond = ends[segment, 2] + _SLACK * abs(ends[segment, 2])
            for entry in range(cell_starts[cell], cell_starts[cell + 1]):
                if cell_near[entry] > beyond:
                    break
                if _segment_meets(triangles, cell_faces[entry], ox, oy, oz, dx, dy, dz):
                    blocked = True
                    break
            for entry in range(unbinned_starts[view], unbinned_starts[view + 1]):
                if not blocked and _segment_meets(triangles, unbinned_faces[entry], ox, oy, oz, dx, dy, dz):
                    blocked = True
        else:
            for face in range(num_faces):
                if not blocked and _segment_meets(triangles, face, ox, oy, oz, dx, dy, dz):
                    blocked = True
        out[segment] = blocked


_segments_blocked_kernel = compiled(
    "(float32[:, ::1], int32[:, ::1], float64[:, :, ::1], float64[:, ::1], boolean, float32[:, ::1],"
    " float32[:, ::1], int64[::1], int64, boolean[::1])",
    _segments_blocked,
    parallel=True,
)


def segments_blocked(
    vertices: np.ndarray,
    faces: np.ndarray,
    rotations: np.ndarray,
    centres: np.ndarray,
    perspective: bool,
    origins: np.ndarray,
    reaches: np.ndarray,
    views: np.ndarray,
) -> np.ndarray:
    """(P,) bool: whether the segment origins[i] .. origins[i] + reaches[i] meets a triangle of the
    frame (vertices (N, 3), faces (M, 3)). The segments of view v must lie on lines through its
    camera's centre (perspective) or along its forward axis (orthographic): rotations (V, 3, 3)
    world-to-camera (rows right, down, forward), centres (V, 3)."""
    out = np.empty(len(views), np.bool_)
    side = int(min(max(math.isqrt(_CELLS_PER_TRIANGLE * len(faces)), 1), _MAX_GRID_SIDE))
    _segments_blocked_kernel(
        np.ascontiguousarray(vertices, np.float32),
        np.ascontiguousarray(faces, np.int32),
        np.ascontiguousarray(rotations, np.float64),
        np.ascontiguousarray(centres, np.float64),
        bool(perspective),
        np.ascontiguousarray(origins, np.float32),
        np.ascontiguousarray(reaches, np.float32),
        np.ascontiguousarray(views, np.int64),
        side,
        out,
    )
    return out
