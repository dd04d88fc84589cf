"""A stationary Gaussian random field over video frames, with its exact posterior mean.

Each channel is independent with covariance variance * (R kron S): R[k, k'] = rho^|k - k'| across
the K frames, S a periodic (circulant) spatial correlation on the h x w pixel grid whose spectrum
follows an exponential covariance of correlation length l pixels, lambda(f) ~ (1 + (2 pi l |f|)^2)^-3/2,
normalised to mean 1 so the marginal variance is exactly `variance`.

The 2-D DFT diagonalises S and the eigenvectors of R diagonalise the time axis, so for an
observation z = a g + s eps (eps white) the posterior mean E[g | z] is one scalar Wiener gain
a c / (a^2 c + s^2) per (temporal mode, spatial frequency) with c the covariance eigenvalue.
Sampling uses the same circular statistics, so the posterior mean is exact for its samples.
The field is built on the CPU in float64 and kept, in float32, on the device it is built for; its
samples draw their white noise from a CPU generator, so they are the same draws on every device.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True, eq=False)
class StationaryVideoField:
    # (h, w // 2 + 1) float32 eigenvalues of S on the half-spectrum of rfft2 (mean 1 over the full grid)
    spectrum: torch.Tensor
    temporal_modes: torch.Tensor  # (K, K) float32 orthonormal eigenvectors of R, one per column
    temporal_eigenvalues: torch.Tensor  # (K,) float32
    variance: float
    height: int
    width: int

    @property
    def num_frames(self) -> int:
        return int(self.temporal_eigenvalues.shape[0])

    def eigenvalues(self) -> torch.Tensor:
        """(K, h, w // 2 + 1) covariance eigenvalue of each (temporal mode, frequency)."""
        return self.variance * self.temporal_eigenvalues[:, None, None] * self.spectrum[None]

    @property
    def device(self) -> torch.device:
        return self.spectrum.device

    def sample(self, batch: int, channels: int, generator: torch.Generator) -> torch.Tensor:
        """(batch, K, channels, h, w) float32 draws of the field, on its device; `generator` is a CPU one."""
        white = torch.randn(batch, self.num_frames, channels, self.height, self.width, generator=generator)
        return self._filter(white.to(self.device), self.eigenvalues().sqrt())

    def posterior_mean(self, observation: torch.Tensor, a: float, s: float) -> torch.Tensor:
        """E[g | observation = a g + s eps] for observations (B, K, C, h, w)."""
        if a == 0:
            return torch.zeros_like(observation)
        if s == 0:
            return observation / a
        c = self.eigenvalues()
        return self._filter(observation, a * c / (a * a * c + s * s))

    def _filter(self, x: torch.Tensor, gain: torch.Tensor) -> torch.Tensor:
        """Apply a real gain (K, h, w // 2 + 1) in the (temporal mode, frequency) basis."""
        modes = torch.einsum("kj,bkchw->bjchw", self.temporal_modes, x)
        spectrum = torch.fft.rfft2(modes, norm="ortho") * gain[None, :, None]
        filtered = torch.fft.irfft2(spectrum, s=(self.height, self.width), norm="ortho")
        return torch.einsum("kj,bjchw->bkchw", self.temporal_modes, filtered)


def spatial_spectrum(height: int, width: int, correlation_length: float) -> torch.Tensor:
    """(h, w) eigenvalues of the exponential-like circulant correlation, mean 1, full DFT grid."""
    fy = torch.fft.fftfreq(height, dtype=torch.float64)[:, None]
    fx = torch.fft.fftfreq(width, dtype=torch.float64)[None, :]
    radius = (fy**2 + fx**2).sqrt()
    spectrum = (1.0 + (2 * math.pi * correlation_length * radius) ** 2) ** -1.5
    return spectrum / spectrum.mean()


def temporal_correlation_matrix(num_frames: int, correlation: float) -> torch.Tensor:
    """(K, K) float64 rho^|k - k'|."""
    k = torch.arange(num_frames, dtype=torch.float64)
    return correlation ** (k[:, None] - k[None, :]).abs()


def build_video_field(
    num_frames: int,
    height: int,
    width: int,
    correlation_length: float,
    temporal_correlation: float,
    variance: float,
    device: torch.device | str = "cpu",
) -> StationaryVideoField:
    if correlation_length < 0 or not 0 <= temporal_correlation < 1 or variance <= 0:
        raise ValueError("need correlation_length >= 0, 0 <= temporal_correlation < 1 and variance > 0")
    eigenvalues, modes = torch.linalg.eigh(temporal_correlation_matrix(num_frames, temporal_correlation))
    spectrum = spatial_spectrum(height, width, correlation_length)[:, : width // 2 + 1]
    return StationaryVideoField(
        spectrum=spectrum.float().to(device),
        temporal_modes=modes.float().to(device),
        temporal_eigenvalues=eigenvalues.clamp_min(0).float().to(device),
        variance=float(variance),
        height=int(height),
        width=int(width),
    )
