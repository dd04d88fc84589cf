"""The depth-tested gather of one keyframe as compiled CPU loops (numba), for the bake on the CPU.

The same computation as the torch path of sync.depth_tested_gather, pair by pair in float32, without
its (pairs, ...) temporaries: one parallel pass over the texels interpolates each texel's surface
point and normal, projects it into every view, tests its four bilinear taps against the G-buffer's
depth and accumulates the cos^alpha-weighted samples of the pairs that no tap shows an occluder
for; it also clears the texel's sums first and divides those of texels without suspects (no
separate passes over the texels). The few pairs whose taps do (suspects) are listed for the
occlusion ray, those that the ray finds unblocked are added afterwards, and only then are their
texels divided.

Imported only where the CPU path runs (numba is slow to load and may be missing); compiled and
cached as cpu_threads.compiled says.

The kernels take plain arrays only: numba's parallel loops lose writes made through arrays unpacked
from a tuple argument (numba 0.68).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np
import torch

from ..cpu_threads import compiled
from ..views import CameraRig
from .view_taps import MAX_SLOPE, NEGLIGIBLE_VIEW_WEIGHT, TAP_DEPTH_FOOTPRINTS, pixel_footprint

_ZERO, _ONE, _HALF = np.float32(0.0), np.float32(1.0), np.float32(0.5)
# Columns of a view's row in the camera table: world-to-camera rotation (row-major), rotation @ centre, centre.
_ROTATION, _OFFSET, _CENTRE, _CAMERA_COLUMNS = 0, 9, 12, 15
# Columns of a face's row per view in the face table: its plane's slopes, its normal's camera z, culled.
_SLOPE_X, _SLOPE_Y, _NORMAL_Z, _CULLED, _FACE_COLUMNS = range(5)
# A face is culled in a view where every corner normal makes a cosine below -this with the view's
# direction to every corner: its texels' cosines are then negative, whatever float32 rounding does.
_CULL_MARGIN = np.float32(1e-4)
# Entries of the parameter vector.
_SCALE, _PIXEL_WIDTH, _FOOTPRINTS, _MAX_SLOPE, _OCCLUSION, _ALPHA, _PERSPECTIVE, _NEGLIGIBLE, _PARAMETERS = range(9)
# Pair outcomes of _add_pair.
_UNSEEN, _ADDED, _SUSPECT = 0, 1, 2


_inlined = numba.njit(inline="always", error_model="numpy")


@_inlined
def _interpolated(texel, corners, barycentrics, per_vertex):
    """A per-vertex (N, 3) quantity at the texel's surface point, corner by corner as TexelLayout does."""
    a, b, c = corners[texel, 0], corners[texel, 1], corners[texel, 2]
    wa, wb, wc = barycentrics[texel, 0], barycentrics[texel, 1], barycentrics[texel, 2]
    x = per_vertex[a, 0] * wa + per_vertex[b, 0] * wb + per_vertex[c, 0] * wc
    y = per_vertex[a, 1] * wa + per_vertex[b, 1] * wb + per_vertex[c, 1] * wc
    z = per_vertex[a, 2] * wa + per_vertex[b, 2] * wb + per_vertex[c, 2] * wc
    return x, y, z


@_inlined
def _unit_normal(texel, corners, barycentrics, vertices, vertex_normals):
    """The texel's unit normal as TexelLayout.normals: interpolated vertex normals, the face's own
    normal where they cancel out."""
    x, y, z = _interpolated(texel, corners, barycentrics, vertex_normals)
    if not math.sqrt(x * x + y * y + z * z) > 1e-6:
        a, b, c = corners[texel, 0], corners[texel, 1], corners[texel, 2]
        ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        x, y, z = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    length = math.sqrt(x * x + y * y + z * z)
    if not length > 0:
        return _ZERO, _ZERO, _ZERO
    return x / length, y / length, z / length


