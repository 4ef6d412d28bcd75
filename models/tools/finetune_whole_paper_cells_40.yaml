# Fine-tune of the paper's network on whole 40³ volumes (models/tools/train_paper_cells.sh
# finetune-whole): the settings of train_paper_cells_40.yaml but no crops, at a quarter of
# its peak learning rate. IT's channel attention averages its whole input and ET attends
# over every top-level cell: trained on 24³ crops they see 6³ top-level cells, in detection
# 10³, and a crop's mean is not a whole volume's (the whole-volume loss of crop-trained
# labels is higher: benchmarks/results/paper_scales.md).
scenes_per_batch: 4
# Every label of the volume in the one forward pass, heads only at the labelled voxels.
labels_per_scene: 128
# Whole volumes, as validation and detection see them (≈ 4× a 24³-crop step).
crop_size: 0
channels_last: false
contrast_other_scenes: true
# From trained weights: a quarter of the training run's peak.
lr_initial: 1.0e-5
lr_max: 1.0e-4
grad_clip: 1.0
pct_start: 0.2
contrast_weight: 0.5
val_fraction: 0.05
val_every: 250
val_max_scenes: 40
checkpoint_every: 100
keep_checkpoints: 2
log_every: 25
augment: true
seed: 0
device: cpu
num_threads: 1
keep_weights_every: 250
