"""TSDF fusion of depth images into the workspace volume, with two interchangeable backends.

``make_tsdf_fuser("open3d" | "torch", workspace)`` returns a fuser with one interface:
``integrate(depth, intrinsics, X_WC)``, ``grid()``, ``point_cloud()``, ``floor_points()``,
``state()``, ``set_state()`` and ``reset()``.

Volume and conventions
----------------------
* The volume is ``workspace.resolution``³ voxels over the workspace cube, indexed ``[i, j, k]``
  along x, y, z of the workspace frame, voxel centres at ``(index + 0.5)·voxel_size + origin``
  (``Workspace.voxel_to_world``). This is Open3D ``UniformTSDFVolume``'s own layout.
* Raw state (``TsdfState``): the truncated signed distance ``tsdf`` ∈ [−1, 1] in units of the
  truncation distance ``sdf_trunc = truncation_voxels · voxel_size`` (positive in front of the
  surface, i.e. free space), and the integration ``weight`` (0 = never observed).
* Projective update, exactly as Open3D's legacy ``UniformTSDFVolume``: a voxel is projected
  into the image and reads the depth of the nearest pixel; ``sdf = (d − z_C)·‖ray‖`` (the depth
  difference scaled to a distance along the pixel's ray); voxels with ``sdf ≤ −sdf_trunc``
  (far behind the surface) are left untouched, the rest get ``min(1, sdf/sdf_trunc)`` averaged
  in with weight 1 per observation (no weight cap).
* ``grid()`` returns the **VGN network-input convention**: ``(tsdf + 1)/2`` for observed voxels
  with ``|tsdf| < 0.98`` and **0 everywhere else** (unobserved, free space beyond the band, or
  occluded). So ``0.5`` is the surface, ``(0.5, 0.99)`` lies outside near the surface,
  ``(0.01, 0.5)`` inside near the surface. This is what VGN's ``get_grid`` reads out of
  Open3D's ``extract_voxel_grid``; the learning side rescales it as ``2·grid − 1``.
* Depth readings that are NaN, ±inf, ≤ 0 or outside ``[depth_min, depth_max]`` are ignored.

The torch backend is a vectorised re-implementation of the same update (one pass over all
voxels per image), on CPU or CUDA; it agrees with Open3D up to float rounding at pixel
boundaries. Its point cloud follows Open3D's ``extract_point_cloud``: linear zero crossings
between face-adjacent observed band voxels, normals from central differences of the
trilinearly interpolated TSDF (outward, pointing into free space).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from miscgrasp_drake.errors import InputValueError
from miscgrasp_drake.geometry.types import Workspace
from miscgrasp_drake.perception.rigs import CameraIntrinsics

logger = logging.getLogger(__name__)

#: |tsdf| below this is "in the band" (Open3D's extraction threshold, used by VGN's grid).
BAND = 0.98


@dataclass
class TsdfState:
    """The fused volume: ``tsdf`` ∈ [−1, 1] and ``weight``, both (N, N, N) float32."""

    tsdf: np.ndarray
    weight: np.ndarray

    @classmethod
    def empty(cls, resolution: int) -> TsdfState:
        shape = (resolution,) * 3
        return cls(np.zeros(shape, np.float32), np.zeros(shape, np.float32))

    def copy(self) -> TsdfState:
        return TsdfState(self.tsdf.copy(), self.weight.copy())

    @property
    def observed(self) -> np.ndarray:
        return self.weight > 0

    @property
    def in_band(self) -> np.ndarray:
        return self.observed & (np.abs(self.tsdf) < BAND)


def vgn_grid(state: TsdfState) -> np.ndarray:
    """The VGN-convention grid (see module doc) from a raw state, (N, N, N) float32."""
    return np.where(state.in_band, (state.tsdf + 1.0) * 0.5, 0.0).astype(np.float32)


def compare_states(a: TsdfState, b: TsdfState) -> dict[str, float]:
    """How two fused volumes agree on the voxels both hold in their truncation band.

    Returns ``n_both`` (voxel count), ``same_sign`` (fraction with the same tsdf sign, zeros
    counted as agreeing with either), and ``mean_abs_diff`` / ``max_abs_diff`` of tsdf there.
    """
    both = a.in_band & b.in_band
    n = int(both.sum())
    if n == 0:
        return {"n_both": 0, "same_sign": float("nan"), "mean_abs_diff": float("nan"),
                "max_abs_diff": float("nan")}
    ta, tb = a.tsdf[both], b.tsdf[both]
    same = (np.sign(ta) == np.sign(tb)) | (ta == 0) | (tb == 0)
    diff = np.abs(ta - tb)
    return {"n_both": n, "same_sign": float(same.mean()), "mean_abs_diff": float(diff.mean()),
            "max_abs_diff": float(diff.max())}


def as_pose_matrix(X_WC: Any, *, name: str = "X_WC") -> np.ndarray:
    """A validated rigid transform as a 4×4 float64 array.

    Accepts a 4×4 array or anything with ``GetAsMatrix4()`` (a Drake ``RigidTransform``).
    Raises ``ValueError`` naming the defect for non-finite, non-orthonormal, reflecting
    (det ≠ +1) or non-homogeneous input.
    """
    if hasattr(X_WC, "GetAsMatrix4"):
        X_WC = X_WC.GetAsMatrix4()
    X = np.asarray(X_WC, dtype=float)
    if X.shape != (4, 4):
        raise ValueError(f"{name} must be a 4×4 homogeneous transform, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} has non-finite entries")
    if not np.allclose(X[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {X[3]}")
    R = X[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > 1e-5:
        raise ValueError(f"{name}: rotation block is not orthonormal (max |RᵀR − I| = {err:.2e})")
    det = np.linalg.det(R)
    if abs(det - 1.0) > 1e-5:
        raise ValueError(f"{name}: rotation block has det {det:.4f}, expected +1 (not rigid)")
    return X


def sanitize_depth(depth: Any, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Depth (H, W) in metres as float32 with every unusable reading set to 0.

    Raises ``ValueError`` when the image is not 2-D, its size differs from the intrinsics, or
    it holds integers (a sensor's uint16 millimetres, never metres); warns when no reading is
    within the camera's range but some lie beyond it (millimetres as floats). Accepts a Drake ``ImageDepth32F`` (via its ``.data``) as well as arrays.
    """
    if hasattr(depth, "data") and not isinstance(depth, np.ndarray):
        depth = depth.data
    raw = np.asarray(depth)
    if raw.dtype.kind in "iub":
        raise InputValueError(
            f"depth image has dtype {raw.dtype}: expected floating-point metres (a uint16 "
            f"sensor image is millimetres × depth_scale: convert it, e.g. "
            f"depth.astype(np.float32) * 0.001)", field="depth")
    d = np.asarray(raw, dtype=np.float32)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2:
        raise ValueError(f"depth image must be (H, W), got shape {d.shape}")
    if d.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(
            f"depth image size {d.shape[1]}×{d.shape[0]} (W×H) does not match the intrinsics "
            f"{intrinsics.width}×{intrinsics.height}")
    ok = np.isfinite(d) & (d > 0) & (d >= intrinsics.depth_min) & (d <= intrinsics.depth_max)
    if not ok.any() and (np.isfinite(d) & (d > intrinsics.depth_max)).any():
        far = float(np.nanmedian(np.where(np.isfinite(d) & (d > 0), d, np.nan)))
        logger.warning("depth image: no reading within [%g, %g] m (median %.4g): the image "
                       "adds nothing to the TSDF; is it in millimetres?", intrinsics.depth_min,
                       intrinsics.depth_max, far)
    return np.where(ok, d, np.float32(0.0)).astype(np.float32, copy=False)


