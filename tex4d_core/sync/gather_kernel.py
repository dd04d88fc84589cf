"""The depth-tested gather of one keyframe as compiled CPU loops (numba), for the bake on the CPU.

The same computation as the torch path of sync.depth_tested_gather, pair by pair in float32, without
its (pairs, ...) temporaries: one parallel pass over the texels interpolates each texel's surface
point and normal, projects it into every view, tests its four bilinear taps against the G-buffer's
depth and accumulates the cos^alpha-weighted samples of the pairs that no tap shows an occluder
for. The few pairs whose taps do (suspects) are listed for the occlusion ray, and those that the
ray finds unblocked are added afterwards.

Imported only where the CPU path runs (numba is slow to load and may be missing). The kernels are
cached on disk where numba finds a writable place (the package's __pycache__, else NUMBA_CACHE_DIR or
the user's cache folder); where it finds none, they are compiled once per process instead.

The kernels take plain arrays only: numba's parallel loops lose writes made through arrays unpacked
from a tuple argument (numba 0.68).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np
import torch

from ..views import CameraRig
from .view_taps import MAX_SLOPE, TAP_DEPTH_FOOTPRINTS, pixel_footprint

_ZERO, _ONE, _HALF = np.float32(0.0), np.float32(1.0), np.float32(0.5)
# Columns of a view's row in the camera table: world-to-camera rotation (row-major), rotation @ centre, centre.
_ROTATION, _OFFSET, _CENTRE, _CAMERA_COLUMNS = 0, 9, 12, 15
# Entries of the parameter vector.
_SCALE, _PIXEL_WIDTH, _FOOTPRINTS, _MAX_SLOPE, _OCCLUSION, _ALPHA, _PERSPECTIVE, _PARAMETERS = range(8)
# Pair outcomes of _add_pair.
_UNSEEN, _ADDED, _SUSPECT = 0, 1, 2


def _compiled(signature: str, function, parallel: bool = False):
    """function compiled now by numba for `signature`, cached on disk when numba has somewhere
    writable to cache it, else compiled in every process."""
    options = {"parallel": parallel, "nogil": True, "error_model": "numpy"}
    try:
        return numba.njit(signature, cache=True, **options)(function)
    except RuntimeError:  # numba's "cannot cache function ...: no locator available"
        return numba.njit(signature, **options)(function)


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
def _face_normal(texel, corners, vertices, normal):
    """The (unnormalised) normal of the texel's flat face, on the side of its smooth normal."""
    a, b, c = corners[texel, 0], corners[texel, 1], corners[texel, 2]
    ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
    vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
    x, y, z = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    if x * normal[0] + y * normal[1] + z * normal[2] < 0:
        return -x, -y, -z
    return x, y, z


@_inlined
def _camera_axis(cameras, view, axis, px, py, pz):
    """Camera coordinate `axis` (0 right, 1 down, 2 depth) of a world point in view `view`."""
    row = _ROTATION + 3 * axis
    return (
        px * cameras[view, row]
        + py * cameras[view, row + 1]
        + pz * cameras[view, row + 2]
        - cameras[view, _OFFSET + axis]
    )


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
def _tap_depth(view, row, col, mask, depth_image):
    """The depth a bilinear tap pixel sees; inf outside the image and on the background."""
    size = depth_image.shape[1]
    if row < 0 or col < 0 or row >= size or col >= size or not mask[view, row, col]:
        return np.float32(np.inf)
    return depth_image[view, row, col]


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
def _face_plane(cameras, view, normal, x, y, half, scale, perspective, parameters):
    """The plane of the point's face in view `view` as in view_taps.in_front_of_face: (slope_x, slope_y, facing)."""
    nx, ny, nz = normal
    row = _ROTATION
    camera_nx = nx * cameras[view, row] + ny * cameras[view, row + 1] + nz * cameras[view, row + 2]
    camera_ny = nx * cameras[view, row + 3] + ny * cameras[view, row + 4] + nz * cameras[view, row + 5]
    camera_nz = nx * cameras[view, row + 6] + ny * cameras[view, row + 7] + nz * cameras[view, row + 8]
    if perspective:
        slope_x, slope_y = camera_nx / scale, camera_ny / scale
        return slope_x, slope_y, slope_x * (x - half) + slope_y * (y - half) + camera_nz
    width = parameters[_PIXEL_WIDTH]
    return camera_nx * width / camera_nz, camera_ny * width / camera_nz, camera_nz


