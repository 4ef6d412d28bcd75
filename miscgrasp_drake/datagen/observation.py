"""Which views a stored training volume is fused from.

``rig`` (the default): the generator's randomised rig (``RigConfig``), noise-free; the same
views sample, prune and label the grasps. An evaluation protocol's name
(``perception.rigs.PROTOCOL_CAMERAS``, the evaluation protocols' cameras: ``giga``,
``paper``): that protocol's
cameras, intrinsics and depth noise, so that a network trains on the volumes it is tested
on. GIGA does this: its generator samples and labels grasps on six random views but stores
one side view, which its dataset construction fuses with dex noise
(``construct_dataset_parallel.py --single-view --add-noise dex``). Here too the candidates,
the pruning and the labels keep the rig's views; only the stored volume changes, so one
compact dataset (``datagen.compact``) rebuilds into either.
"""

from __future__ import annotations

import numpy as np

from miscgrasp_drake.perception.rigs import PROTOCOL_CAMERAS

#: The generator's own randomised rig.
RIG = "rig"

#: The protocols whose cameras a volume can be fused from (``perception.rigs.
#: PROTOCOL_CAMERAS``, which the evaluation protocols use too).
PROTOCOL_OBSERVATIONS = tuple(PROTOCOL_CAMERAS)

OBSERVATIONS = (RIG, *PROTOCOL_OBSERVATIONS)


def noise_stream(seed: int) -> np.random.Generator:
    """The depth-noise stream of the scene of seed ``seed``: its own sequence, apart from
    ``pipeline.scene_streams``, so that the other streams keep their draws."""
    return np.random.default_rng(np.random.SeedSequence([seed, 4]))


def protocol_views(name: str, world, workspace, seed: int):
    """The views of protocol ``name`` of a scene: ``(depths, poses X_TC, intrinsics)``, the
    depths with the protocol's noise drawn from ``noise_stream(seed)``."""
    from miscgrasp_drake.perception.depth_noise import apply_depth_noise, make_depth_noise

    if name not in PROTOCOL_OBSERVATIONS:
        raise ValueError(f"unknown observation {name!r}; expected one of "
                         f"{', '.join(OBSERVATIONS)}")
    cameras = PROTOCOL_CAMERAS[name]
    K = cameras.intrinsics
    noise = make_depth_noise(cameras.depth_noise)
    rng = noise_stream(seed)
    poses = cameras.rig.poses(workspace)
    depths = [apply_depth_noise(world.render_depth(X, K), noise, rng, focal_px=K.fx)
              for X in poses]
    return depths, poses, K