class TsdfFuser:
    """Common interface and input checking of the two backends (use ``make_tsdf_fuser``).

    Args:
        workspace: the volume's placement, size and resolution.
        truncation_voxels: truncation distance in voxels (VGN 4, MISCGrasp authors 8).
    """

    backend = "base"

    def __init__(self, workspace: Workspace, truncation_voxels: float = 4.0):
        if not truncation_voxels > 0:
            raise ValueError(f"truncation_voxels must be positive, got {truncation_voxels}")
        self.workspace = workspace
        self.truncation_voxels = float(truncation_voxels)
        self.sdf_trunc = self.truncation_voxels * workspace.voxel_size
        self.n_integrated = 0

    # Subclasses implement these on validated input.
    def _integrate(self, depth: np.ndarray, intrinsics: CameraIntrinsics,
                   X_TC: np.ndarray) -> None:
        raise NotImplementedError

    def state(self) -> TsdfState:
        """A copy of the raw volume (tsdf in [−1, 1], weight)."""
        raise NotImplementedError

    def set_state(self, state: TsdfState) -> None:
        """Replace the volume by ``state`` (copied)."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget every integrated image."""
        raise NotImplementedError

    def point_cloud(self) -> tuple[np.ndarray, np.ndarray]:
        """Surface points and outward unit normals, both (P, 3) float64 in the world frame."""
        raise NotImplementedError

    def floor_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Surface points between the volume's two lowest layers, which ``point_cloud`` omits
        (see :func:`floor_crossings`); world frame, normals ±z."""
        return floor_crossings(self.state(), self.workspace)

    def point_cloud_with_floor(self) -> tuple[np.ndarray, np.ndarray]:
        """``point_cloud`` plus ``floor_points``: every surface the volume holds."""
        (p, n), (fp, fn) = self.point_cloud(), self.floor_points()
        return np.concatenate([p, fp]), np.concatenate([n, fn])

    def integrate(self, depth: Any, intrinsics: CameraIntrinsics, X_WC: Any) -> None:
        """Fuse one depth image (H, W, metres) taken by a camera at pose X_WC (4×4)."""
        d = sanitize_depth(depth, intrinsics)
        X = as_pose_matrix(X_WC)
        # Both backends work in the workspace frame T (axis-aligned, lower corner at origin).
        X_TC = X.copy()
        X_TC[:3, 3] -= np.asarray(self.workspace.origin, dtype=float)
        self._integrate(d, intrinsics, X_TC)
        self.n_integrated += 1

    def grid(self) -> np.ndarray:
        """The (N, N, N) float32 grid in the VGN convention (see module doc)."""
        return vgn_grid(self.state())

    def _check_state(self, state: TsdfState) -> None:
        shape = (self.workspace.resolution,) * 3
        if state.tsdf.shape != shape or state.weight.shape != shape:
            raise ValueError(f"TsdfState shape {state.tsdf.shape} does not match the "
                             f"workspace resolution {shape}")


class Open3dTsdfFuser(TsdfFuser):
    """Backend on Open3D's legacy ``UniformTSDFVolume`` (what VGN, GIGA and MISCGrasp use)."""

    backend = "open3d"

    def __init__(self, workspace: Workspace, truncation_voxels: float = 4.0):
        super().__init__(workspace, truncation_voxels)
        import open3d as o3d  # Imported here so the torch backend works without Open3D.

        self._o3d = o3d
        self._blank: dict[tuple[int, int], Any] = {}
        self._new_volume()

    def _new_volume(self) -> None:
        integ = self._o3d.pipelines.integration
        # Volume origin at zero: the volume lives in the workspace frame T.
        self._volume = integ.UniformTSDFVolume(
            length=self.workspace.size, resolution=self.workspace.resolution,
            sdf_trunc=self.sdf_trunc, color_type=integ.TSDFVolumeColorType.NoColor)

    def _integrate(self, depth, intrinsics, X_TC):
        o3d = self._o3d
        key = (intrinsics.height, intrinsics.width)
        if key not in self._blank:
            # NoColor volumes ignore the colour channel, but an RGBDImage needs one.
            self._blank[key] = o3d.geometry.Image(np.zeros((*key, 3), np.uint8))
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            self._blank[key], o3d.geometry.Image(np.ascontiguousarray(depth)), depth_scale=1.0,
            depth_trunc=float(intrinsics.depth_max), convert_rgb_to_intensity=False)
        K = o3d.camera.PinholeCameraIntrinsic(intrinsics.width, intrinsics.height, intrinsics.fx,
                                              intrinsics.fy, intrinsics.cx, intrinsics.cy)
        self._volume.integrate(rgbd, K, np.linalg.inv(X_TC))

    def state(self) -> TsdfState:
        n = self.workspace.resolution
        tw = np.asarray(self._volume.extract_volume_tsdf()).astype(np.float32)
        # Open3D's voxel index is x·N² + y·N + z, i.e. C order over [i, j, k].
        return TsdfState(tw[:, 0].reshape(n, n, n).copy(), tw[:, 1].reshape(n, n, n).copy())

    def set_state(self, state: TsdfState) -> None:
        self._check_state(state)
        tw = np.stack([state.tsdf.ravel(), state.weight.ravel()], axis=1).astype(np.float64)
        self._volume.inject_volume_tsdf(self._o3d.utility.Vector2dVector(tw))

    def reset(self) -> None:
        # A fresh volume: Open3D's own reset() leaves injected voxel values in place.
        self._new_volume()
        self.n_integrated = 0

    def point_cloud(self):
        pc = self._volume.extract_point_cloud()
        pts = np.asarray(pc.points, dtype=float) + np.asarray(self.workspace.origin, dtype=float)
        nrm = np.asarray(pc.normals, dtype=float)
        if len(nrm) != len(pts):
            nrm = np.zeros_like(pts)
        return pts, nrm


