# Data generation with antipodal proposals beside VGN's sampler (issue 14): each antipodal
# proposal is one orientation, one physics trial (or a free pruned negative); VGN's points
# keep their six yaws. Every labelled candidate is kept (VGN keeps every trial).
grasp_points: 16
antipodal_grasps: 64
keep_all: true
prune_sweep_samples: 3
