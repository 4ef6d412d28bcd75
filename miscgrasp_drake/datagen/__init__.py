"""Grasp data generation: scenes → rig → TSDF → candidates → keypoint pre-pruning → trials.

``config.DataGenConfig`` (what to generate), ``pipeline.generate_scene`` (one scene, pure in
its seed), ``runner.run`` (local processes or Ray, resumable), ``storage`` (the on-disk
layout and its reader), ``cli`` (``miscgrasp generate-data``).
"""