@_inlined
def _rotated(cameras, view, axis, x, y, z):
    """Component `axis` (0 right, 1 down, 2 forward) of the world vector (x, y, z) in view `view`'s camera."""
    row = _ROTATION + 3 * axis
    return x * cameras[view, row] + y * cameras[view, row + 1] + z * cameras[view, row + 2]


@_inlined
def _camera_axis(cameras, view, axis, px, py, pz):
    """Camera coordinate `axis` (0 right, 1 down, 2 depth) of a world point in view `view`."""
    return _rotated(cameras, view, axis, px, py, pz) - cameras[view, _OFFSET + axis]


@_inlined
def _floor(value):
    """math.floor as an int, without numba's call into its helper library."""
    truncated = int(value)
    return truncated - 1 if value < truncated else truncated


@_inlined
def _power(base, exponent):
    """base ** exponent in float32; a whole exponent (alpha = 6) by repeated squaring, 3x faster than powf."""
    whole = int(exponent)
    if whole != exponent or whole > 64:
        return base**exponent
    result, factor = _ONE, base
    while whole:
        if whole & 1:
            result *= factor
        factor *= factor
        whole >>= 1
    return result


@_inlined
def _in_front_of_face(tap_depth, step_x, step_y, depth, plane, occlusion, perspective):
    """view_taps.in_front_of_face for one tap (step_x, step_y) pixels from the point's projection,
    the perspective case multiplied out by its negative denominator as there."""
    slope_x, slope_y, facing = plane
    change = slope_x * step_x + slope_y * step_y
    if not perspective:
        return tap_depth + occlusion < depth - change
    denominator = facing + change
    if not denominator < 0:
        return tap_depth < np.inf
    return (tap_depth + occlusion) * denominator > depth * facing


@_inlined
def _face_plane(face_views, face, view, x, y, half, perspective):
    """The plane of the point's face in view `view` as in view_taps.in_front_of_face: (slope_x, slope_y, facing)."""
    slope_x, slope_y = face_views[face, view, _SLOPE_X], face_views[face, view, _SLOPE_Y]
    camera_nz = face_views[face, view, _NORMAL_Z]
    if perspective:
        return slope_x, slope_y, slope_x * (x - half) + slope_y * (y - half) + camera_nz
    return slope_x, slope_y, camera_nz


@_inlined
def _projected(point, normal, view, cameras, parameters, size):
    """(faces the view from in front and falls inside its image, camera depth, pixel x, pixel y,
    cosine, pixel footprint) of a surface point with unit normal in view `view`, as
    view_taps.project_to_views and in_view; the cheap rejections first."""
    px, py, pz = point
    nx, ny, nz = normal
    depth = _camera_axis(cameras, view, 2, px, py, pz)
    if not depth > 0:
        return False, depth, _ZERO, _ZERO, _ZERO, _ZERO
    perspective = parameters[_PERSPECTIVE] > 0
    if perspective:
        centre = _CENTRE
        to_centre = nx * cameras[view, centre] + ny * cameras[view, centre + 1] + nz * cameras[view, centre + 2]
        to_centre -= nx * px + ny * py + nz * pz
    else:
        to_centre = -_rotated(cameras, view, 2, nx, ny, nz)
    if not to_centre > 0:  # the cosine's sign
        return False, depth, _ZERO, _ZERO, _ZERO, _ZERO
    scale, half = parameters[_SCALE], np.float32(size / 2)
    camera_x = _camera_axis(cameras, view, 0, px, py, pz)
    camera_y = _camera_axis(cameras, view, 1, px, py, pz)
    if perspective:
        clamped = max(depth, np.float32(1e-8))
        x, y = camera_x / clamped * scale + half, camera_y / clamped * scale + half
    else:
        x, y = camera_x / scale * half + half, camera_y / scale * half + half
    if not (x >= 0 and y >= 0 and x < size and y < size):
        return False, depth, x, y, _ZERO, _ZERO
    if perspective:
        distance = math.sqrt(camera_x * camera_x + camera_y * camera_y + depth * depth)
        cosine = to_centre / max(distance, np.float32(1e-12))
        footprint = depth / scale
    else:
        cosine, footprint = to_centre, parameters[_PIXEL_WIDTH]
    return cosine > 0, depth, x, y, cosine, footprint