class TorchTsdfFuser(TsdfFuser):
    """Vectorised projective TSDF in torch (CPU, or CUDA when present), Open3D-equivalent.

    Args:
        device: torch device; ``None`` picks CUDA when available, else CPU.
    """

    backend = "torch"

    def __init__(self, workspace: Workspace, truncation_voxels: float = 4.0, device=None):
        super().__init__(workspace, truncation_voxels)
        import torch

        self._torch = torch
        if device is None:
            device = "cuda" if torch.cuda.is_available() else "cpu"
        self.device = torch.device(device)
        n = workspace.resolution
        v = workspace.voxel_size
        # Voxel centres in the workspace frame, flattened in [i, j, k] C order.
        ax = (torch.arange(n, dtype=torch.float32, device=self.device) + 0.5) * v
        gi, gj, gk = torch.meshgrid(ax, ax, ax, indexing="ij")
        self._centres = torch.stack([gi.reshape(-1), gj.reshape(-1), gk.reshape(-1)], dim=1)
        self._ray_scale: dict[CameraIntrinsics, Any] = {}
        self.reset()

    def reset(self) -> None:
        n3 = self.workspace.resolution ** 3
        self._tsdf = self._torch.zeros(n3, dtype=self._torch.float32, device=self.device)
        self._weight = self._torch.zeros(n3, dtype=self._torch.float32, device=self.device)
        self.n_integrated = 0

    def _ray_scale_image(self, K: CameraIntrinsics):
        # ‖(x/z, y/z, 1)‖ per pixel: converts a depth difference to a distance along the ray.
        if K not in self._ray_scale:
            t = self._torch
            u = (t.arange(K.width, dtype=t.float32, device=self.device) - K.cx) / K.fx
            w = (t.arange(K.height, dtype=t.float32, device=self.device) - K.cy) / K.fy
            self._ray_scale[K] = t.sqrt(1.0 + u[None, :] ** 2 + w[:, None] ** 2).reshape(-1)
        return self._ray_scale[K]

    def _integrate(self, depth, intrinsics, X_TC):
        t = self._torch
        K = intrinsics
        with t.inference_mode():
            X_CT = t.as_tensor(np.linalg.inv(X_TC), dtype=t.float32, device=self.device)
            d_img = t.as_tensor(depth, device=self.device).reshape(-1)
            p = self._centres @ X_CT[:3, :3].T + X_CT[:3, 3]
            z = p[:, 2]
            zs = t.where(z > 0, z, t.ones_like(z))
            # +0.5 then truncation = nearest pixel, Open3D's rounding.
            u_f = p[:, 0] * K.fx / zs + K.cx + 0.5
            v_f = p[:, 1] * K.fy / zs + K.cy + 0.5
            ok = ((z > 0) & (u_f >= 1e-4) & (u_f < K.width - 1e-4)
                  & (v_f >= 1e-4) & (v_f < K.height - 1e-4))
            idx = t.where(ok, v_f.long() * K.width + u_f.long(), t.zeros_like(z, dtype=t.long))
            d = d_img[idx]
            sdf = (d - z) * self._ray_scale_image(K)[idx]
            ok &= (d > 0) & (sdf > -self.sdf_trunc)
            obs = t.clamp(sdf / self.sdf_trunc, max=1.0)
            w_old = self._weight
            w_new = w_old + ok.float()
            upd = (self._tsdf * w_old + obs) / t.clamp(w_new, min=1.0)
            self._tsdf = t.where(ok, upd, self._tsdf)
            self._weight = w_new

    def state(self) -> TsdfState:
        n = self.workspace.resolution
        return TsdfState(self._tsdf.reshape(n, n, n).cpu().numpy().copy(),
                         self._weight.reshape(n, n, n).cpu().numpy().copy())

    def set_state(self, state: TsdfState) -> None:
        self._check_state(state)
        t = self._torch
        self._tsdf = t.as_tensor(np.ascontiguousarray(state.tsdf, np.float32),
                                 device=self.device).reshape(-1).clone()
        self._weight = t.as_tensor(np.ascontiguousarray(state.weight, np.float32),
                                   device=self.device).reshape(-1).clone()

    def point_cloud(self):
        n = self.workspace.resolution
        with self._torch.inference_mode():
            pts_vox, nrm = _zero_crossings_torch(self._tsdf.reshape(n, n, n),
                                                 self._weight.reshape(n, n, n))
        pts = self.workspace.voxel_to_world(pts_vox.cpu().numpy().astype(np.float64))
        return pts, nrm.cpu().numpy().astype(np.float64)


