# The paper's network trained on whole 40³ volumes from the start (models/tools/
# train_paper_cells.sh train-whole): the release configuration without crops, so that IT's
# channel attention and ET's global attention see in training the whole, mostly empty
# workspace that detection gives them. On one CPU thread a step costs ≈ 8 s (6,000 steps ≈
# 13 h): the recipe for a CUDA device (DEVICE=cuda) or a many-core machine; on two cores the
# crops-then-whole recipe (`recipe`) is the one that fits.
scenes_per_batch: 4
# Every label of the volume in the one forward pass, heads only at the labelled voxels.
labels_per_scene: 128
crop_size: 0
channels_last: false
contrast_other_scenes: true
# The paper's peak learning rate, as the crop-trained release.
lr_initial: 4.0e-5
lr_max: 4.0e-4
grad_clip: 1.0
pct_start: 0.2
contrast_weight: 0.5
val_fraction: 0.05
val_every: 500
val_max_scenes: 40
checkpoint_every: 250
keep_checkpoints: 2
log_every: 25
augment: true
seed: 0
device: auto
keep_weights_every: 1000
