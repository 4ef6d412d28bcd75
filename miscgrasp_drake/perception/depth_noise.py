"""Optional depth-noise models for simulated depth images (off by default).

Both models take a depth image (H, W) in metres and return a noisy copy; pixels that are
missing (0, NaN, ±inf) stay exactly as they were. All randomness comes from the
``numpy.random.Generator`` passed in, so a scene seed reproduces the noise.

* ``D435Noise``: an active-stereo model. Depth RMS error grows with the square of depth,
  ``σ(z) = z² · subpixel / (f_px · B)`` (Intel's RMS-error formula with baseline ``B`` = 50 mm and
  subpixel accuracy 0.08), applied as independent Gaussian noise per pixel.
* ``DexNoise``: the "dex" model GIGA uses (after Dex-Net): one multiplicative gamma factor per
  image (shape 1000, scale 1/1000, so mean 1 and σ ≈ 3 %), plus spatially correlated additive
  noise: Gaussian samples (σ = 5 mm) on a grid four times coarser than the image, upsampled
  bicubically to full size. The smooth field stands in for Dex-Net's Gaussian-process noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


def _valid(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


def _checked(depth: np.ndarray) -> np.ndarray:
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueError(f"depth image must be 2-D (H, W), got shape {d.shape}")
    return d.astype(np.float32, copy=True)


@dataclass(frozen=True)
class D435Noise:
    """Depth-dependent Gaussian noise of an active stereo camera.

    Args:
        baseline: stereo baseline B (m).
        subpixel: subpixel disparity accuracy (pixels RMS).
        focal_px: focal length in pixels; ``None`` takes ``fx`` from the call.
    """

    baseline: float = 0.05
    subpixel: float = 0.08
    focal_px: float | None = None

    def sigma(self, z: np.ndarray, focal_px: float) -> np.ndarray:
        """RMS depth error (m) at depth ``z`` (m)."""
        f = self.focal_px if self.focal_px is not None else focal_px
        return np.asarray(z) ** 2 * self.subpixel / (f * self.baseline)

    def apply(self, depth: np.ndarray, rng: np.random.Generator, *,
              focal_px: float = 386.0) -> np.ndarray:
        d = _checked(depth)
        m = _valid(d)
        z = d[m].astype(np.float64)
        noisy = z + rng.standard_normal(z.shape) * self.sigma(z, focal_px)
        # Noise must not push a reading behind the camera; clamp to a tiny positive depth.
        d[m] = np.maximum(noisy, 1e-6)
        return d


@dataclass(frozen=True)
class DexNoise:
    """GIGA's "dex" noise: multiplicative gamma plus smooth correlated additive noise.

    Args:
        gamma_shape: shape k of the multiplicative gamma factor (scale 1/k, mean 1).
        gp_sigma: standard deviation of the additive field (m).
        gp_rescale: the additive field is drawn on a grid this many times coarser.
        per_pixel_gamma: GIGA draws one gamma factor per image; ``True`` draws one per pixel.
    """

    gamma_shape: float = 1000.0
    gp_sigma: float = 0.005
    gp_rescale: float = 4.0
    per_pixel_gamma: bool = False

    def apply(self, depth: np.ndarray, rng: np.random.Generator, *,
              focal_px: float | None = None) -> np.ndarray:
        """Noisy copy of ``depth``; ``focal_px`` is accepted for interface symmetry, unused."""
        del focal_px
        d = _checked(depth)
        m = _valid(d)
        h, w = d.shape
        size = (h, w) if self.per_pixel_gamma else None
        mult = rng.gamma(self.gamma_shape, 1.0 / self.gamma_shape, size=size)
        gh = max(1, int(h / self.gp_rescale))
        gw = max(1, int(w / self.gp_rescale))
        coarse = rng.normal(0.0, self.gp_sigma, size=(gh, gw))
        # Bicubic spline upsampling to exactly (h, w); "nearest" keeps the borders unbiased.
        field = ndimage.zoom(coarse, (h / gh, w / gw), order=3, mode="nearest", grid_mode=True)
        field = field[:h, :w]
        noisy = d.astype(np.float64) * mult + field
        d[m] = np.maximum(noisy[m], 1e-6)
        return d


DepthNoise = D435Noise | DexNoise


def make_depth_noise(kind: str | None) -> D435Noise | DexNoise | None:
    """A noise model by name: ``None``/``"none"`` (off), ``"d435"`` or ``"dex"``."""
    if kind is None or kind == "none":
        return None
    if kind == "d435":
        return D435Noise()
    if kind == "dex":
        return DexNoise()
    raise ValueError(f"unknown depth-noise model {kind!r}; expected 'none', 'd435' or 'dex'")


def apply_depth_noise(depth: np.ndarray, model: D435Noise | DexNoise | None,
                      rng: np.random.Generator, *, focal_px: float = 386.0) -> np.ndarray:
    """``model.apply(depth, rng)``, or an unchanged copy when ``model`` is ``None``."""
    if model is None:
        return _checked(depth)
    return model.apply(depth, rng, focal_px=focal_px)
