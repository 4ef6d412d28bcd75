"""Checkpoints that describe themselves, written atomically and read without pickled code.

Layout under ``RUN_DIR/checkpoints/``:

* ``step_00001000.safetensors``: the network weights; the safetensors header metadata holds
  ``format``, ``net_config`` and ``train_config`` (JSON) and ``step``. ``load_network`` needs
  only this file.
* ``step_00001000.state.pt``: the training state (optimizer, scheduler, grad scaler,
  contrastive head and memory bank, RNG states, step), a plain container of tensors and
  numbers read back with ``torch.load(weights_only=True)``.
* ``latest.json``: names the newest complete pair; it is replaced last, so a run killed while
  writing still resumes from the previous checkpoint.

A ``.pt`` file holding ``{"format", "net_config", "state_dict"}`` is also accepted by
:func:`load_network` (for interchange); anything that needs unpickling of code is refused.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from miscgrasp_drake import MODELS_DIR

# ``atomic_write`` here takes a path-writer (re-exported: learning.train and the release tool).
from miscgrasp_drake.atomic import atomic_write_path as atomic_write
from miscgrasp_drake.errors import InputValueError, UserError, check_grid, check_range
from miscgrasp_drake.learning.base import GraspNetwork
from miscgrasp_drake.learning.config import NetConfig
from miscgrasp_drake.learning.networks import build_network

if TYPE_CHECKING:
    from miscgrasp_drake.learning.detection import DetectionOptions

log = logging.getLogger(__name__)

FORMAT = "miscgrasp-checkpoint/1"
CHECKPOINT_DIR = "checkpoints"
LATEST = "latest.json"


class CheckpointError(UserError, RuntimeError):
    """A checkpoint that is malformed, does not match its config, or is not allowed."""


def save_checkpoint(run_dir: str | Path, net: GraspNetwork, *, step: int,
                    train_config: dict[str, Any] | None = None,
                    training_state: dict[str, Any] | None = None,
                    keep_last: int | None = 3, keep_every: int = 0) -> Path:
    """Write weights (+ training state) for ``step`` and point ``latest.json`` at them.

    Returns the path of the weights file. Older checkpoints beyond ``keep_last`` are removed,
    except the weights of steps that are multiples of ``keep_every`` (> 0): the points of a
    learning curve.
    """
    ckpt_dir = Path(run_dir) / CHECKPOINT_DIR
    stem = f"step_{step:08d}"
    weights = ckpt_dir / f"{stem}.safetensors"
    tensors = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    metadata = {
        "format": FORMAT,
        "net_config": json.dumps(net.config.to_dict()),
        "train_config": json.dumps(train_config or {}),
        "step": str(step),
    }
    atomic_write(weights, lambda p: save_file(tensors, str(p), metadata=metadata))
    entry = {"step": step, "weights": weights.name}
    if training_state is not None:
        state = ckpt_dir / f"{stem}.state.pt"
        atomic_write(state, lambda p: torch.save(training_state, p))
        entry["state"] = state.name
    atomic_write(ckpt_dir / LATEST, lambda p: p.write_text(json.dumps(entry)))
    if keep_last:
        _prune(ckpt_dir, keep_last, keep_every)
    log.info("saved checkpoint %s", weights)
    return weights


def _prune(ckpt_dir: Path, keep_last: int, keep_every: int = 0) -> None:
    stems = sorted({p.name.split(".")[0] for p in ckpt_dir.glob("step_*.safetensors")})
    for stem in stems[:-keep_last]:
        kept = keep_every > 0 and int(stem.removeprefix("step_")) % keep_every == 0
        for p in ckpt_dir.glob(f"{stem}.*"):
            if not (kept and p.name.endswith(".safetensors")):
                p.unlink()


def latest_checkpoint(run_dir: str | Path) -> dict[str, Any] | None:
    """``{"step", "weights": Path, "state": Path | None}`` of the newest checkpoint, if any."""
    ckpt_dir = Path(run_dir) / CHECKPOINT_DIR
    latest = ckpt_dir / LATEST
    if not latest.is_file():
        return None
    try:
        entry = json.loads(latest.read_text())
        out = {"step": int(entry["step"]), "weights": ckpt_dir / entry["weights"],
               "state": ckpt_dir / entry["state"] if "state" in entry else None}
    except (ValueError, KeyError, TypeError) as e:
        raise CheckpointError(f"{latest} is malformed: {e}") from e
    return out


#: The package of the released checkpoints' URIs, ``package://miscgrasp_models/checkpoints/…``
#: (``models/package.xml``, whose folder is ``MODELS_DIR``).
MODELS_PACKAGE = "miscgrasp_models"


def checkpoint_path(url: str | Path) -> Path:
    """The file or run folder a checkpoint reference names (it need not exist):
    ``package://miscgrasp_models/...`` under ``MODELS_DIR``, as Drake's package map resolves
    the models' ``package.xml`` (here without Drake: training and the benchmark run without
    it), else the path with ``~`` expanded. The one resolver of checkpoint references: the
    scenario's ``grasping.checkpoint`` (``closed_loop.resolve_checkpoint``) and everything
    that reads a checkpoint here."""
    text = os.fspath(url)
    if not text.startswith("package://"):
        return Path(os.path.expanduser(text))
    package, _, rest = text.removeprefix("package://").partition("/")
    if package != MODELS_PACKAGE or not rest:
        raise CheckpointError(f"{text}: checkpoints resolve in package://{MODELS_PACKAGE}/... "
                              f"({MODELS_DIR}), not in package://{package}")
    return MODELS_DIR / rest


def _resolve(path: str | Path) -> Path:
    path = checkpoint_path(path)
    if path.is_dir():
        entry = latest_checkpoint(path)
        if entry is None:
            raise CheckpointError(f"{path} holds no checkpoint ({CHECKPOINT_DIR}/{LATEST})")
        return entry["weights"]
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    return path


def _looks_like_safetensors(path: Path) -> bool:
    """A safetensors file whatever its name: an 8-byte header length, then a JSON object
    (a link or a copy named without the suffix must not fall through to ``torch.load``)."""
    try:
        with open(path, "rb") as f:
            head = f.read(9)
    except OSError:
        return False
    return len(head) == 9 and head[8:9] == b"{" and 0 < int.from_bytes(head[:8], "little") < 1 << 30


def read_checkpoint(path: str | Path) -> tuple[NetConfig, dict[str, Any], int,
                                               dict[str, torch.Tensor]]:
    """``(net_config, train_config, step, state_dict)`` of a checkpoint file or run dir.

    A safetensors file must be named ``*.safetensors`` (its calibrated detection threshold
    is read only from such files); the header's grid must be one a network can run on: a
    ``resolution`` that is a positive multiple of 8 whose grid fits in memory, a finite
    positive ``workspace_size``.
    """
    path = _resolve(path)
    if path.suffix != ".safetensors" and _looks_like_safetensors(path):
        raise CheckpointError(
            f"{path}: a safetensors checkpoint named {path.suffix or 'without a suffix'}: name "
            f"it *.safetensors (under another name its calibrated detection threshold is not "
            f"read and detection falls back to {PAPER_THRESHOLD})")
    if path.suffix == ".safetensors":
        try:
            with safe_open(str(path), framework="pt", device="cpu") as f:
                meta = f.metadata() or {}
                tensors = {k: f.get_tensor(k) for k in f.keys()}
        except (SafetensorError, OSError, ValueError) as e:
            raise CheckpointError(f"{path} is not a readable safetensors file: {e}") from e
        if meta.get("format") != FORMAT:
            raise CheckpointError(f"{path}: unknown checkpoint format {meta.get('format')!r}")
        try:
            net_dict = json.loads(meta["net_config"])
            train_config = json.loads(meta.get("train_config", "{}"))
            step = int(meta.get("step", 0))
        except (KeyError, ValueError) as e:
            raise CheckpointError(f"{path}: malformed metadata: {e}") from e
    else:
        try:
            obj = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # UnpicklingError for code, others for garbage
            raise CheckpointError(
                f"{path} refused: not a plain tensor/number container loadable with "
                f"weights_only=True (pickled code or a corrupt file): {e}") from e
        if not isinstance(obj, dict) or obj.get("format") != FORMAT or "state_dict" not in obj:
            raise CheckpointError(f"{path}: not a {FORMAT} checkpoint")
        net_dict, tensors = obj.get("net_config"), obj["state_dict"]
        train_config, step = obj.get("train_config", {}), int(obj.get("step", 0))
    if isinstance(net_dict, dict) and net_dict.get("architecture") == "miscgrasp":
        # Checkpoints written before ``up_kernel`` existed decoded with kernel-2 up-convs.
        net_dict = {"up_kernel": 2, **net_dict}
    try:
        config = NetConfig.from_dict(net_dict)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: invalid net_config: {e}") from e
    try:  # before any grid is allocated: a 4000³ header would take the machine's memory
        check_grid("net_config.resolution", config.resolution, multiple_of=8)
        check_range("net_config.workspace_size", config.workspace_size, lo=0, lo_open=True)
    except InputValueError as e:
        raise CheckpointError(f"{path}: {e}") from None
    return config, train_config, step, tensors


#: Header keys of the two detection calibrations a release can carry: on labelled validation
#: grasps (for VGN's detection) and on simulated rounds (for detection with the checks).
CALIBRATION_KEYS = {False: "detection_calibration", True: "checked_detection_calibration"}


def detection_calibration(path: str | Path, checks: bool = False) -> dict[str, Any] | None:
    """The detection threshold a released checkpoint carries, with how it was chosen.

    ``{"threshold": t, "method": ..., ...}`` from the safetensors header, or None for
    checkpoints without one (training checkpoints, older releases). ``checks`` False: the
    ``detection_calibration`` chosen on labelled validation grasps (``release_checkpoint.py``),
    for VGN's detection; True: the ``checked_detection_calibration`` chosen on simulated
    rounds of the training objects with the geometric checks on
    (``record_checked_threshold.py``, ``evaluation.threshold_sweep``).
    """
    path = _resolve(path)
    if path.suffix != ".safetensors":
        return None
    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            meta = f.metadata() or {}
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{path} is not a readable safetensors file: {e}") from e
    key = CALIBRATION_KEYS[bool(checks)]
    if key not in meta:
        return None
    try:
        cal = json.loads(meta[key])
        cal["threshold"] = float(cal["threshold"])
    except (KeyError, ValueError, TypeError) as e:
        raise CheckpointError(f"{path}: malformed {key}: {e}") from e
    if not 0.0 < cal["threshold"] < 1.0:
        raise CheckpointError(f"{path}: detection threshold {cal['threshold']} outside (0, 1)")
    return cal


def write_header_entry(path: str | Path, key: str, value: dict) -> Path:
    """Rewrites a safetensors checkpoint with ``key`` set to ``value`` (JSON) in its header;
    the tensors and every other entry stay as they are (atomic: a kill leaves the old file)."""
    path = _resolve(path)
    if path.suffix != ".safetensors":
        raise CheckpointError(f"{path}: header entries live in .safetensors files only")
    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            meta = dict(f.metadata() or {})
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{path} is not a readable safetensors file: {e}") from e
    meta[key] = json.dumps(value)
    atomic_write(path, lambda p: save_file(tensors, str(p), metadata=meta))
    return path


def weights_sha256(path: str | Path) -> str | None:
    """SHA-256 of a safetensors checkpoint's tensors (names, dtypes, shapes and bytes), not
    of its header metadata: the same for a file before and after ``write_header_entry``
    records a calibration in it. None for a file that is not safetensors."""
    import hashlib

    path = Path(path)
    if not _looks_like_safetensors(path):
        return None
    with open(path, "rb") as f:
        size = int.from_bytes(f.read(8), "little")
        try:
            header = json.loads(f.read(size))
        except ValueError:
            return None
        header.pop("__metadata__", None)
        h = hashlib.sha256(json.dumps(header, sort_keys=True).encode())
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: Detection threshold of checkpoints that carry none: the paper's and VGN's.
PAPER_THRESHOLD = 0.9


def checkpoint_threshold(path_or_net, checks: bool = False) -> tuple[float, str]:
    """(threshold, where it came from) for detection with a checkpoint path or a network
    from ``load_network``; ``checks``: detection with the geometric checks on, which uses
    the round-calibrated threshold where the checkpoint carries one."""
    def calibration(c: bool):
        if isinstance(path_or_net, torch.nn.Module):
            return (getattr(path_or_net, "detection_calibrations", None) or {}).get(c)
        return detection_calibration(path_or_net, checks=c)

    if checks and (cal := calibration(True)) is not None:
        return cal["threshold"], f"calibrated for checked detection ({cal.get('method', '?')})"
    cal = calibration(False)
    if cal is None:
        return PAPER_THRESHOLD, "paper default (the checkpoint carries no calibration)"
    return cal["threshold"], f"calibrated ({cal.get('method', 'unknown method')})"


def detection_threshold(checkpoint, detection: DetectionOptions | None = None,
                        threshold: float | None = None) -> tuple[float, str]:
    """(threshold, where it came from) of detection with ``detection`` on ``checkpoint``: the
    one rule of the closed loop, ``GraspInference``, ``NetworkPlanner`` and ``miscgrasp
    evaluate``, so the diagram and the benchmark detect at the same threshold.

    ``threshold`` given: it (the scenario's ``grasping.quality_threshold``, ``--threshold``).
    Else the calibration ``checkpoint`` (a path, or a network from ``load_network``) carries
    for this detection (:func:`checkpoint_threshold`: the round-calibrated one where
    ``detection`` has checks and the header holds one, else the label-calibrated one), else
    the paper's 0.9 (also for a network built in memory, which carries none, and for
    ``checkpoint`` None: a planner without a network).
    """
    if threshold is not None:
        return float(threshold), "given"
    if checkpoint is None:
        return PAPER_THRESHOLD, "paper default (no checkpoint)"
    return checkpoint_threshold(checkpoint,
                                checks=detection is not None and detection.any_check)


def load_state_checked(net: torch.nn.Module, tensors: dict[str, torch.Tensor],
                       source: str = "checkpoint") -> None:
    """Load a state dict after checking names and shapes, with one clear error."""
    expected = net.state_dict()
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    shapes = [f"{k}: {tuple(tensors[k].shape)} vs {tuple(v.shape)}"
              for k, v in expected.items() if k in tensors and tensors[k].shape != v.shape]
    if missing or unexpected or shapes:
        raise CheckpointError(
            f"{source} does not match its network config: missing {missing[:5]}, "
            f"unexpected {unexpected[:5]}, shape mismatches {shapes[:5]}")
    net.load_state_dict(tensors)


def load_network(path: str | Path, device: str | torch.device = "cpu") -> GraspNetwork:
    """Rebuild a network from a checkpoint (file, run dir or ``package://`` URI:
    :func:`checkpoint_path`) alone, in eval mode."""
    config, _, _, tensors = read_checkpoint(path)
    bad = [k for k, v in tensors.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise CheckpointError(f"{path}: {len(bad)} weight tensors hold non-finite values "
                              f"({', '.join(bad[:3])}{', …' if len(bad) > 3 else ''}): a "
                              f"diverged training run; use an earlier checkpoint")
    net = build_network(config)
    load_state_checked(net, tensors, str(path))
    # The calibrated detection thresholds travel with the loaded network (None: none).
    net.detection_calibrations = {c: detection_calibration(path, checks=c) for c in (False, True)}
    return net.to(device).eval()


def load_training_state(path: str | Path) -> dict[str, Any]:
    """The training-state file written next to a checkpoint (plain containers only)."""
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise CheckpointError(f"training state {path} refused or corrupt: {e}") from e
