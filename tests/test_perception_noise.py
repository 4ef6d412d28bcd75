"""Depth-noise models: statistics, seeding, missing pixels."""

from __future__ import annotations

import numpy as np
import pytest

from miscgrasp_drake.perception.depth_noise import (
    D435Noise,
    DexNoise,
    apply_depth_noise,
    make_depth_noise,
)

H, W = 480, 640


def _image(z=1.0):
    d = np.full((H, W), z, np.float32)
    d[0, :5] = [0.0, np.nan, np.inf, -np.inf, 0.0]
    return d


def _same_missing(a, b):
    for v in (0.0,):
        assert np.array_equal(a == v, b == v)
    assert np.array_equal(np.isnan(a), np.isnan(b)) and np.array_equal(np.isinf(a), np.isinf(b))


def test_off_by_default():
    assert make_depth_noise(None) is None and make_depth_noise("none") is None
    d = _image()
    out = apply_depth_noise(d, None, np.random.default_rng(0))
    np.testing.assert_array_equal(out, d)
    assert out is not d
    with pytest.raises(ValueError, match="unknown depth-noise"):
        make_depth_noise("kinect")


def test_d435_noise_statistics():
    model = make_depth_noise("d435")
    assert isinstance(model, D435Noise)
    d = _image(1.0)
    out = model.apply(d, np.random.default_rng(1), focal_px=386.0)
    _same_missing(out, d)
    np.testing.assert_array_equal(d, _image(1.0))  # input untouched
    valid = np.isfinite(d) & (d > 0)
    sigma = 1.0 ** 2 * 0.08 / (386.0 * 0.05)
    assert np.std(out[valid]) == pytest.approx(sigma, rel=0.02)
    assert abs(np.mean(out[valid]) - 1.0) < 1e-4
    # Quadratic growth with depth.
    far = model.apply(_image(2.0), np.random.default_rng(1), focal_px=386.0)
    assert np.std(far[valid]) == pytest.approx(4 * sigma, rel=0.02)
    same = model.apply(d, np.random.default_rng(1), focal_px=386.0)
    np.testing.assert_array_equal(out, same)


def test_dex_noise_is_smooth_and_seeded():
    model = make_depth_noise("dex")
    assert isinstance(model, DexNoise)
    d = _image(1.0)
    rng = np.random.default_rng(2)
    out = model.apply(d, rng)
    _same_missing(out, d)
    valid = np.isfinite(d) & (d > 0)
    again = model.apply(d, np.random.default_rng(2))
    np.testing.assert_array_equal(out, again)
    # One gamma factor per image (mean 1, σ ≈ 3 %) plus a smooth additive field of σ ≈ 5 mm.
    field = out[1:, :] - np.median(out[1:, :])
    assert 0.002 < np.std(field) < 0.006
    # Spatially correlated over ~4 pixels: neighbours differ by ~0.4 σ (white noise: 1.41 σ).
    assert np.std(np.diff(out[1:, :], axis=1)) < 0.5 * np.std(field)
    factors = [np.median(model.apply(d, np.random.default_rng(s))[valid]) for s in range(40)]
    assert np.std(factors) == pytest.approx(np.sqrt(1 / 1000), rel=0.35)
    per_pixel = DexNoise(per_pixel_gamma=True, gp_sigma=0.0).apply(d, rng)
    assert np.std(per_pixel[valid]) == pytest.approx(np.sqrt(1 / 1000), rel=0.05)


def test_noise_rejects_non_images():
    with pytest.raises(ValueError, match="2-D"):
        D435Noise().apply(np.ones(5), np.random.default_rng(0))