@_inlined
def _any_suspect(suspect, texel):
    """Whether a bit of suspect[texel] is set (without an array view: its reference counting costs)."""
    for byte in range(suspect.shape[1]):
        if suspect[texel, byte]:
            return True
    return False


@_inlined
def _normalise(texel, values, weight):
    """values[texel] /= weight[texel] where weight[texel] > 0."""
    if weight[texel] > 0:
        for channel in range(values.shape[1]):
            values[texel, channel] /= weight[texel]


@_inlined
def _add_pair(
    texel,
    view,
    point,
    normal,
    face,
    face_views,
    cameras,
    parameters,
    images,
    surface_depth,
    accept_suspect,
    values,
    weight,
):
    """Tests the pair (texel, view) as the torch path does and adds its weighted sample to values and
    weight, unless it is unseen (_UNSEEN) or, without accept_suspect, suspect (_SUSPECT)."""
    if face_views[face, view, _CULLED] > 0:  # every point of the face faces away from this view
        return _UNSEEN
    size = images.shape[1]
    half = np.float32(size / 2)
    perspective = parameters[_PERSPECTIVE] > 0
    visible, depth, x, y, cosine, footprint = _projected(point, normal, view, cameras, parameters, size)
    if not visible:
        return _UNSEEN

    shifted_x, shifted_y = x - _HALF, y - _HALF
    col, row = _floor(shifted_x), _floor(shifted_y)
    fx, fy = shifted_x - np.float32(col), shifted_y - np.float32(row)
    # view_taps.tap_depth_tolerance: a tap within it of the point's depth sees the point's surface.
    slope = min(math.sqrt(max(_ONE - cosine * cosine, _ZERO)) / cosine, parameters[_MAX_SLOPE])
    tolerance = parameters[_FOOTPRINTS] * footprint * (_ONE + slope) + parameters[_OCCLUSION]
    # The taps' depths; rows and columns -1 .. size are in the padded surface depth (inf off the image).
    depth0, depth1 = surface_depth[view, row + 1, col + 1], surface_depth[view, row + 1, col + 2]
    depth2, depth3 = surface_depth[view, row + 2, col + 1], surface_depth[view, row + 2, col + 2]
    w0 = (_ONE - fy) * (_ONE - fx) if abs(depth0 - depth) <= tolerance else _ZERO
    w1 = (_ONE - fy) * fx if abs(depth1 - depth) <= tolerance else _ZERO
    w2 = fy * (_ONE - fx) if abs(depth2 - depth) <= tolerance else _ZERO
    w3 = fy * fx if abs(depth3 - depth) <= tolerance else _ZERO
    total = w0 + w1 + w2 + w3
    if not total > 0:
        return _UNSEEN
    if not accept_suspect:
        # A tap that sees a surface in front of the point's face may show an occluder.
        plane = _face_plane(face_views, face, view, x, y, half, perspective)
        occlusion = parameters[_OCCLUSION]
        if (
            _in_front_of_face(depth0, -fx, -fy, depth, plane, occlusion, perspective)
            or _in_front_of_face(depth1, 1 - fx, -fy, depth, plane, occlusion, perspective)
            or _in_front_of_face(depth2, -fx, 1 - fy, depth, plane, occlusion, perspective)
            or _in_front_of_face(depth3, 1 - fx, 1 - fy, depth, plane, occlusion, perspective)
        ):
            return _SUSPECT
    view_weight = _power(cosine, parameters[_ALPHA])
    share = view_weight / total
    w0, w1, w2, w3 = w0 * share, w1 * share, w2 * share, w3 * share
    # Taps off the surface have weight 0; those outside the image read the nearest pixel inside.
    left, right = max(col, 0), min(col + 1, size - 1)
    top, bottom = max(row, 0), min(row + 1, size - 1)
    for channel in range(values.shape[1]):
        sample = w0 * images[view, top, left, channel]
        sample += w1 * images[view, top, right, channel]
        sample += w2 * images[view, bottom, left, channel]
        sample += w3 * images[view, bottom, right, channel]
        values[texel, channel] += sample
    weight[texel] += view_weight
    return _ADDED


