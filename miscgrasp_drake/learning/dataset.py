"""Reading grasp datasets and sampling training batches.

The on-disk format is :mod:`miscgrasp_drake.dataset_format` (the one module the writers of
``datagen`` and this reader share). Two layouts are read:

* **project** (written by ``datagen``): ``DIR/metadata.yaml`` with ``workspace_size`` (m) and
  ``resolution`` (optional ``tsdf_convention``), ``DIR/grasps.csv`` with VGN's columns
  ``scene_id,qx,qy,qz,qw,x,y,z,width,label`` first (extra columns after them are ignored),
  and ``DIR/scenes/<scene_id>.npz`` holding ``tsdf`` (N³ float32, ``[i, j, k] = [x, y, z]``)
  and optionally ``occupancy_points`` (P×3, m) with ``occupancy`` (P,) for GIGA.
* **vgn** (VGN's raw generator output): ``DIR/setup.json`` (``size``, ``intrinsic``), the same
  ``grasps.csv``, and ``scenes/<scene_id>.npz`` with ``depth_imgs`` (n×H×W, m) and
  ``extrinsics`` (n×7: quaternion xyzw then translation of the workspace→camera transform).
  No grid is stored, so a ``fuse`` callable must be given (see :data:`FuseFn` and
  :func:`perception_fuse`); without one, reading a scene raises :class:`FusionRequiredError`.

Positions and widths are in metres in the workspace frame on disk and converted here to
continuous voxel coordinates (``Workspace.world_to_voxel``: voxel centres at integers) and
widths in voxels. Batches are drawn by :meth:`GraspDataset.sample` from an explicit
``numpy.random.Generator``, so a trainer that derives the generator from the step number is
reproducible and resumable without saving sampler state.
"""

from __future__ import annotations

import hashlib
import logging
import math
import zipfile
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from miscgrasp_drake.dataset_format import (
    CSV_COLUMNS,  # noqa: F401  (re-exported, as are DatasetError and the readers)
    GRASPS_FILE,
    OCCUPANCY_KEY,
    OCCUPANCY_POINTS_KEY,
    TSDF_KEY,
    VGN_DEPTH_KEY,
    VGN_EXTRINSICS_KEY,
    DatasetError,
    DatasetInfo,  # noqa: F401
    read_dataset_info,
    read_grasps_csv,
    scene_path,
)
from miscgrasp_drake.geometry.types import Workspace
from miscgrasp_drake.learning.detection import tsdf_band_mask

log = logging.getLogger(__name__)

#: ``fuse(depth_imgs (n, H, W) m, intrinsic (setup.json's mapping), X_TC (n, 4, 4), workspace)
#: -> grid (N, N, N)``: fuses depth images into a TSDF grid in the workspace frame ``T``.
FuseFn = Callable[[np.ndarray, dict, np.ndarray, Workspace], np.ndarray]


class FusionRequiredError(DatasetError):
    """A scene stores only depth images and no ``fuse`` callable was given."""


@dataclass(frozen=True)
class SceneGrasps:
    """All labelled grasps of one scene, in voxel units of its dataset's grid."""

    points: np.ndarray  # (M, 3) voxel coordinates
    rotations: np.ndarray  # (M, 4) xyzw
    widths: np.ndarray  # (M,) voxels
    labels: np.ndarray  # (M,) 0/1


def perception_fuse(backend: str = "torch", truncation_voxels: float = 4.0,
                    device: str | None = "cpu") -> FuseFn:
    """A :data:`FuseFn` backed by ``miscgrasp_drake.perception.tsdf.make_tsdf_fuser``.

    Its ``grid()`` is the VGN "unit" convention, matching ``tsdf_convention="unit"``.
    Imported lazily: the perception package is optional for the learning package.
    """

    def fuse(depth_imgs, intrinsic, X_TC, workspace):
        from miscgrasp_drake.perception.rigs import CameraIntrinsics  # lazy, optional
        from miscgrasp_drake.perception.tsdf import fuse_views

        K = np.asarray(intrinsic["K"], dtype=float).reshape(3, 3)
        cam = CameraIntrinsics(width=int(intrinsic["width"]), height=int(intrinsic["height"]),
                               fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])
        depths = [np.asarray(d, dtype=np.float32) for d in depth_imgs]
        if len(depths) != len(X_TC):
            raise DatasetError(f"{len(depths)} depth images but {len(X_TC)} camera poses")
        return np.asarray(fuse_views(depths, cam, X_TC, backend=backend, workspace=workspace,
                                     truncation_voxels=truncation_voxels,
                                     device=device).grid())

    return fuse


