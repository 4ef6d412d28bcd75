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
scene_type: pile
seed: 1
created: '2026-12-16T15:12:13'
updated: '2026-12-22T03:42:45'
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
  grasps: 184195
  positives: 56336
  power: 137654
  pruned: 68756
  trials: 191596
  negatives: 127859
  pinch: 46541
  skipped: 90
config:
  scene_type: pile
  object_sets:
  - procedural
  - vgn-pile-train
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
  workers: 1
  worker_scenes: 200
  ray_address: null
  objects_root: null
  merge_every_s: 30.0
  progress: true
compact_format_version: 1
skipped:
- index: 36
  scene_id: pile_000036
  seed: 2649647853
  reason: 'SceneError: scene seed 2649647853: no object stayed in the workspace'
- index: 59
  scene_id: pile_000059
  seed: 876673636
  reason: 'SceneError: scene seed 876673636: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 105
  scene_id: pile_000105
  seed: 3556873808
  reason: 'SceneError: scene seed 3556873808: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 134
  scene_id: pile_000134
  seed: 3198161907
  reason: 'SceneError: scene seed 3198161907: physics failed while settling (The initial
    guess for line search is NaN. The typical root cause for this failure is usually
    outside the solver, when there are not en'
- index: 173
  scene_id: pile_000173
  seed: 1491093012
  reason: 'SceneError: scene seed 1491093012: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 195
  scene_id: pile_000195
  seed: 2511766274
  reason: 'SceneError: scene seed 2511766274: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 235
  scene_id: pile_000235
  seed: 3933273917
  reason: 'SceneError: scene seed 3933273917: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 243
  scene_id: pile_000243
  seed: 66584251
  reason: 'SceneError: scene seed 66584251: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source id'
- index: 299
  scene_id: pile_000299
  seed: 1548898682
  reason: 'SceneError: scene seed 1548898682: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 304
  scene_id: pile_000304
  seed: 3184146291
  reason: 'SceneError: scene seed 3184146291: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 306
  scene_id: pile_000306
  seed: 3585537998
  reason: 'SceneError: scene seed 3585537998: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 325
  scene_id: pile_000325
  seed: 525462714
  reason: 'SceneError: scene seed 525462714: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 375
  scene_id: pile_000375
  seed: 3485763336
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 2742 and
    name ''plant''.'
- index: 388
  scene_id: pile_000388
  seed: 4109187907
  reason: 'SceneError: scene seed 4109187907: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 396
  scene_id: pile_000396
  seed: 3771925421
  reason: 'SceneError: scene seed 3771925421: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 397
  scene_id: pile_000397
  seed: 1084341423
  reason: 'SceneError: scene seed 1084341423: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 435
  scene_id: pile_000435
  seed: 1837223164
  reason: 'SceneError: scene seed 1837223164: physics failed while settling (Call
    to Solve() failed: factorization not ready.)'
- index: 451
  scene_id: pile_000451
  seed: 3241036867
  reason: 'SceneError: scene seed 3241036867: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 502
  scene_id: pile_000502
  seed: 2797674575
  reason: 'SceneError: scene seed 2797674575: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 564
  scene_id: pile_000564
  seed: 3019349969
  reason: 'SceneError: scene seed 3019349969: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 616
  scene_id: pile_000616
  seed: 3639802144
  reason: 'SceneError: scene seed 3639802144: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 626
  scene_id: pile_000626
  seed: 1880094863
  reason: 'SceneError: scene seed 1880094863: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 658
  scene_id: pile_000658
  seed: 1663143478
  reason: 'SceneError: scene seed 1663143478: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 690
  scene_id: pile_000690
  seed: 1713287562
  reason: 'SceneError: scene seed 1713287562: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 692
  scene_id: pile_000692
  seed: 1533086495
  reason: 'SceneError: scene seed 1533086495: no object stayed in the workspace'
- index: 782
  scene_id: pile_000782
  seed: 359460662
  reason: 'SceneError: scene seed 359460662: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 788
  scene_id: pile_000788
  seed: 2584480671
  reason: 'SceneError: scene seed 2584480671: physics failed while settling (Call
    to Solve() failed: factorization not ready.)'
