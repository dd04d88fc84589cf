"""Small scenes for the sampler tests: meshes with UVs rendered into Views, and the analytic prior
on a part of a longer schedule (a run split into segments)."""

from __future__ import annotations

import math

import torch

from tex4d_core.backends.analytic_prior import AnalyticPriorDenoiser
from tex4d_core.backends.schedules import NoiseSchedule
from tex4d_core.mesh.mesh_sequence import MeshSequence
from tex4d_core.views import Views
from tex4d_core.views.cameras import CameraRig
from tex4d_core.views.gbuffer import render_gbuffers


def _sequence(vertices: torch.Tensor, faces: torch.Tensor, uvs: torch.Tensor, name: str) -> MeshSequence:
    return MeshSequence(
        vertices=vertices.float(),
        faces=faces.long(),
        fps=24.0,
        frame_times=torch.arange(vertices.shape[0], dtype=torch.float64) / 24.0,
        name=name,
        uvs=uvs.float(),
    )


def screen_quad(frames: int) -> MeshSequence:
    """The square [-1, 1]^2 at z = 0 facing +z, UV (x + 1) / 2, (y + 1) / 2, still over `frames` frames."""
    corners = torch.tensor([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    faces = torch.tensor([[0, 1, 2], [0, 2, 3]])
    return _sequence(corners[None].expand(frames, -1, -1), faces, (corners[:, :2] + 1) / 2, "quad")


def wobbling_sphere(frames: int, segments: int = 24, rings: int = 12) -> MeshSequence:
    """A longitude/latitude UV sphere (seam at u = 0 / 1) that squashes and turns a little over time."""
    v, u = torch.meshgrid(torch.linspace(1, 0, rings + 1), torch.linspace(0, 1, segments + 1), indexing="ij")
    theta, phi = (1 - v) * math.pi, u * 2 * math.pi
    points = torch.stack(
        [torch.sin(theta) * torch.sin(phi), torch.cos(theta), torch.sin(theta) * torch.cos(phi)], -1
    ).reshape(-1, 3)
    r, c = torch.meshgrid(torch.arange(rings), torch.arange(segments), indexing="ij")
    a = (r * (segments + 1) + c).reshape(-1)
    faces = torch.cat(
        [torch.stack([a, a + segments + 1, a + 1], -1), torch.stack([a + 1, a + segments + 1, a + segments + 2], -1)]
    )
    time = torch.arange(frames, dtype=torch.float32)[:, None]
    angle = 0.05 * time
    squash = 1 + 0.1 * torch.sin(0.5 * time)
    x = points[None, :, 0] * torch.cos(angle) + points[None, :, 2] * torch.sin(angle)
    z = -points[None, :, 0] * torch.sin(angle) + points[None, :, 2] * torch.cos(angle)
    vertices = torch.stack([x * squash, points[None, :, 1] / squash, z * squash], -1)
    return _sequence(vertices, faces, torch.stack([u, v], -1).reshape(-1, 2), "sphere")


def orthographic_front_rig(half_extent: float = 1.0) -> CameraRig:
    return CameraRig(
        azimuths_deg=(0.0,),
        elevations_deg=(0.0,),
        distances=(3.0,),
        projection="orthographic",
        ortho_half_extent=half_extent,
    )


def ring_rig(num_views: int, distance: float = 3.2) -> CameraRig:
    return CameraRig(
        azimuths_deg=tuple(360.0 * v / num_views for v in range(num_views)),
        elevations_deg=(0.0,) * num_views,
        distances=(distance,) * num_views,
        fov_deg=50.0,
    )


def render_views(mesh: MeshSequence, rig: CameraRig, keyframes, latent_size: int, compression: int) -> Views:
    keyframes = torch.as_tensor(list(keyframes), dtype=torch.int64)
    latent = render_gbuffers(mesh, rig, keyframes, latent_size, full=True)
    rgb = render_gbuffers(mesh, rig, keyframes, latent_size * compression, full=False)
    return Views(mesh=mesh, rig=rig, keyframes=keyframes, latent=latent, rgb=rgb)


class ScheduleSlice(AnalyticPriorDenoiser):
    """The analytic prior (3 channels, 2x spatial compression) sampled on steps first..last of a longer
    schedule (what each of two experts gets from ComfyUI's sigmas)."""

    def __init__(self, full: NoiseSchedule, first: int, last: int):
        super().__init__(latent_channels=3, spatial_compression=2)
        self.part = NoiseSchedule(
            timesteps=full.timesteps[first:last],
            signal=full.signal[first : last + 1],
            noise=full.noise[first : last + 1],
            family=full.family,
        )

    def schedule(self, steps):
        assert steps == self.part.num_steps
        return self.part
