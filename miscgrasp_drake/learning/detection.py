"""Grasp detection from per-voxel network outputs, as VGN: ``predict → process → select``.

Pure numpy/scipy (no torch, no Drake): the network is an injected callable.

Inputs are three volumes over the workspace grid (N³): quality ``q ∈ [0, 1]``, orientation
quaternions ``(4, N, N, N)`` stored ``(x, y, z, w)``, and opening width **in metres**. The
workspace frame is axis-aligned with the world, so a rotation in the volume is ``R_WG``.

Resolution scaling (VGN's numbers are for 40³ over 0.3 m, i.e. 7.5 mm voxels):

* width limits: VGN keeps widths in [1.33, 9.33] voxels; here they are fixed in metres,
  ``[1.33, 9.33] × 7.5 mm = [10.0, 70.0] mm``, so they do not change with resolution. Pass
  ``max_width=gripper.max_opening`` to use a wider gripper's full range.
* NMS window: ``round(N / 10)`` voxels (4 at 40³, 8 at 80³ as in the MISCGrasp authors' code),
  i.e. a fixed fraction of the workspace.
* the valid band (``tsdf_band_mask``): VGN dilates the outside-band region by 2 voxels at 40³;
  the default here is ``round(N / 20)`` voxels, and the planners pass
  ``gripper_band_dilation`` (the band reaches one finger depth from the surface, VGN's 2 at
  its own voxel size, truncation and fingers).
* the Gaussian smoothing of quality stays σ = 1 voxel, as in both codebases.

Positions: a grasp at voxel ``(i, j, k)`` is placed at the voxel centre
``Workspace.voxel_to_world((i, j, k))`` = ``(index + 0.5)·voxel + origin``. (VGN multiplies the
index by the voxel size without the half-voxel offset, although its Open3D grid has voxel
centres at ``index + 0.5``; we follow the grid.)
"""

# No ``from __future__ import annotations`` here: ``DetectionOptions`` is read by
# ``yaml_load_typed`` (the scenario's ``grasping.detection``), which needs real field types.
import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial.transform import Rotation

from miscgrasp_drake.geometry.types import Grasp, Workspace

logger = logging.getLogger(__name__)

#: VGN's width limits (1.33 and 9.33 voxels of 7.5 mm), in metres.
MIN_WIDTH = 1.33 * 0.3 / 40
MAX_WIDTH = 9.33 * 0.3 / 40

Volumes = tuple[np.ndarray, np.ndarray, np.ndarray]

#: How ``grasp_checks.refine_yaw`` picks among the closing yaws that pass the checks.
YAW_SELECTIONS = ("nearest", "narrowest")


