# The 80³ side of the resolution probe (models/tools/train_paper_cells.sh probe): the paper's
# network at its own 80³ grid (registry name miscgrasp, levels 40³/20³/10³), otherwise
# models/checkpoints/train_paper_cells_40.yaml.
scenes_per_batch: 4
# Every label of the crop in the one forward pass, heads only at the labelled voxels.
labels_per_scene: 128
# A random 48³ cube: 24 cm, the physical size of the 40³ run's 24³ crop.
crop_size: 48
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