def _trilinear_torch(vol, q):
    """Trilinear samples of ``vol`` (N, N, N) at continuous voxel coordinates ``q`` (P, 3)."""
    import torch

    n = vol.shape[0]
    i0 = torch.floor(q).long().clamp(0, n - 2)
    r = q - i0.to(q.dtype)
    out = torch.zeros(q.shape[0], dtype=vol.dtype, device=vol.device)
    for dx in (0, 1):
        wx = r[:, 0] if dx else 1 - r[:, 0]
        for dy in (0, 1):
            wy = r[:, 1] if dy else 1 - r[:, 1]
            for dz in (0, 1):
                wz = r[:, 2] if dz else 1 - r[:, 2]
                out += wx * wy * wz * vol[i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dz]
    return out


def _zero_crossings_torch(tsdf, weight):
    """Open3D-style surface points (voxel coordinates) and unit normals of a raw volume."""
    import torch

    n = tsdf.shape[0]
    ok = (weight != 0) & (tsdf < BAND) & (tsdf >= -BAND)
    interior = torch.zeros_like(ok)
    interior[1:n - 1, 1:n - 1, 1:n - 1] = True
    m0 = ok & interior
    pts = []
    for axis in range(3):
        # Pairs (idx0, idx0 + e_axis) with idx0 interior and idx0 + e_axis < n − 1.
        a = [slice(None)] * 3
        b = [slice(None)] * 3
        a[axis] = slice(0, n - 2)
        b[axis] = slice(1, n - 1)
        f0, f1 = tsdf[tuple(a)], tsdf[tuple(b)]
        hit = m0[tuple(a)] & ok[tuple(b)] & (f0 * f1 < 0)
        idx = torch.nonzero(hit)
        if idx.numel() == 0:
            continue
        r0 = f0[hit].abs()
        r1 = f1[hit].abs()
        p = idx.to(torch.float32)
        p[:, axis] += r0 / (r0 + r1)
        pts.append(p)
    if not pts:
        z = torch.zeros((0, 3), dtype=torch.float32, device=tsdf.device)
        return z, z.clone()
    p = torch.cat(pts)
    grad = torch.empty_like(p)
    h = 0.99  # Open3D's half gap, in voxels.
    for i in range(3):
        e = torch.zeros(3, dtype=p.dtype, device=p.device)
        e[i] = h
        grad[:, i] = _trilinear_torch(tsdf, p + e) - _trilinear_torch(tsdf, p - e)
    nrm = grad / grad.norm(dim=1, keepdim=True).clamp(min=1e-12)
    return p, nrm


