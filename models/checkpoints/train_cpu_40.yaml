# Training configuration of the released CPU checkpoints (MISCGrasp and VGN, same data, same
# budget). Flags on the command line (--model, --data, --out, --steps) complete it.
scenes_per_batch: 4
positives_per_scene: 8
negatives_per_scene: 16
lr_initial: 4.0e-5
lr_max: 4.0e-4
pct_start: 0.3
contrast_weight: 0.5
val_fraction: 0.1
val_every: 200
val_max_scenes: 20
checkpoint_every: 100
keep_checkpoints: 2
log_every: 10
augment: true
seed: 0
device: cpu
num_threads: 1