@_inlined
def _add_pair(
    texel,
    view,
    point,
    normal,
    face_normal,
    cameras,
    parameters,
    images,
    mask,
    depth_image,
    accept_suspect,
    values,
    weight,
):
    """Tests the pair (texel, view) as the torch path does and adds its weighted sample to values and
    weight, unless it is unseen (_UNSEEN) or, without accept_suspect, suspect (_SUSPECT)."""
    size = depth_image.shape[1]
    half = np.float32(size / 2)
    scale = parameters[_SCALE]
    px, py, pz = point
    nx, ny, nz = normal
    depth = _camera_axis(cameras, view, 2, px, py, pz)
    # The cheap rejections first: behind the camera, facing away (the cosine's sign), outside the image.
    if not depth > 0:
        return _UNSEEN
    perspective = parameters[_PERSPECTIVE] > 0
    if perspective:
        centre = _CENTRE
        to_centre = nx * cameras[view, centre] + ny * cameras[view, centre + 1] + nz * cameras[view, centre + 2]
        to_centre -= nx * px + ny * py + nz * pz
    else:
        forward = _ROTATION + 6
        to_centre = -(nx * cameras[view, forward] + ny * cameras[view, forward + 1] + nz * cameras[view, forward + 2])
    if not to_centre > 0:
        return _UNSEEN
    camera_x = _camera_axis(cameras, view, 0, px, py, pz)
    camera_y = _camera_axis(cameras, view, 1, px, py, pz)
    if perspective:
        clamped = max(depth, np.float32(1e-8))
        x, y = camera_x / clamped * scale + half, camera_y / clamped * scale + half
    else:
        x, y = camera_x / scale * half + half, camera_y / scale * half + half
    if not (x >= 0 and y >= 0 and x < size and y < size):
        return _UNSEEN
    if perspective:
        distance = math.sqrt(camera_x * camera_x + camera_y * camera_y + depth * depth)
        cosine = to_centre / max(distance, np.float32(1e-12))
        footprint = depth / scale
    else:
        cosine = to_centre
        footprint = parameters[_PIXEL_WIDTH]
    if not cosine > 0:
        return _UNSEEN

    shifted_x, shifted_y = x - _HALF, y - _HALF
    col, row = _floor(shifted_x), _floor(shifted_y)
    fx, fy = shifted_x - np.float32(col), shifted_y - np.float32(row)
    # view_taps.tap_depth_tolerance: a tap within it of the point's depth sees the point's surface.
    slope = min(math.sqrt(max(_ONE - cosine * cosine, _ZERO)) / cosine, parameters[_MAX_SLOPE])
    tolerance = parameters[_FOOTPRINTS] * footprint * (_ONE + slope) + parameters[_OCCLUSION]
    depth0 = _tap_depth(view, row, col, mask, depth_image)
    depth1 = _tap_depth(view, row, col + 1, mask, depth_image)
    depth2 = _tap_depth(view, row + 1, col, mask, depth_image)
    depth3 = _tap_depth(view, row + 1, col + 1, mask, depth_image)
    w0 = (_ONE - fy) * (_ONE - fx) if abs(depth0 - depth) <= tolerance else _ZERO
    w1 = (_ONE - fy) * fx if abs(depth1 - depth) <= tolerance else _ZERO
    w2 = fy * (_ONE - fx) if abs(depth2 - depth) <= tolerance else _ZERO
    w3 = fy * fx if abs(depth3 - depth) <= tolerance else _ZERO
    total = w0 + w1 + w2 + w3
    if not total > 0:
        return _UNSEEN
    if not accept_suspect:
        # A tap that sees a surface in front of the point's face may show an occluder.
        plane = _face_plane(cameras, view, face_normal, x, y, half, scale, perspective, parameters)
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
    vertices,
    vertex_normals,
    cameras,
    parameters,
    images,
    mask,
    depth_image,
    values,
    weight,
    suspect,
):
    """Every texel against every view: adds the seen pairs that no tap shows an occluder for to
    values (T, C) and weight (T,) and sets bit view % 8 of suspect[texel, view // 8] for the others."""
    for texel in numba.prange(corners.shape[0]):
        point = _interpolated(texel, corners, barycentrics, vertices)
        normal = _unit_normal(texel, corners, barycentrics, vertices, vertex_normals)
        face_normal = _face_normal(texel, corners, vertices, normal)
        for view in range(cameras.shape[0]):
            outcome = _add_pair(
                texel,
                view,
                point,
                normal,
                face_normal,
                cameras,
                parameters,
                images,
                mask,
                depth_image,
                False,
                values,
                weight,
            )
            if outcome == _SUSPECT:
                suspect[texel, view // 8] |= np.uint8(1 << (view % 8))


def _suspect_pairs(suspect, flagged, corners, barycentrics, vertices, cameras):
    """The pairs flagged in suspect (T, ceil(V/8)), whose nonzero bytes are at the flat indices
    `flagged` (increasing), in (texel, view) order: texel (P,) int64, view (P,) int64, the texel's
    surface point (P, 3) float32 and its camera depth in that view (P,) float32."""
    flags = suspect.reshape(-1)
    count = 0
    for entry in flagged:
        bits = int(flags[entry])
        while bits:
            bits &= bits - 1
            count += 1
    texels = np.empty(count, np.int64)
    views = np.empty(count, np.int64)
    points = np.empty((count, 3), np.float32)
    depths = np.empty(count, np.float32)
    pair = 0
    for entry in flagged:
        texel, byte = entry // suspect.shape[1], entry % suspect.shape[1]
        px, py, pz = _interpolated(texel, corners, barycentrics, vertices)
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
    vertices,
    vertex_normals,
    cameras,
    parameters,
    images,
    mask,
    depth_image,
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
            face_normal = _face_normal(texel, corners, vertices, normal)
            _add_pair(
                texel,
                views[pair],
                point,
                normal,
                face_normal,
                cameras,
                parameters,
                images,
                mask,
                depth_image,
                True,
                values,
                weight,
            )


def _normalise(values, weight):
    """values[t] /= weight[t] where weight[t] > 0."""
    for texel in numba.prange(values.shape[0]):
        if weight[texel] > 0:
            for channel in range(values.shape[1]):
                values[texel, channel] /= weight[texel]


# Signatures: the views' images, mask and depth may be strided (a keyframe's views are every K-th
# image of the IMAGE batch); everything else is C-contiguous.
_SURFACE = "int32[:, ::1], float32[:, ::1], float32[:, ::1]"  # corners, barycentrics, vertices
_VIEWS = "float32[:, ::1], float32[::1], float32[:, :, :, :], boolean[:, :, :], float32[:, :, :]"
_OUT = "float32[:, ::1], float32[::1]"  # values, weight
_gather_unsuspected_kernel = _compiled(
    f"({_SURFACE}, float32[:, ::1], {_VIEWS}, {_OUT}, uint8[:, ::1])", _gather_unsuspected, parallel=True
)
_suspect_pairs_kernel = _compiled(f"(uint8[:, ::1], int64[::1], {_SURFACE}, float32[:, ::1])", _suspect_pairs)
_add_pairs_kernel = _compiled(
    f"(int64[::1], int64[::1], int64[::1], {_SURFACE}, float32[:, ::1], {_VIEWS}, {_OUT})", _add_pairs, parallel=True
)
_normalise_kernel = _compiled(f"({_OUT})", _normalise, parallel=True)
# Runs of the unblocked suspect pairs that _add_pairs adds in parallel.
_RUNS = 64


def gather_keyframe(
    rig: CameraRig,
    surface: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    views: tuple[np.ndarray, np.ndarray, np.ndarray],
    occlusion: float,
    alpha: float,
    rays_blocked: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """One keyframe's depth-tested gather: surface = (corners (T, 3) int32, barycentrics (T, 3),
    vertices (N, 3), welded vertex normals (N, 3)), views = (images (V, H, W, C), mask (V, H, W)
    bool, depth (V, H, W)), all float32 but the ints and the mask, C-contiguous but the views ->
    ((T, C) values, (T,) weight) as the torch path. rays_blocked(points (P, 3), views (P,), depths
    (P,)) -> (P,) bool casts the occlusion rays of the suspect pairs."""
    cameras, parameters = _camera_table(rig, views[0].shape[1], occlusion, alpha)
    num_texels, channels = surface[0].shape[0], views[0].shape[-1]
    values = np.zeros((num_texels, channels), np.float32)
    weight = np.zeros(num_texels, np.float32)
    suspect = np.zeros((num_texels, (rig.num_views + 7) // 8), np.uint8)
    _gather_unsuspected_kernel(*surface, cameras, parameters, *views, values, weight, suspect)
    texels, pair_views, points, depths = _suspect_pairs_kernel(suspect, np.flatnonzero(suspect), *surface[:3], cameras)
    if texels.size:
        unblocked = ~rays_blocked(points, pair_views, depths)
        texels, pair_views = texels[unblocked], pair_views[unblocked]
    if texels.size:
        starts = _texel_runs(texels, _RUNS)
        _add_pairs_kernel(starts, texels, pair_views, *surface, cameras, parameters, *views, values, weight)
    _normalise_kernel(values, weight)
    return values, weight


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
    return cameras, parameters


def _texel_runs(texels: np.ndarray, runs: int) -> np.ndarray:
    """Starts of about `runs` runs of the sorted `texels`, no texel in two runs, and the end."""
    cuts = np.searchsorted(texels, texels[(np.arange(1, runs) * texels.size) // runs])
    return np.unique(np.concatenate([[0], cuts, [texels.size]])).astype(np.int64)