- index: 869
  scene_id: pile_000869
  seed: 4007015297
  reason: 'SceneError: scene seed 4007015297: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 937
  scene_id: pile_000937
  seed: 77567369
  reason: 'SceneError: scene seed 77567369: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source id'
- index: 1031
  scene_id: pile_001031
  seed: 3949741331
  reason: 'SceneError: scene seed 3949741331: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1055
  scene_id: pile_001055
  seed: 4173195191
  reason: 'SceneError: scene seed 4173195191: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1061
  scene_id: pile_001061
  seed: 3608995350
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 6937 and
    name ''plant''.'
- index: 1095
  scene_id: pile_001095
  seed: 226099748
  reason: 'SceneError: scene seed 226099748: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 1105
  scene_id: pile_001105
  seed: 2004856640
  reason: 'SceneError: scene seed 2004856640: physics failed while settling (Call
    to Solve() failed: factorization not ready.)'
- index: 1137
  scene_id: pile_001137
  seed: 1479516096
  reason: 'SceneError: scene seed 1479516096: no object stayed in the workspace'
- index: 1221
  scene_id: pile_001221
  seed: 3633362188
  reason: 'SceneError: scene seed 3633362188: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1245
  scene_id: pile_001245
  seed: 357469888
  reason: 'SceneError: scene seed 357469888: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 1299
  scene_id: pile_001299
  seed: 39225275
  reason: 'SceneError: scene seed 39225275: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source id'
- index: 1326
  scene_id: pile_001326
  seed: 1823005475
  reason: 'SceneError: scene seed 1823005475: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1337
  scene_id: pile_001337
  seed: 2560902361
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 788240
    and name ''plant''.'
- index: 1346
  scene_id: pile_001346
  seed: 453589304
  reason: 'SceneError: scene seed 453589304: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 1378
  scene_id: pile_001378
  seed: 1201537963
  reason: 'SceneError: scene seed 1201537963: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1383
  scene_id: pile_001383
  seed: 76370178
  reason: 'SceneError: scene seed 76370178: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source id'
- index: 1415
  scene_id: pile_001415
  seed: 2042544645
  reason: 'SceneError: scene seed 2042544645: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1426
  scene_id: pile_001426
  seed: 3822366425
  reason: 'SceneError: scene seed 3822366425: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1551
  scene_id: pile_001551
  seed: 1095722390
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 357830
    and name ''plant''.'
- index: 1563
  scene_id: pile_001563
  seed: 682213227
  reason: 'SceneError: scene seed 682213227: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 1564
  scene_id: pile_001564
  seed: 497546652
  reason: 'SceneError: scene seed 497546652: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 1629
  scene_id: pile_001629
  seed: 2227978952
  reason: 'SceneError: scene seed 2227978952: no object stayed in the workspace'
- index: 1656
  scene_id: pile_001656
  seed: 3652729974
  reason: 'SceneError: scene seed 3652729974: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1658
  scene_id: pile_001658
  seed: 3921084741
  reason: 'SceneError: scene seed 3921084741: physics failed while settling (Call
    to Solve() failed: factorization not ready.)'
- index: 1685
  scene_id: pile_001685
  seed: 2462377003
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 1116813
    and name ''plant''.'
- index: 1686
  scene_id: pile_001686
  seed: 3279887492
  reason: 'SceneError: scene seed 3279887492: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1690
  scene_id: pile_001690
  seed: 374552591
  reason: 'RuntimeError: Call to Solve() failed: factorization not ready.'
- index: 1697
  scene_id: pile_001697
  seed: 4028674477
  reason: 'SceneError: scene seed 4028674477: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1731
  scene_id: pile_001731
  seed: 3184227142
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 1359271
    and name ''plant''.'
- index: 1774
  scene_id: pile_001774
  seed: 3377485511
  reason: 'SceneError: scene seed 3377485511: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1790
  scene_id: pile_001790
  seed: 51179974
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 1697990
    and name ''plant''.'
- index: 1796
  scene_id: pile_001796
  seed: 4121224477
  reason: 'SceneError: scene seed 4121224477: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1797
  scene_id: pile_001797
  seed: 2119863115
  reason: 'SceneError: scene seed 2119863115: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1844
  scene_id: pile_001844
  seed: 1787288902
  reason: 'SceneError: scene seed 1787288902: physics failed while settling (Call
    to Solve() failed: factorization not ready.)'