def vgn_extrinsics_to_X_TC(extrinsics: np.ndarray) -> np.ndarray:
    """VGN's (n, 7) workspace→camera transforms to camera poses X_TC (n, 4, 4)."""
    ext = np.asarray(extrinsics, dtype=np.float64).reshape(-1, 7)
    X_CT = np.tile(np.eye(4), (len(ext), 1, 1))
    X_CT[:, :3, :3] = Rotation.from_quat(ext[:, :4]).as_matrix()
    X_CT[:, :3, 3] = ext[:, 4:]
    return np.linalg.inv(X_CT)


def rotate_z90(grid: np.ndarray, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Rotate a grid (N, N, N, …) and voxel points (…, 3) by k·90° about the grid's z axis.

    ``np.rot90`` over axes (x, y) maps voxel p to ``R_z(k·90°)(p − c) + c`` with
    ``c = (N − 1)/2``, so points transform with the same rotation.
    """
    n = grid.shape[0]
    c = (n - 1) / 2.0
    R = Rotation.from_euler("z", k * np.pi / 2).as_matrix()
    p = (points - c) @ R.T + c
    return np.ascontiguousarray(np.rot90(grid, k, axes=(0, 1))), p


def shift_z(grid: np.ndarray, dz: int, fill: float) -> np.ndarray:
    """Shift a grid by ``dz`` voxels along z (content moves up for dz > 0)."""
    if dz == 0:
        return grid
    out = np.full_like(grid, fill)
    if dz > 0:
        out[:, :, dz:] = grid[:, :, :-dz]
    else:
        out[:, :, :dz] = grid[:, :, -dz:]
    return out


def split_draw(seed: int, dataset_name: str, scene_id: str) -> float:
    """A scene's uniform draw in [0, 1) for the train/validation split.

    A hash of (seed, dataset directory name, scene id), not a permutation of the scene
    list: a permutation reshuffles every scene when a dataset grows, which leaks earlier
    validation scenes into training and makes thresholds calibrated on them optimistic.
    The folder's name keeps two datasets' ``pile_000000`` apart, so a copy or a ``dataset
    head`` view under another name splits differently: a view meant to reproduce a run keeps
    the name (``models/tools/make_release.sh``'s ``release_data/<run>/ap_pile``).
    """
    digest = hashlib.blake2b(f"{seed}/{dataset_name}/{scene_id}".encode(), digest_size=8)
    return int.from_bytes(digest.digest(), "little") / 2.0**64


class GraspDataset:
    """Scenes of one or more dataset directories, split by scene into train/validation.

    Args:
        roots: dataset directories (all must share workspace size and resolution).
        split: ``"train"``, ``"val"`` or ``"all"``.
        val_fraction: expected fraction of scenes held out. A scene is held out when its
            :func:`split_draw` is below the fraction, so the split is by scene and stable
            as a dataset grows: no scene ever moves between training and validation.
        seed: seed of the split.
        resolution: grid resolution (required for the VGN layout; checked otherwise).
        fuse: fuses VGN-layout depth images (see :data:`FuseFn`).
        cache_size: scene grids kept in memory.
    """

    def __init__(self, roots: Sequence[str | Path], *, split: str = "train",
                 val_fraction: float = 0.02, seed: int = 0, resolution: int | None = None,
                 fuse: FuseFn | None = None, cache_size: int = 64):
        if split not in ("train", "val", "all"):
            raise ValueError(f"split must be train, val or all, got {split!r}")
        resolved = [Path(r).resolve() for r in roots]
        for k, r in enumerate(resolved):
            if r in resolved[:k]:
                raise DatasetError(f"{roots[k]} is named twice in the data (its scenes would "
                                   "train twice, and its validation scenes would train too)")
        self.infos = [read_dataset_info(Path(r), resolution) for r in roots]
        if not self.infos:
            raise DatasetError("no dataset directories given")
        ws0 = self.infos[0].workspace
        for info in self.infos[1:]:
            if (info.workspace.size, info.workspace.resolution) != (ws0.size, ws0.resolution):
                raise DatasetError(f"{info.root}: workspace {info.workspace} differs from "
                                   f"{self.infos[0].root}: {ws0}")
        conventions = {i.tsdf_convention for i in self.infos}
        if len(conventions) > 1:
            raise DatasetError(f"mixed tsdf conventions {conventions}")
        self.tsdf_convention = conventions.pop()
        self.workspace = ws0
        self.fuse = fuse
        self._cache: OrderedDict[tuple[int, str], np.ndarray] = OrderedDict()
        self._cache_size = cache_size

        scenes: list[tuple[int, str, SceneGrasps]] = []
        for d, info in enumerate(self.infos):
            for scene_id, rows in read_grasps_csv(info.root / GRASPS_FILE).items():
                scenes.append((d, scene_id, self._to_voxels(rows, info.workspace)))
        scenes.sort(key=lambda s: (s[0], s[1]))
        chosen = [] if split == "val" else range(len(scenes))
        if split != "all" and val_fraction > 0 and len(scenes) > 1:
            u = [split_draw(seed, self.infos[d].root.name, sid) for d, sid, _ in scenes]
            is_val = [x < val_fraction for x in u]
            if not any(is_val):  # tiny datasets: still one validation scene
                is_val[int(np.argmin(u))] = True
            if all(is_val):
                is_val[int(np.argmax(u))] = False
            chosen = [i for i, v in enumerate(is_val) if v == (split == "val")]
        self.scenes = [scenes[i] for i in sorted(chosen)]
        log.info("%s split: %d scenes, %d grasps", split, len(self.scenes),
                 sum(len(s[2].labels) for s in self.scenes))

    @staticmethod
    def _to_voxels(rows: np.ndarray, ws: Workspace) -> SceneGrasps:
        # Positions are in the workspace frame, so world_to_voxel with a zero origin applies.
        return SceneGrasps(
            points=ws.world_to_voxel(rows[:, 4:7]).astype(np.float32),
            rotations=(rows[:, 0:4] / np.linalg.norm(rows[:, 0:4], axis=1, keepdims=True))
            .astype(np.float32),
            widths=(rows[:, 7] / ws.voxel_size).astype(np.float32),
            labels=(rows[:, 8] > 0.5).astype(np.float32),
        )

    def __len__(self) -> int:
        return len(self.scenes)

    @property
    def resolution(self) -> int:
        return self.workspace.resolution

    @property
    def fill_value(self) -> float:
        """Grid value of unobserved space (shift augmentation fill)."""
        return 0.0 if self.tsdf_convention == "unit" else -1.0

    def scene_id(self, index: int) -> str:
        return self.scenes[index][1]

    def grasps(self, index: int) -> SceneGrasps:
        return self.scenes[index][2]

    def _npz(self, index: int):
        d, scene_id, _ = self.scenes[index]
        path = scene_path(self.infos[d].root, scene_id, ".npz")
        if not path.is_file():
            raise DatasetError(f"missing scene file {path}")
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError, zipfile.BadZipFile) as e:
            raise DatasetError(f"{path}: not a readable scene file ({e}); rebuild it") from None

    def tsdf(self, index: int) -> np.ndarray:
        """The scene's TSDF grid (N, N, N) float32 (fused on first use for the VGN layout)."""
        d, scene_id, _ = self.scenes[index]
        key = (d, scene_id)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        info = self.infos[d]
        with self._npz(index) as z:
            if TSDF_KEY in z.files:
                grid = np.asarray(z[TSDF_KEY], dtype=np.float32)
            elif VGN_DEPTH_KEY in z.files:
                if self.fuse is None:
                    raise FusionRequiredError(
                        f"{info.root}/scenes/{scene_id}.npz stores only depth images "
                        "(VGN raw layout): pass fuse=perception_fuse(...) or another FuseFn "
                        "to fuse them into a TSDF grid")
                grid = np.asarray(self.fuse(z[VGN_DEPTH_KEY], info.intrinsic,
                                            vgn_extrinsics_to_X_TC(z[VGN_EXTRINSICS_KEY]),
                                            info.workspace), dtype=np.float32)
            else:
                raise DatasetError(f"{scene_id}.npz has neither {TSDF_KEY} nor {VGN_DEPTH_KEY}")
        n = info.workspace.resolution
        if grid.shape != (n, n, n):
            raise DatasetError(f"{scene_id}: tsdf shape {grid.shape} ≠ ({n}, {n}, {n})")
        if not np.isfinite(grid).all():
            raise DatasetError(f"{info.root}/scenes/{scene_id}.npz: the TSDF holds "
                               f"{int((~np.isfinite(grid)).sum())} non-finite values")
        self._cache[key] = grid
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return grid

    def occupancy(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Occupancy query points (P, 3) in voxel coordinates and labels, if stored."""
        d = self.scenes[index][0]
        with self._npz(index) as z:
            if OCCUPANCY_POINTS_KEY not in z.files:
                return None
            pts = self.infos[d].workspace.world_to_voxel(z[OCCUPANCY_POINTS_KEY])
            return pts.astype(np.float32), np.asarray(z[OCCUPANCY_KEY], dtype=np.float32)

    def sample(self, index: int, rng: np.random.Generator, *, positives: int = 8,
               negatives: int = 16, augment: bool = True,
               occupancy_points: int = 0, band_queries: int = 0,
               labels: int = 0, rotate: bool = True, crop: int = 0) -> dict[str, np.ndarray]:
        """One scene with ``positives + negatives`` grasps (with replacement when short).

        A scene lacking positives (negatives) fills those slots with the other label.
        ``labels`` > 0 replaces the quotas: every grasp of the scene (a random ``labels`` of
        them when it has more), padded to ``labels`` slots with ``valid`` 0. The network's
        dense pass costs the same for 24 labels as for several hundred, so this multiplies
        the label visits of a step at almost no cost. ``rotate`` False keeps the z shift but
        not the k·90° turn.
        Augmentation (VGN): a random k·90° rotation about z and an integer z shift that keeps
        the chosen grasps within [0.15, 0.85] of the height, applied to the grid, the grasp
        positions and orientations, and the occupancy points alike.

        ``band_queries`` > 0 adds ``band_points`` (K, 3): voxels drawn uniformly from the
        detection band of the (augmented) grid, where training checks the network's own
        grasps by geometry (``learning.grasp_checks``).

        ``crop`` > 0 (smaller than the grid) cuts a ``crop``³ cube out of the augmented grid,
        placed at random so that it holds one randomly chosen labelled voxel; the grasps
        outside it become padding (``valid`` 0) and ``points`` are in the crop's voxels. A
        step's cost falls with the cube's volume while the network still sees whole
        objects (``TrainConfig.crop_size``).
        """
        if crop and (band_queries > 0 or occupancy_points > 0):
            raise ValueError("crop cannot be combined with band queries or occupancy points")
        g = self.grasps(index)
        pos_idx, neg_idx = np.flatnonzero(g.labels > 0.5), np.flatnonzero(g.labels <= 0.5)
        if len(pos_idx) == 0:
            pos_idx = neg_idx
        if len(neg_idx) == 0:
            neg_idx = pos_idx

        def pick(idx: np.ndarray, n: int) -> np.ndarray:
            return rng.choice(idx, size=n, replace=len(idx) < n)

        n_all = len(g.labels)
        if labels > 0:
            real = (rng.permutation(n_all) if n_all <= labels
                    else rng.choice(n_all, size=labels, replace=False))
            sel = np.concatenate([real, np.zeros(labels - len(real), dtype=real.dtype)])
            valid = np.arange(labels) < len(real)
        else:
            sel = np.concatenate([pick(pos_idx, positives), pick(neg_idx, negatives)])
            valid = np.ones(len(sel), dtype=bool)
        grid = self.tsdf(index)
        points, rot = g.points[sel].astype(np.float64), g.rotations[sel].astype(np.float64)
        out: dict[str, np.ndarray] = {}
        occ = self.occupancy(index) if occupancy_points > 0 else None
        if occ is not None:
            oi = rng.choice(len(occ[1]), size=occupancy_points,
                            replace=len(occ[1]) < occupancy_points)
            occ_pts, occ_lab = occ[0][oi].astype(np.float64), occ[1][oi]
        if augment:
            k = int(rng.integers(4))
            if not rotate:  # draw anyway, so the z shifts do not depend on this switch
                k = 0
            n = grid.shape[0]
            both = np.concatenate([points, occ_pts]) if occ is not None else points
            grid, both = rotate_z90(grid, both, k)
            R = Rotation.from_euler("z", k * np.pi / 2)
            rot = (R * Rotation.from_quat(rot)).as_quat()
            z_real = points[valid, 2]
            lo = math.ceil(0.15 * n - z_real.min())
            hi = math.floor(0.85 * n - z_real.max())
            dz = int(rng.integers(lo, hi + 1)) if lo <= hi else 0
            grid = shift_z(grid, dz, self.fill_value)
            both[:, 2] += dz
            points = both[: len(points)]
            if occ is not None:
                occ_pts = both[len(points):]
        if 0 < crop < grid.shape[0]:
            grid, points, valid = _crop_around_label(grid, points, valid, crop, rng)
        out["tsdf"] = grid[None].astype(np.float32)
        if band_queries > 0:
            out["band_points"] = self._band_voxels(grid, rng, band_queries)
        out["points"] = points.astype(np.float32)
        out["rotations"] = rot.astype(np.float32)
        out["widths"] = g.widths[sel]
        out["labels"] = g.labels[sel] * valid
        out["valid"] = valid.astype(np.float32)
        if occ is not None:
            out["occupancy_points"] = occ_pts.astype(np.float32)
            out["occupancy"] = occ_lab.astype(np.float32)
        return out

    def _band_voxels(self, grid: np.ndarray, rng: np.random.Generator, k: int) -> np.ndarray:
        unit = grid if self.tsdf_convention == "unit" else (grid + 1.0) / 2.0
        band = np.argwhere(tsdf_band_mask(unit))
        if len(band) == 0:  # nothing observed: any voxel is a query
            band = np.argwhere(np.ones_like(grid, dtype=bool))
        return band[rng.choice(len(band), size=k, replace=len(band) < k)].astype(np.float32)

    def scene_batch(self, index: int) -> dict[str, torch.Tensor]:
        """All grasps of one scene, unaugmented, as a batch of one (validation)."""
        g = self.grasps(index)
        return collate([{
            "tsdf": self.tsdf(index)[None], "points": g.points, "rotations": g.rotations,
            "widths": g.widths, "labels": g.labels,
            "valid": np.ones(len(g.labels), dtype=np.float32),
        }])


def _crop_around_label(grid: np.ndarray, points: np.ndarray, valid: np.ndarray, crop: int,
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ``crop``³ cube of ``grid`` holding a random valid label, its points and validity."""
    n = grid.shape[0]
    real = np.flatnonzero(valid)
    anchor = np.round(points[rng.choice(real)] if len(real) else np.full(3, n / 2))
    origin = np.clip(anchor - rng.integers(crop, size=3), 0, n - crop).astype(int)
    i, j, k = origin
    grid = grid[i:i + crop, j:j + crop, k:k + crop]
    points = points - origin
    idx = np.round(points)
    inside = np.all((idx >= 0) & (idx <= crop - 1), axis=1)
    return grid, points, valid & inside


def collate(samples: Sequence[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Stack per-scene samples into batch tensors (keys present in every sample)."""
    keys = set.intersection(*(set(s) for s in samples))
    return {k: torch.from_numpy(np.stack([s[k] for s in samples])) for k in sorted(keys)}