def floor_crossings(state: TsdfState, workspace: Workspace) -> tuple[np.ndarray, np.ndarray]:
    """Zero crossings between voxel layers k = 0 and k = 1 (world points, ±z unit normals).

    Open3D's ``extract_point_cloud`` (and ``point_cloud`` of both backends, which follow it)
    starts a crossing only at an interior voxel, so a surface between the two lowest layers
    yields no point. Where the workspace's floor is the table top (the station's volume), that
    is the top of every object lower than 1.5 voxels: a ring lying flat, 14 mm high, has no
    surface point at 40³ although the grid holds it (20 voxel pairs change sign). The station's
    point cloud adds these points (``TsdfFusion``, ``AsyncPerception``), so the executive's
    clear check sees such an object; the benchmark's observation keeps Open3D's cloud.
    """
    t, w = state.tsdf, state.weight
    f0, f1 = t[:, :, 0], t[:, :, 1]
    ok = (w[:, :, 0] != 0) & (w[:, :, 1] != 0) & (f0 < BAND) & (f0 >= -BAND) \
        & (f1 < BAND) & (f1 >= -BAND)
    hit = ok & (f0 * f1 < 0)
    i, j = np.nonzero(hit)
    r0, r1 = np.abs(f0[hit]).astype(float), np.abs(f1[hit]).astype(float)
    vox = np.stack([i, j, r0 / (r0 + r1)], axis=1).astype(float)
    normals = np.zeros((len(vox), 3))
    normals[:, 2] = np.sign(f1[hit] - f0[hit])  # towards free space
    return workspace.voxel_to_world(vox), normals


