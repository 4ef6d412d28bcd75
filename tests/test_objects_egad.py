"""EGAD shape-complexity metric."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from miscgrasp_drake.objects.egad import angular_deficits, deficit_entropy, shape_complexity


def test_cube_corners_have_deficit_half_pi_and_zero_entropy():
    cube = trimesh.creation.box((1, 1, 1))  # 8 vertices, 12 triangles
    np.testing.assert_allclose(angular_deficits(cube), np.pi / 2)
    assert shape_complexity(cube) == 0.0
    # Subdividing adds face and edge vertices with Φ = 0: two bins, still low.
    fine = cube.subdivide().subdivide()
    h = shape_complexity(fine)
    assert 0.0 < h < 1.0
    # Gauss–Bonnet: the deficits of a closed genus-0 surface sum to 4π.
    assert angular_deficits(fine).sum() == pytest.approx(4 * np.pi)


def test_noisy_sphere_is_complex():
    rng = np.random.default_rng(0)
    sphere = trimesh.creation.icosphere(subdivisions=4)
    smooth = shape_complexity(sphere)
    noisy = sphere.copy()
    noisy.vertices = noisy.vertices * (1 + 0.05 * rng.standard_normal((len(noisy.vertices), 1)))
    assert shape_complexity(noisy) > 6.0 > smooth


def test_entropy_bounds():
    assert deficit_entropy(np.zeros(10)) == 0.0
    uniform = np.linspace(-2 * np.pi, 2 * np.pi, 512, endpoint=False) + 1e-6
    assert deficit_entropy(uniform) == pytest.approx(9.0)


def test_egad_complexity_rises_with_the_digit(objects_root):
    """The digit of an EGAD name encodes shape complexity (A0 simplest, G6 most complex)."""
    egad = objects_root / "egad_eval"
    h = {n: shape_complexity(egad / f"{n}.obj") for n in ("A0", "G0", "A6", "G6")}
    assert h["G6"] > h["A0"] + 2.0
    assert min(h["A6"], h["G6"]) > max(h["A0"], h["G0"])
