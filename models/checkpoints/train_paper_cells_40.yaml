# Training configuration of the paper's network at the paper's cell sizes on a 40³ grid
# (registry name miscgrasp-paper-cells: FPN levels 40³/20³/10³, IT + ET, NNCLR contrast).
# Flags on the command line (--model, --data, --out, --steps) complete it;
# models/tools/train_paper_cells.sh gives the exact commands.
scenes_per_batch: 4
# Every label of the crop in the one forward pass, heads only at the labelled voxels.
labels_per_scene: 128
# A random 24³ cube (24 cm) holding a labelled voxel: the whole 40³ volume costs ≈ 4× a
# cropped step at these levels (benchmarks/results/paper_scales.md). Validation and
# detection see whole volumes.
crop_size: 24
channels_last: false
contrast_other_scenes: true
# The paper's peak learning rate (4e-4); its warm-up share shortened for a run of thousands
# of steps instead of the paper's 265k.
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
device: cpu
num_threads: 1
keep_weights_every: 1000