@dataclass
class DetectionOptions:
    """How a network's volumes become grasps: VGN's detection and every option beside it.

    One definition for the benchmark (``NetworkPlanner``), the diagram (``GraspInference``,
    the scenario's ``grasping.detection``) and the command line. The defaults are the
    paper's detection sized for the 2F-85; :meth:`checked` is the project's measured
    best combination (not in the paper).

    Args:
        max_width: widest grasp kept (m); None: the gripper's opening (VGN's 70 mm would mask
            the 2F-85's widest grasps).
        band_dilation: voxels the valid band extends past the TSDF's outside band; None: up
            to one finger depth from the surface (``detection.gripper_band_dilation``).
        geometric_check: drop grasps that close on nothing or collide
            (``learning.grasp_checks``), before ``max_grasps``.
        refine_yaw: turn each grasp about its approach to the nearest closing yaw that passes
            those checks, drop it if none does (``grasp_checks.refine_yaw``).
        yaw_select: with ``refine_yaw``, ``"nearest"`` (first passing yaw from the
            network's) or ``"narrowest"`` (across the object's narrowest extent).
        deepen: after the other checks, move each grasp that passes them up to 2 cm in
            along its approach, the deepest of 5 mm steps at which it still passes them and
            clears the table (``grasp_checks.deepen``); it drops no grasp.
        table_clearance: drop grasps whose open fingers pass lower than this (m) above the
            workspace's floor, the table top (``grasp_checks.below_table``), before the other
            checks and again after them (a turned yaw or a deepened grasp can lower a
            finger). None keeps them, as the paper.
        table_lift: with ``table_clearance``, first move such grasps back along their
            approach until they clear it, at most 2 cm (``grasp_checks.lift_above_table``).
        body_check: the collision checks sweep the gripper's whole collision volume from the
            pre-grasp to the grasp instead of five keypoints at two poses
            (``grasp_checks.colliding_grasps``); implies ``geometric_check``.
        turns: 1 (off), 2 or 4: the quality averaged over the grid turned by
            k·(360/turns)° about z (``inference.predict_volumes``).
        max_grasps: keep at most this many (after the checks); None: all.
    """

    max_width: float | None = None
    band_dilation: int | None = None
    geometric_check: bool = False
    refine_yaw: bool = False
    yaw_select: str = "nearest"
    deepen: bool = False
    table_clearance: float | None = None
    table_lift: bool = False
    body_check: bool = False
    turns: int = 1
    max_grasps: int | None = None

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad option (YAML loading sets fields after
        construction, so consumers call this again)."""
        if self.yaw_select not in YAW_SELECTIONS:
            raise ValueError(f"detection.yaw_select must be one of {YAW_SELECTIONS}, got "
                             f"{self.yaw_select!r}")
        if self.turns not in (1, 2, 4):
            raise ValueError(f"detection.turns must be 1, 2 or 4, got {self.turns}")
        if self.table_clearance is not None and self.table_clearance < 0:
            raise ValueError(f"detection.table_clearance must be ≥ 0, got "
                             f"{self.table_clearance}")
        if self.table_lift and self.table_clearance is None:
            raise ValueError("detection.table_lift needs a table_clearance")
        if self.max_grasps is not None and self.max_grasps < 1:
            raise ValueError(f"detection.max_grasps must be ≥ 1 or None, got {self.max_grasps}")

    @classmethod
    def checked(cls, **overrides) -> "DetectionOptions":
        """The project's detection (not in the paper): refined yaw, the whole-gripper swept
        collision check, grasps lifted clear of the table by 5 mm, four test-time turns."""
        return dataclasses.replace(cls(refine_yaw=True, body_check=True, table_clearance=0.005,
                                       table_lift=True, turns=4), **overrides)

    def replace(self, **changes) -> "DetectionOptions":
        return dataclasses.replace(self, **changes)

    @property
    def any_check(self) -> bool:
        return (self.geometric_check or self.refine_yaw or self.deepen or self.body_check
                or self.table_clearance is not None)


def nms_size_for(resolution: int) -> int:
    """VGN's NMS window scaled to the resolution: 4 at 40³, 8 at 80³."""
    return max(1, int(round(resolution / 10)))


def band_dilation_for(resolution: int) -> int:
    """VGN's 2-voxel dilation of the valid band at 40³, scaled to the resolution."""
    return max(1, int(round(resolution / 20)))


def gripper_band_dilation(voxel_size: float, truncation_voxels: float,
                          finger_depth: float) -> int:
    """The dilation (voxels) that makes the valid band reach one finger depth from the surface.

    The outside band already reaches ``truncation_voxels`` voxels; a palm farther than a
    finger depth from every surface closes on air. VGN's 2 voxels at 40³ (7.5 mm voxels,
    truncation 3 cm, 5 cm fingers) is this rule: ⌊(5 − 3) / 0.75⌋ = 2. With 1 cm voxels, 4 cm
    truncation and the 2F-85's 4 cm pads it is 0, and ``band_dilation_for``'s 2 voxels would
    let detection score palms up to 6 cm from any surface (measured: 233 of 245 tried
    MISCGrasp grasps closed on nothing; benchmarks/results/grasp_checks.md).
    """
    extra = (finger_depth - truncation_voxels * voxel_size) / voxel_size
    return max(0, int(np.floor(extra + 1e-9)))


def _check_volumes(qual, rot, width) -> Volumes:
    q = np.asarray(qual, dtype=np.float64)
    r = np.asarray(rot, dtype=np.float64)
    w = np.asarray(width, dtype=np.float64)
    if q.ndim != 3 or len(set(q.shape)) != 1:
        raise ValueError(f"quality volume must be (N, N, N), got {q.shape}")
    if r.shape != (4, *q.shape):
        raise ValueError(f"rotation volume must be (4, {q.shape[0]}, …), got {r.shape}")
    if w.shape != q.shape:
        raise ValueError(f"width volume shape {w.shape} does not match quality {q.shape}")
    return q, r, w


def predict(tsdf: np.ndarray, network_fn: Callable[[np.ndarray], Volumes]) -> Volumes:
    """Run an injected network on a VGN-convention TSDF grid (N³) and check its output.

    ``network_fn(tsdf)`` must return ``(quality, rotation, width)`` numpy volumes with quality
    in [0, 1] (apply the sigmoid first), quaternions ``(4, N, N, N)`` xyzw and widths in
    metres. Quaternions are L2-normalised here.
    """
    qual, rot, width = _check_volumes(*network_fn(np.asarray(tsdf)))
    if qual.shape != np.shape(tsdf):
        raise ValueError(f"network output {qual.shape} does not match the TSDF {np.shape(tsdf)}")
    n = np.linalg.norm(rot, axis=0, keepdims=True)
    rot = rot / np.maximum(n, 1e-12)
    return qual, rot, width


