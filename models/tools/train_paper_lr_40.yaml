# models/checkpoints/train_cpu_40.yaml at the paper's peak learning rate, 4e-4: the
# configuration of miscgrasp_skip_40 and miscgrasp_skip_infonce_40 (at 1e-3 MISCGrasp's
# quality head died on 1,237 scenes: models/checkpoints/cards/miscgrasp_40.md). Flags on the
# command line (--model, --data, --out, --steps) complete it; models/tools/make_release.sh
# gives the exact commands.
scenes_per_batch: 4
# Every label of a scene in the one forward pass (antipodal scenes hold ~80), heads only at
# the labelled voxels: 15x (VGN) / 8x (MISCGrasp) the label visits per second of the paper's
# 8 + 16 quotas (benchmarks/results/training.md).
labels_per_scene: 128
channels_last: false  # the release scripts turn it on for VGN only (it slows MISCGrasp)
contrast_other_scenes: true
# One-cycle from lr_initial to lr_max (the paper's peak), warm-up pct_start of the steps.
lr_initial: 4.0e-5
lr_max: 4.0e-4
grad_clip: 1.0
pct_start: 0.3
contrast_weight: 0.5
val_fraction: 0.05
val_every: 500
val_max_scenes: 40
checkpoint_every: 250
keep_checkpoints: 2
# The weights of every 1,000th step stay beside the rolling checkpoints (learning curves);
# the training itself is the same without it.
keep_weights_every: 1000
log_every: 25
augment: true
seed: 0
device: cpu
num_threads: 1