- index: 1883
  scene_id: pile_001883
  seed: 129740223
  reason: 'SceneError: scene seed 129740223: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 1896
  scene_id: pile_001896
  seed: 1942998042
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 58710 and
    name ''plant''.'
- index: 1917
  scene_id: pile_001917
  seed: 3452941796
  reason: 'SceneError: scene seed 3452941796: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 1930
  scene_id: pile_001930
  seed: 2475017302
  reason: 'SceneError: scene seed 2475017302: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2048
  scene_id: pile_002048
  seed: 743444227
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 977362
    and name ''plant''.'
- index: 2053
  scene_id: pile_002053
  seed: 2041814765
  reason: 'SceneError: scene seed 2041814765: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2057
  scene_id: pile_002057
  seed: 3555892196
  reason: 'RuntimeError: SceneGraph encountered a non-finite value (e.g., NaN or infinity)
    on a pose input port. It came from the input associated with source id 1022193
    and name ''plant''.'
- index: 2110
  scene_id: pile_002110
  seed: 1943179070
  reason: 'SceneError: scene seed 1943179070: no object stayed in the workspace'
- index: 2117
  scene_id: pile_002117
  seed: 1560748632
  reason: 'SceneError: scene seed 1560748632: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2150
  scene_id: pile_002150
  seed: 3158529730
  reason: 'SceneError: scene seed 3158529730: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2203
  scene_id: pile_002203
  seed: 1503532867
  reason: 'SceneError: scene seed 1503532867: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2211
  scene_id: pile_002211
  seed: 1963690711
  reason: 'SceneError: scene seed 1963690711: physics failed while settling (Call
    to Solve() failed: factorization not ready.)'
- index: 2216
  scene_id: pile_002216
  seed: 321856571
  reason: 'SceneError: scene seed 321856571: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 2225
  scene_id: pile_002225
  seed: 1298694348
  reason: 'SceneError: scene seed 1298694348: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2242
  scene_id: pile_002242
  seed: 4239895208
  reason: 'SceneError: scene seed 4239895208: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2281
  scene_id: pile_002281
  seed: 14687527
  reason: 'SceneError: scene seed 14687527: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source id'
- index: 2307
  scene_id: pile_002307
  seed: 2177892487
  reason: 'SceneError: scene seed 2177892487: no object stayed in the workspace'
- index: 2309
  scene_id: pile_002309
  seed: 3376077824
  reason: 'SceneError: scene seed 3376077824: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2329
  scene_id: pile_002329
  seed: 185934755
  reason: 'SceneError: scene seed 185934755: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 2360
  scene_id: pile_002360
  seed: 1581771943
  reason: 'SceneError: scene seed 1581771943: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2379
  scene_id: pile_002379
  seed: 187654002
  reason: 'SceneError: scene seed 187654002: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source i'
- index: 2393
  scene_id: pile_002393
  seed: 4264515125
  reason: 'SceneError: scene seed 4264515125: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2416
  scene_id: pile_002416
  seed: 2981374368
  reason: 'SceneError: scene seed 2981374368: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2424
  scene_id: pile_002424
  seed: 4032911586
  reason: 'SceneError: scene seed 4032911586: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2461
  scene_id: pile_002461
  seed: 1840230492
  reason: 'RuntimeError: Call to Solve() failed: factorization not ready.'
- index: 2470
  scene_id: pile_002470
  seed: 2807847977
  reason: 'SceneError: scene seed 2807847977: no object stayed in the workspace'
- index: 2495
  scene_id: pile_002495
  seed: 3442658880
  reason: 'SceneError: scene seed 3442658880: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2506
  scene_id: pile_002506
  seed: 1783836121
  reason: 'SceneError: scene seed 1783836121: physics failed while settling (SceneGraph
    encountered a non-finite value (e.g., NaN or infinity) on a pose input port. It
    came from the input associated with source '
- index: 2545
  scene_id: pile_002545
  seed: 118262020
  reason: 'SceneError: scene seed 118262020: physics failed while settling (Call to
    Solve() failed: factorization not ready.)'