def tsdf_band_mask(tsdf: np.ndarray, *, dilation: int | None = None) -> np.ndarray:
    """VGN's valid-voxel mask: the outside band (grid > 0.5) grown by ``dilation`` voxels into
    unobserved/free space, never into the inside band (0.001 < grid < 0.5)."""
    g = np.asarray(tsdf)
    dilation = band_dilation_for(g.shape[0]) if dilation is None else int(dilation)
    outside = g > 0.5
    inside = (g > 1e-3) & (g < 0.5)
    if dilation <= 0:
        return outside
    return ndimage.binary_dilation(outside, iterations=dilation, mask=~inside)


def process(qual: np.ndarray, rot: np.ndarray, width: np.ndarray, *,
            tsdf: np.ndarray | None = None, sigma: float = 1.0, min_width: float = MIN_WIDTH,
            max_width: float = MAX_WIDTH, band_dilation: int | None = None) -> Volumes:
    """Smooth quality, mask voxels outside the valid band (when ``tsdf`` is given) and voxels
    with widths outside ``[min_width, max_width]`` (m). Returns new arrays; inputs untouched.
    """
    q, r, w = _check_volumes(qual, rot, width)
    q = ndimage.gaussian_filter(q, sigma=sigma, mode="nearest") if sigma > 0 else q.copy()
    if tsdf is not None:
        if np.shape(tsdf) != q.shape:
            raise ValueError(f"tsdf shape {np.shape(tsdf)} does not match quality {q.shape}")
        q[~tsdf_band_mask(tsdf, dilation=band_dilation)] = 0.0
    q[(w < min_width) | (w > max_width)] = 0.0
    return q, r.copy(), w.copy()


def select(qual: np.ndarray, rot: np.ndarray, width: np.ndarray, *, workspace: Workspace,
           threshold: float = 0.9, nms_size: int | None = None,
           max_grasps: int | None = None) -> list[Grasp]:
    """Threshold, non-maximum suppression and ranking: world-frame grasps, best first.

    Args:
        workspace: the volumes' placement (its resolution must match).
        threshold: keep voxels with quality ≥ this (VGN: 0.9).
        nms_size: maximum-filter window (voxels); ``None`` → ``nms_size_for(N)``.
        max_grasps: keep at most this many.
    """
    q, r, w = _check_volumes(qual, rot, width)
    n = q.shape[0]
    if n != workspace.resolution:
        raise ValueError(f"volumes are {n}³ but the workspace resolution is "
                         f"{workspace.resolution}")
    q = np.where(q < threshold, 0.0, q)
    size = nms_size_for(n) if nms_size is None else int(nms_size)
    q = np.where(q == ndimage.maximum_filter(q, size=size), q, 0.0)
    idx = np.argwhere(q > 0)
    if len(idx) == 0:
        return []
    scores = q[tuple(idx.T)]
    # Stable sort on −score, so equal scores keep index order (deterministic).
    order = np.argsort(-scores, kind="stable")
    if max_grasps is not None:
        order = order[:max_grasps]
    idx, scores = idx[order], scores[order]
    quats = r[:, idx[:, 0], idx[:, 1], idx[:, 2]].T
    norms = np.linalg.norm(quats, axis=1)
    good = np.isfinite(norms) & (norms > 1e-9)
    if not np.all(good):
        logger.warning("dropping %d grasp(s) with a zero or non-finite quaternion",
                       int((~good).sum()))
    idx, scores, quats = idx[good], scores[good], quats[good] / norms[good, None]
    positions = workspace.voxel_to_world(idx.astype(float))
    rotations = Rotation.from_quat(quats).as_matrix()
    return [
        Grasp(rotations[m], positions[m], float(w[tuple(idx[m])]), float(scores[m]),
              {"voxel": tuple(int(i) for i in idx[m])})
        for m in range(len(idx))
    ]


def detect_grasps(qual: np.ndarray, rot: np.ndarray, width: np.ndarray, *,
                  workspace: Workspace, tsdf: np.ndarray | None = None, sigma: float = 1.0,
                  min_width: float = MIN_WIDTH, max_width: float = MAX_WIDTH,
                  band_dilation: int | None = None, threshold: float = 0.9,
                  nms_size: int | None = None, max_grasps: int | None = None) -> list[Grasp]:
    """``process`` then ``select`` with the same keyword defaults."""
    q, r, w = process(qual, rot, width, tsdf=tsdf, sigma=sigma, min_width=min_width,
                      max_width=max_width, band_dilation=band_dilation)
    return select(q, r, w, workspace=workspace, threshold=threshold, nms_size=nms_size,
                  max_grasps=max_grasps)
