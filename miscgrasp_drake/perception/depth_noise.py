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

Checked against GIGA's own ``apply_dex_noise`` (``vgn/utils/misc.py`` of GIGA, called with
``add_noise='dex'`` in ``ClutterRemovalSim.acquire_tsdf``). Gamma shape 1000 / scale 0.001,
field σ = 5 mm and the ×4 coarser grid agree. ``DexNoise()`` ("dex") differs in three ways:

1. GIGA adds the correlated field to only half of the images (``gp_rate=0.5``: a fresh coin
   per image); "dex" adds it to every image.
2. GIGA upsamples the field *bilinearly* (``skimage.transform.resize``, ``order=1``,
   ``mode="constant"``: zero beyond the outer coarse samples, so the outermost pixels fade
   towards 0); "dex" upsamples bicubically with edge replication.
3. GIGA adds both noises to every pixel, background included, and never clamps; here
   missing pixels stay missing and readings stay positive (no effect inside the workspace:
   GIGA's background is the renderer's far plane, 2 m away).

``DexNoise.giga()`` ("dex-giga", the ``giga`` protocol's model) reproduces 1 and 2; 3 is
kept, as it only concerns pixels that carry no depth.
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
        gp_rate: probability that an image gets the additive field (GIGA: 0.5).
        upsample: ``bicubic`` (edge-replicating) or ``bilinear`` (GIGA's: zero beyond the
            coarse grid's outer samples).
    """

    gamma_shape: float = 1000.0
    gp_sigma: float = 0.005
    gp_rescale: float = 4.0
    per_pixel_gamma: bool = False
    gp_rate: float = 1.0
    upsample: str = "bicubic"

    def __post_init__(self):
        if self.upsample not in ("bicubic", "bilinear"):
            raise ValueError(f"DexNoise.upsample must be bicubic or bilinear, got "
                             f"{self.upsample!r}")
        if not 0.0 <= self.gp_rate <= 1.0:
            raise ValueError(f"DexNoise.gp_rate must be in [0, 1], got {self.gp_rate}")

    @classmethod
    def giga(cls) -> DexNoise:
        """GIGA's ``apply_dex_noise`` as released: the field on half of the images, bilinear."""
        return cls(gp_rate=0.5, upsample="bilinear")

    def apply(self, depth: np.ndarray, rng: np.random.Generator, *,
              focal_px: float | None = None) -> np.ndarray:
        """Noisy copy of ``depth``; ``focal_px`` is accepted for interface symmetry, unused."""
        del focal_px
        d = _checked(depth)
        m = _valid(d)
        h, w = d.shape
        size = (h, w) if self.per_pixel_gamma else None
        mult = rng.gamma(self.gamma_shape, 1.0 / self.gamma_shape, size=size)
        noisy = d.astype(np.float64) * mult
        # (The coin is drawn only when it can fail, so "dex" keeps its random stream.)
        if self.gp_rate >= 1.0 or rng.random() < self.gp_rate:
            gh = max(1, int(h / self.gp_rescale))
            gw = max(1, int(w / self.gp_rescale))
            coarse = rng.normal(0.0, self.gp_sigma, size=(gh, gw))
            if self.upsample == "bicubic":
                # Bicubic spline to exactly (h, w); "nearest" keeps the borders unbiased.
                field = ndimage.zoom(coarse, (h / gh, w / gw), order=3, mode="nearest",
                                     grid_mode=True)
            else:  # skimage.transform.resize(order=1, mode="constant"), as GIGA
                field = ndimage.zoom(coarse, (h / gh, w / gw), order=1, mode="grid-constant",
                                     cval=0.0, grid_mode=True)
            noisy = noisy + field[:h, :w]
        d[m] = np.maximum(noisy[m], 1e-6)
        return d


DepthNoise = D435Noise | DexNoise


def make_depth_noise(kind: str | None) -> D435Noise | DexNoise | None:
    """A noise model by name: ``None``/``"none"`` (off), ``"d435"``, ``"dex"`` or
    ``"dex-giga"`` (``DexNoise.giga()``, GIGA's released code)."""
    if kind is None or kind == "none":
        return None
    if kind == "d435":
        return D435Noise()
    if kind == "dex":
        return DexNoise()
    if kind == "dex-giga":
        return DexNoise.giga()
    raise ValueError(f"unknown depth-noise model {kind!r}; expected 'none', 'd435', 'dex' or "
                     f"'dex-giga'")


def apply_depth_noise(depth: np.ndarray, model: D435Noise | DexNoise | None,
                      rng: np.random.Generator, *, focal_px: float = 386.0) -> np.ndarray:
    """``model.apply(depth, rng)``, or an unchanged copy when ``model`` is ``None``."""
    if model is None:
        return _checked(depth)
    return model.apply(depth, rng, focal_px=focal_px)