def make_tsdf_fuser(backend: str = "open3d", workspace: Workspace | None = None, *,
                    truncation_voxels: float = 4.0, device=None) -> TsdfFuser:
    """A TSDF fuser over ``workspace`` (default ``Workspace()``).

    Args:
        backend: ``"open3d"`` (CPU, the reference) or ``"torch"`` (CPU/CUDA).
        workspace: volume placement and resolution.
        truncation_voxels: truncation distance in voxels.
        device: torch device for the torch backend (``None``: CUDA if available); must be
            ``None`` or ``"cpu"`` for Open3D.
    """
    workspace = Workspace() if workspace is None else workspace
    if backend == "open3d":
        if device not in (None, "cpu"):
            raise ValueError(f"the open3d TSDF backend runs on the CPU only, got device={device}")
        return Open3dTsdfFuser(workspace, truncation_voxels)
    if backend == "torch":
        return TorchTsdfFuser(workspace, truncation_voxels, device=device)
    raise ValueError(f"unknown TSDF backend {backend!r}; expected 'open3d' or 'torch'")


def fuse_views(depths, intrinsics, poses, *, backend: str = "open3d",
               workspace: Workspace | None = None, truncation_voxels: float = 4.0,
               device=None) -> TsdfFuser:
    """A fresh fuser (``make_tsdf_fuser``) with every (depth, X_WC) view integrated, in order.

    The one render-and-fuse of the package: data generation and its rebuild, the benchmark's
    observation, the EGAD classes, the asynchronous perception and the dataset reader of VGN's
    raw layout (``learning.dataset.perception_fuse``) all fuse through it (the
    generator and ``miscgrasp dataset rebuild`` agree bit for bit because they share it).

    Args:
        depths: depth images (H, W, metres), e.g. rendered (and noised) per camera.
        intrinsics: one ``CameraIntrinsics`` for every view, or a sequence of them, one per
            view (cameras of different models).
        poses: camera poses X_WC (4×4), one per view.
        backend, workspace, truncation_voxels, device: as ``make_tsdf_fuser``.
    """
    fuser = make_tsdf_fuser(backend, workspace, truncation_voxels=truncation_voxels,
                            device=device)
    depths, poses = list(depths), list(poses)
    if isinstance(intrinsics, CameraIntrinsics):
        intrinsics = [intrinsics] * len(depths)
    else:
        intrinsics = list(intrinsics)
        if len(intrinsics) != len(depths):
            raise ValueError(f"{len(intrinsics)} intrinsics for {len(depths)} depth images")
    for depth, K, X_WC in zip(depths, intrinsics, poses, strict=True):
        fuser.integrate(depth, K, X_WC)
    return fuser
