"""Scene descriptions: which objects, at which scale and pose. Small JSON files.

A scene is data (``SceneDescription``); physics happens in ``sim.world.GraspWorld``. Poses
are in the workspace frame T (lower corner of the workspace cube on the table, z up), as
position + unit quaternion (w, x, y, z).
"""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path

import numpy as np

from miscgrasp_drake.atomic import atomic_write_text

SCENE_FORMAT_VERSION = 1


@dc.dataclass
class SceneObject:
    """One object of a scene.

    Args:
        set_name: the object set it comes from (registry name or folder path).
        name: the object's name within the set (e.g. ``A0-small``).
        scale: uniform scale applied to the imported asset.
        position: p_TO of the object's body frame (its centre of mass), metres.
        quaternion_wxyz: orientation R_TO.
        removed: whether the object has been taken out of the scene (grasped away).
    """

    set_name: str
    name: str
    scale: float
    position: tuple[float, float, float]
    quaternion_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    removed: bool = False


@dc.dataclass
class SceneDescription:
    """A reproducible scene: type, seed and objects with their settled poses."""

    scene_type: str  # "single", "pile" or "packed"
    seed: int
    objects: list[SceneObject]
    workspace_size: float = 0.4
    scene_id: str = ""

    @property
    def active_objects(self) -> list[int]:
        return [i for i, o in enumerate(self.objects) if not o.removed]

    def to_json(self) -> str:
        data = {"format_version": SCENE_FORMAT_VERSION, **dc.asdict(self)}
        return json.dumps(data, indent=1, sort_keys=False)

    @classmethod
    def from_json(cls, text: str) -> SceneDescription:
        data = json.loads(text)
        version = data.pop("format_version", None)
        if version != SCENE_FORMAT_VERSION:
            raise ValueError(f"unsupported scene format version {version!r} "
                             f"(expected {SCENE_FORMAT_VERSION})")
        objects = [SceneObject(**{k: tuple(v) if isinstance(v, list) else v for k, v in o.items()})
                   for o in data.pop("objects")]
        return cls(objects=objects, **data)

    def save(self, path: str | Path) -> Path:
        """Writes the JSON atomically (a temp file renamed into place)."""
        return atomic_write_text(path, self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> SceneDescription:
        return cls.from_json(Path(path).read_text())

    def with_poses(self, poses: list[tuple[np.ndarray, np.ndarray]]) -> SceneDescription:
        """A copy with the objects' (position, quaternion_wxyz) replaced."""
        objects = [dc.replace(o, position=tuple(float(x) for x in p),
                              quaternion_wxyz=tuple(float(x) for x in q))
                   for o, (p, q) in zip(self.objects, poses, strict=True)]
        return dc.replace(self, objects=objects)
