"""Grasp losses (VGN's, with MISCGrasp's 2:1 quality weighting), paper §III-E and FACTS.

Predictions and targets are per grasp: quality logits (…), quaternions xyzw (…, 4), widths in
voxel units (…). Rotation and width terms are averaged over positives only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class LossWeights:
    """Args: positive/negative quality weights, rotation factor (1 in VGN and the paper),
    width factor (0.01 in VGN), occupancy."""

    positive: float = 2.0
    negative: float = 1.0
    width: float = 0.01
    occupancy: float = 1.0
    rotation: float = 1.0


def flip_quaternion(q: torch.Tensor) -> torch.Tensor:
    """``q ⊗ R_z(π)`` for xyzw quaternions: the same grasp turned about its approach axis."""
    x, y, z, w = q.unbind(-1)
    return torch.stack([y, -x, w, -z], dim=-1)


def quality_loss(logits: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor,
                 weights: LossWeights = LossWeights()) -> torch.Tensor:
    """Binary cross-entropy on logits, weight 2 for positives and 1 for negatives."""
    w = torch.where(labels > 0.5, weights.positive, weights.negative) * valid
    bce = F.binary_cross_entropy_with_logits(logits.float(), labels.float(), reduction="none")
    return (w * bce).sum() / valid.sum().clamp(min=1)


def rotation_loss_per_grasp(q_pred: torch.Tensor, q_true: torch.Tensor) -> torch.Tensor:
    """``min(1 − |⟨q̂, q⟩|, 1 − |⟨q̂, q·R_z(π)⟩|)`` per grasp."""
    q_pred = q_pred.float()
    q_true = q_true.float()
    d0 = 1.0 - (q_pred * q_true).sum(-1).abs()
    d1 = 1.0 - (q_pred * flip_quaternion(q_true)).sum(-1).abs()
    return torch.minimum(d0, d1)


def rotation_error_deg(q_pred: torch.Tensor, q_true: torch.Tensor) -> torch.Tensor:
    """Angle (degrees) between predicted and labelled orientation, the π flip allowed."""
    dot = torch.maximum((q_pred * q_true).sum(-1).abs(),
                        (q_pred * flip_quaternion(q_true)).sum(-1).abs())
    return torch.rad2deg(2.0 * torch.acos(dot.clamp(max=1.0)))


def grasp_losses(pred: dict[str, torch.Tensor], batch: dict[str, torch.Tensor],
                 weights: LossWeights = LossWeights()) -> dict[str, torch.Tensor]:
    """The loss terms and their sum ``loss`` (without the contrastive term).

    ``batch`` holds ``labels`` (B, M), ``rotations`` (B, M, 4), ``widths`` (B, M) in voxels,
    ``valid`` (B, M) and optionally ``occupancy`` (B, P) targets with ``pred["occupancy"]``.
    """
    labels = batch["labels"].float()
    valid = batch["valid"].float()
    pos = labels * valid
    n_pos = pos.sum().clamp(min=1)
    out = {"loss_quality": quality_loss(pred["quality"], labels, valid, weights)}
    rot = rotation_loss_per_grasp(pred["rotation"], batch["rotations"])
    out["loss_rotation"] = (pos * rot).sum() / n_pos
    err_w = (pred["width"].float() - batch["widths"].float()) ** 2
    out["loss_width"] = weights.width * (pos * err_w).sum() / n_pos
    total = out["loss_quality"] + weights.rotation * out["loss_rotation"] + out["loss_width"]
    if "occupancy" in pred and "occupancy" in batch:
        out["loss_occupancy"] = weights.occupancy * F.binary_cross_entropy_with_logits(
            pred["occupancy"].float(), batch["occupancy"].float())
        total = total + out["loss_occupancy"]
    out["loss_grasp"] = total
    return out
