"""Grasp losses."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from miscgrasp_drake.learning.losses import (
    flip_quaternion,
    grasp_losses,
    quality_loss,
    rotation_error_deg,
    rotation_loss_per_grasp,
)

R_Z_PI = Rotation.from_euler("z", np.pi)


def test_flip_quaternion_is_a_half_turn_about_the_approach_axis():
    q = Rotation.random(20, random_state=0)
    flipped = flip_quaternion(torch.tensor(q.as_quat()))
    ref = (q * R_Z_PI).as_matrix()
    assert np.allclose(Rotation.from_quat(flipped.numpy()).as_matrix(), ref, atol=1e-9)


def test_rotation_loss_is_invariant_to_the_pi_flip_and_to_sign():
    q = torch.tensor(Rotation.random(50, random_state=1).as_quat())
    q_hat = torch.tensor(Rotation.random(50, random_state=2).as_quat())
    base = rotation_loss_per_grasp(q_hat, q)
    assert torch.allclose(base, rotation_loss_per_grasp(q_hat, flip_quaternion(q)))
    assert torch.allclose(base, rotation_loss_per_grasp(q_hat, -q))
    assert torch.allclose(base, rotation_loss_per_grasp(flip_quaternion(q_hat), q))
    assert torch.allclose(rotation_loss_per_grasp(q, flip_quaternion(q)), torch.zeros(50),
                          atol=1e-6)
    assert rotation_error_deg(q, flip_quaternion(q)).abs().max() < 1e-3
    assert (base >= 0).all()


def test_rotation_error_in_degrees():
    q = torch.tensor(Rotation.identity().as_quat())[None]
    q30 = torch.tensor(Rotation.from_euler("x", 30, degrees=True).as_quat())[None]
    assert rotation_error_deg(q30, q).item() == pytest.approx(30.0, abs=1e-3)


def test_quality_weighting_two_to_one():
    logits = torch.zeros(1, 3)
    valid = torch.ones(1, 3)
    pos = quality_loss(logits, torch.tensor([[1.0, 1.0, 1.0]]), valid)
    neg = quality_loss(logits, torch.tensor([[0.0, 0.0, 0.0]]), valid)
    assert pos.item() == pytest.approx(2 * neg.item())
    assert neg.item() == pytest.approx(np.log(2.0))


def test_rotation_and_width_use_positives_only():
    q = torch.tensor(Rotation.random(4, random_state=3).as_quat()).float()[None]
    batch = {"labels": torch.tensor([[1.0, 0.0, 1.0, 0.0]]), "valid": torch.ones(1, 4),
             "rotations": q, "widths": torch.tensor([[5.0, 9.0, 5.0, 9.0]])}
    wrong = torch.tensor(Rotation.random(4, random_state=4).as_quat()).float()[None]
    rot = torch.cat([q[:, :1], wrong[:, 1:2], q[:, 2:3], wrong[:, 3:]], dim=1)
    pred = {"quality": torch.zeros(1, 4), "rotation": rot,
            "width": torch.tensor([[7.0, 0.0, 5.0, 0.0]])}
    out = grasp_losses(pred, batch)
    assert out["loss_rotation"].item() == pytest.approx(0.0, abs=1e-6)
    assert out["loss_width"].item() == pytest.approx(0.01 * (4.0 + 0.0) / 2)
    total = out["loss_quality"] + out["loss_rotation"] + out["loss_width"]
    assert out["loss_grasp"].item() == pytest.approx(total.item())
