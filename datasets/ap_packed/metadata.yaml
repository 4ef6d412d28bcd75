format: miscgrasp-datagen
format_version: 1
workspace_size: 0.4
resolution: 40
tsdf_convention: unit
csv_columns:
- scene_id
- qx
- qy
- qz
- qw
- x
- y
- z
- width
- label
- grasp_type
- opening
- extent
- depth
- yaw_index
- outcome
- outcomes
- pruned
- n_pruned
- n_trials
- proposal
scene_type: packed
seed: 1
created: '2026-12-16T15:12:13'
updated: '2026-12-22T05:51:57'
versions:
  miscgrasp_drake: 0.1.0
  drake: 1.51.1
  numpy: 2.4.6
  open3d: 0.20.0
  torch: 2.13.0+cpu
  trimesh: 5.2.5
  scipy: 1.17.1
counts:
  scenes: 2500
  grasps: 194824
  positives: 57523
  power: 134581
  pruned: 81620
  trials: 197335
  negatives: 137301
  pinch: 60243
  skipped: 9
config:
  scene_type: packed
  object_sets:
  - procedural
  - vgn-packed-train
  scale_mode: paper
  poisson_mean: 4.0
  min_objects: 2
  max_objects: 12
  settle_time: 1.5
  num_scenes: 2500
  seed: 1
  workspace_size: 0.4
  resolution: 40
  truncation_voxels: 4.0
  highres_resolution: 120
  highres_truncation_voxels: 4.0
  tsdf_backend: open3d
  rig:
    min_views: 6
    max_views: 6
    radius_range:
    - 1.6
    - 2.4
    polar_range:
    - 0.0
    - 0.7853981633974483
    target_height: 0.5
    intrinsics: d435
  grasp_points: 16
  yaws: 6
  depth_range:
  - -0.1
  - 1.1
  normal_z_min: -0.1
  antipodal_grasps: 64
  surface_margin: 0.02
  prune: true
  prune_grid: train
  prune_finger_samples: 2
  prune_sweep_samples: 3
  positives: 8
  negatives: 64
  stop_when_balanced: true
  keep_all: true
  pinch_width_fraction: 0.5
  occupancy_points: 10000
  save_depth: true
  workers: 2
  worker_scenes: 200
  ray_address: null
  objects_root: null
  merge_every_s: 30.0
  progress: true
compact_format_version: 1
skipped:
- index: 90
  scene_id: packed_000090
  seed: 2621275219
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 308 and
    name ''plant''.'
- index: 499
  scene_id: packed_000499
  seed: 3953877106
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 4031 and
    name ''plant''.'
- index: 616
  scene_id: packed_000616
  seed: 3639802144
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 6834 and
    name ''plant''.'
- index: 1526
  scene_id: packed_001526
  seed: 3496696993
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 957039
    and name ''plant''.'
- index: 1665
  scene_id: packed_001665
  seed: 2983471152
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 218209
    and name ''plant''.'
- index: 1916
  scene_id: packed_001916
  seed: 797522662
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 981057
    and name ''plant''.'
- index: 1917
  scene_id: packed_001917
  seed: 3452941796
  reason: 'SceneError: scene seed 3452941796: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2009
  scene_id: packed_002009
  seed: 1393265058
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 56343 and
    name ''plant''.'
- index: 2051
  scene_id: packed_002051
  seed: 2041773296
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 182882
    and name ''plant''.'