def _gather_unsuspected(
    corners,
    barycentrics,
    face_of_texel,
    vertices,
    vertex_normals,
    face_views,
    cameras,
    parameters,
    images,
    surface_depth,
    values,
    weight,
    suspect,
):
    """Every texel against every view: sets values (T, C) and weight (T,) to the sums over the seen
    pairs that no tap shows an occluder for and bit view % 8 of suspect[texel, view // 8] for the
    others; a texel left with no suspect has its final value: it is divided by its weight here
    (_normalise), the others after their suspects' rays."""
    for texel in numba.prange(corners.shape[0]):
        for channel in range(values.shape[1]):
            values[texel, channel] = _ZERO
        weight[texel] = _ZERO
        for byte in range(suspect.shape[1]):
            suspect[texel, byte] = 0
        point = _interpolated(texel, corners, barycentrics, vertices)
        normal = _unit_normal(texel, corners, barycentrics, vertices, vertex_normals)
        for view in range(cameras.shape[0]):
            outcome = _add_pair(
                texel,
                view,
                point,
                normal,
                face_of_texel[texel],
                face_views,
                cameras,
                parameters,
                images,
                surface_depth,
                False,
                values,
                weight,
            )
            if outcome == _SUSPECT:
                suspect[texel, view // 8] |= np.uint8(1 << (view % 8))
        # A suspect view whose weight could not move the texel's value by _NEGLIGIBLE of the value
        # range gets no ray, and is left out (view_taps.NEGLIGIBLE_VIEW_WEIGHT).
        if _any_suspect(suspect, texel):
            for view in range(cameras.shape[0]):
                if suspect[texel, view // 8] & np.uint8(1 << (view % 8)):
                    cosine = _projected(point, normal, view, cameras, parameters, images.shape[1])[4]
                    if _power(cosine, parameters[_ALPHA]) < parameters[_NEGLIGIBLE] * weight[texel]:
                        suspect[texel, view // 8] &= ~np.uint8(1 << (view % 8))
        if not _any_suspect(suspect, texel):
            _normalise(texel, values, weight)


def _suspect_pairs(suspect, flagged, corners, barycentrics, vertices, cameras):
    """The pairs flagged in suspect (T, ceil(V/8)), whose nonzero bytes are at the flat indices
    `flagged` (increasing), in (texel, view) order: texel (P,) int64, view (P,) int64, the texel's
    surface point (P, 3) float32 and its camera depth in that view (P,) float32."""
    flags = suspect.reshape(-1)
    starts = np.zeros(flagged.shape[0] + 1, np.int64)
    for index in numba.prange(flagged.shape[0]):
        bits, count = int(flags[flagged[index]]), 0
        while bits:
            bits &= bits - 1
            count += 1
        starts[index + 1] = count
    starts = np.cumsum(starts)
    count = starts[-1]
    texels = np.empty(count, np.int64)
    views = np.empty(count, np.int64)
    points = np.empty((count, 3), np.float32)
    depths = np.empty(count, np.float32)
    for index in numba.prange(flagged.shape[0]):
        entry = flagged[index]
        texel, byte = entry // suspect.shape[1], entry % suspect.shape[1]
        px, py, pz = _interpolated(texel, corners, barycentrics, vertices)
        pair = starts[index]
        for bit in range(8):
            if int(flags[entry]) & (1 << bit):
                view = 8 * byte + bit
                texels[pair], views[pair] = texel, view
                points[pair, 0], points[pair, 1], points[pair, 2] = px, py, pz
                depths[pair] = _camera_axis(cameras, view, 2, px, py, pz)
                pair += 1
    return texels, views, points, depths


def _add_pairs(
    starts,
    texels,
    views,
    corners,
    barycentrics,
    face_of_texel,
    vertices,
    vertex_normals,
    face_views,
    cameras,
    parameters,
    images,
    surface_depth,
    values,
    weight,
):
    """Adds the pairs (texels[i], views[i]) (the suspects that the rays found unblocked, sorted by
    texel) to values and weight, the runs starts[j]:starts[j + 1] in parallel (no texel in two runs)."""
    for run in numba.prange(starts.shape[0] - 1):
        for pair in range(starts[run], starts[run + 1]):
            texel = texels[pair]
            point = _interpolated(texel, corners, barycentrics, vertices)
            normal = _unit_normal(texel, corners, barycentrics, vertices, vertex_normals)
            _add_pair(
                texel,
                views[pair],
                point,
                normal,
                face_of_texel[texel],
                face_views,
                cameras,
                parameters,
                images,
                surface_depth,
                True,
                values,
                weight,
            )


def _face_views(faces, vertices, vertex_normals, cameras, parameters, out):
    """out[face, view] = (slope_x, slope_y, normal's camera z, culled) of every face in every view:
    the slopes of the face's plane (view_taps.in_front_of_face; its normal on the side of its corners'
    smooth normals, as view_taps.facing_face_normals), and 1 where it is culled (_CULL_MARGIN), else 0."""
    perspective = parameters[_PERSPECTIVE] > 0
    for face in numba.prange(faces.shape[0]):
        corners = (faces[face, 0], faces[face, 1], faces[face, 2])
        a, b, c = corners
        ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        side = _ZERO
        for corner in corners:
            side += nx * vertex_normals[corner, 0] + ny * vertex_normals[corner, 1] + nz * vertex_normals[corner, 2]
        if side < 0:
            nx, ny, nz = -nx, -ny, -nz
        for view in range(cameras.shape[0]):
            camera_nx = _rotated(cameras, view, 0, nx, ny, nz)
            camera_ny = _rotated(cameras, view, 1, nx, ny, nz)
            camera_nz = _rotated(cameras, view, 2, nx, ny, nz)
            if perspective:
                out[face, view, _SLOPE_X] = camera_nx / parameters[_SCALE]
                out[face, view, _SLOPE_Y] = camera_ny / parameters[_SCALE]
            else:
                out[face, view, _SLOPE_X] = camera_nx * parameters[_PIXEL_WIDTH] / camera_nz
                out[face, view, _SLOPE_Y] = camera_ny * parameters[_PIXEL_WIDTH] / camera_nz
            out[face, view, _NORMAL_Z] = camera_nz
            culled = True
            for normal_corner in corners:
                normal = vertex_normals[normal_corner]
                for point_corner in corners:
                    if perspective:
                        dx = cameras[view, _CENTRE] - vertices[point_corner, 0]
                        dy = cameras[view, _CENTRE + 1] - vertices[point_corner, 1]
                        dz = cameras[view, _CENTRE + 2] - vertices[point_corner, 2]
                    else:
                        dx, dy, dz = (
                            -cameras[view, _ROTATION + 6],
                            -cameras[view, _ROTATION + 7],
                            -cameras[view, _ROTATION + 8],
                        )
                    length = math.sqrt(dx * dx + dy * dy + dz * dz)
                    if not normal[0] * dx + normal[1] * dy + normal[2] * dz < -_CULL_MARGIN * length:
                        culled = False
            out[face, view, _CULLED] = _ONE if culled else _ZERO


def _surface_depth(mask, depth, out):
    """out (V, H + 2, W + 2) = the G-buffer's depth where the mask is set, inf elsewhere and on the
    one-pixel border, so that every bilinear tap of a point inside the image reads it unchecked."""
    num_views, height, width = depth.shape
    for row in numba.prange(num_views * (height + 2)):
        view, padded_row = row // (height + 2), row % (height + 2)
        for padded_col in range(width + 2):
            out[view, padded_row, padded_col] = np.inf
            if 0 < padded_row <= height and 0 < padded_col <= width:
                if mask[view, padded_row - 1, padded_col - 1]:
                    out[view, padded_row, padded_col] = depth[view, padded_row - 1, padded_col - 1]


def _normalise_suspected(flagged, bytes_per_texel, values, weight):
    """_normalise for the texels with flagged suspect bytes (flat indices `flagged`, increasing)."""
    for index in numba.prange(flagged.shape[0]):
        entry = flagged[index]
        texel = entry // bytes_per_texel
        if index == 0 or flagged[index - 1] // bytes_per_texel != texel:  # a texel's first flagged byte
            _normalise(texel, values, weight)


# Signatures: the views' images, mask and depth may be strided (a keyframe's views are every K-th
# image of the IMAGE batch); everything else is C-contiguous.
_ATLAS = "int32[:, ::1], float32[:, ::1], int32[::1]"  # corners, barycentrics, face of each texel
_FRAME = "float32[:, ::1], float32[:, ::1], float32[:, :, ::1]"  # vertices, vertex normals, face table
_VIEWS = "float32[:, ::1], float32[::1], float32[:, :, :, :], float32[:, :, ::1]"  # cameras, parameters, images, depth
_OUT = "float32[:, ::1], float32[::1]"  # values, weight
_gather_unsuspected_kernel = compiled(
    f"({_ATLAS}, {_FRAME}, {_VIEWS}, {_OUT}, uint8[:, ::1])", _gather_unsuspected, parallel=True
)
_suspect_pairs_kernel = compiled(
    "(uint8[:, ::1], int64[::1], int32[:, ::1], float32[:, ::1], float32[:, ::1], float32[:, ::1])",
    _suspect_pairs,
    parallel=True,
)
_add_pairs_kernel = compiled(
    f"(int64[::1], int64[::1], int64[::1], {_ATLAS}, {_FRAME}, {_VIEWS}, {_OUT})", _add_pairs, parallel=True
)
_normalise_suspected_kernel = compiled(f"(int64[::1], int64, {_OUT})", _normalise_suspected, parallel=True)
_surface_depth_kernel = compiled(
    "(boolean[:, :, :], float32[:, :, :], float32[:, :, ::1])", _surface_depth, parallel=True
)
_face_views_kernel = compiled(
    "(int32[:, ::1], float32[:, ::1], float32[:, ::1], float32[:, ::1], float32[::1], float32[:, :, ::1])",
    _face_views,
    parallel=True,
)
# Runs of the unblocked suspect pairs that _add_pairs adds in parallel, and texels per chunk of the main pass.
_RUNS = 64
_TEXELS_PER_CHUNK = 4096


class CompiledGather:
    """The depth-tested gather of one rig and atlas on the CPU, keyframe by keyframe, as the torch path
    of sync.depth_tested_gather; its scratch arrays are kept from one keyframe to the next.

    atlas: each texel's face corners (T, 3) int32, barycentrics (T, 3) float32 and face (T,) int32,
    and the faces (M, 3) int32, C-contiguous."""

    def __init__(self, rig: CameraRig, atlas: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
        self.rig, self.atlas = rig, atlas
        num_texels, num_faces = atlas[0].shape[0], atlas[3].shape[0]
        self.suspect = np.empty((num_texels, (rig.num_views + 7) // 8), np.uint8)
        self.face_views = np.empty((num_faces, rig.num_views, _FACE_COLUMNS), np.float32)
        self.surface_depth = np.empty((0, 0, 0), np.float32)

    def __call__(
        self,
        frame: tuple[np.ndarray, np.ndarray],
        views: tuple[np.ndarray, np.ndarray, np.ndarray],
        occlusion: float,
        alpha: float,
        rays_blocked: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
        values: np.ndarray,
        weight: np.ndarray,
    ) -> None:
        """One keyframe into values (T, C) and weight (T,) (float32, C-contiguous). frame: its vertices
        (N, 3) and welded vertex normals (N, 3), float32 C-contiguous; views: images (V, H, W, C)
        float32, mask (V, H, W) bool, depth (V, H, W) float32, strided or not. rays_blocked(points
        (P, 3), views (P,), depths (P,)) -> (P,) bool casts the occlusion rays of the suspect pairs."""
        corners, barycentrics, face_of_texel, faces = self.atlas
        vertices, vertex_normals = frame
        images, mask, depth = views
        cameras, parameters = _camera_table(self.rig, images.shape[1], occlusion, alpha)
        _face_views_kernel(faces, vertices, vertex_normals, cameras, parameters, self.face_views)
        padded = (depth.shape[0], depth.shape[1] + 2, depth.shape[2] + 2)
        if self.surface_depth.shape != padded:
            self.surface_depth = np.empty(padded, np.float32)
        _surface_depth_kernel(mask, depth, self.surface_depth)
        texel_atlas, keyframe = (corners, barycentrics, face_of_texel), (vertices, vertex_normals, self.face_views)
        pixels = (cameras, parameters, images, self.surface_depth)

        # Texels in chunks that the threads take in turn: their work varies over the atlas (a static
        # split in halves left one of two threads waiting a quarter of the time).
        with numba.parallel_chunksize(_TEXELS_PER_CHUNK):
            _gather_unsuspected_kernel(*texel_atlas, *keyframe, *pixels, values, weight, self.suspect)
        flagged = np.flatnonzero(self.suspect)
        texels, pair_views, points, depths = _suspect_pairs_kernel(
            self.suspect, flagged, corners, barycentrics, vertices, cameras
        )
        if texels.size:
            unblocked = ~rays_blocked(points, pair_views, depths)
            texels, pair_views = texels[unblocked], pair_views[unblocked]
        if texels.size:
            starts = _texel_runs(texels, _RUNS)
            with numba.parallel_chunksize(1):
                _add_pairs_kernel(starts, texels, pair_views, *texel_atlas, *keyframe, *pixels, values, weight)
        _normalise_suspected_kernel(flagged, self.suspect.shape[1], values, weight)


def _camera_table(rig: CameraRig, size: int, occlusion: float, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """The rig as the kernels' (V, _CAMERA_COLUMNS) camera table and their parameter vector, float32."""
    rotations, centres = rig.rotations(), rig.positions()
    cameras = np.zeros((rig.num_views, _CAMERA_COLUMNS), np.float32)
    cameras[:, _ROTATION : _ROTATION + 9] = rotations.reshape(-1, 9).numpy()
    cameras[:, _OFFSET : _OFFSET + 3] = (rotations @ centres[:, :, None])[:, :, 0].numpy()
    cameras[:, _CENTRE : _CENTRE + 3] = centres.numpy()
    perspective = rig.projection == "perspective"
    parameters = np.zeros(_PARAMETERS, np.float32)
    parameters[_SCALE] = rig.focal_length(size) if perspective else rig.ortho_half_extent
    parameters[_PIXEL_WIDTH] = float(pixel_footprint(rig, torch.ones(1), size)[0])
    parameters[_FOOTPRINTS] = TAP_DEPTH_FOOTPRINTS
    parameters[_MAX_SLOPE] = MAX_SLOPE
    parameters[_OCCLUSION] = occlusion
    parameters[_ALPHA] = alpha
    parameters[_PERSPECTIVE] = float(perspective)
    parameters[_NEGLIGIBLE] = NEGLIGIBLE_VIEW_WEIGHT
    return cameras, parameters


def _texel_runs(texels: np.ndarray, runs: int) -> np.ndarray:
    """Starts of about `runs` runs of the sorted `texels`, no texel in two runs, and the end."""
    cuts = np.searchsorted(texels, texels[(np.arange(1, runs) * texels.size) // runs])
    return np.unique(np.concatenate([[0], cuts, [texels.size]])).astype(np.int64)
