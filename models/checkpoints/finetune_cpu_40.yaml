# Fine-tuning configuration: train_cpu_40.yaml with a gentler one-cycle (peak 5e-4, 10 %
# warm-up), for a run started from a checkpoint's weights (--init-weights), e.g. vgn_40 or
# miscgrasp_40 on more scenes (not shipped: such fine-tunes did not beat the checkpoint they
# started from, benchmarks/results/heldout_validation.md). The validation split is a
# per-scene hash draw, so scenes added while a run trains never leak from validation into
# training.
scenes_per_batch: 4
# Every label of a scene in the one forward pass (antipodal scenes hold ~80), heads only at
# the labelled voxels: 15x (VGN) / 8x (MISCGrasp) the label visits per second of the paper's
# 8 + 16 quotas (benchmarks/results/training.md).
labels_per_scene: 128
channels_last: false  # the release scripts turn it on for VGN only (it slows MISCGrasp)
contrast_other_scenes: true
# The paper's 4e-4 peak is for ~265k steps; a run of a few thousand learns quality faster
# at 1e-3 (VGN pilot on 140 scenes: quality loss 0.64 at step 350 vs 0.80 at 4e-4).
lr_initial: 5.0e-5
lr_max: 5.0e-4
grad_clip: 1.0
pct_start: 0.1
contrast_weight: 0.5
val_fraction: 0.05
val_every: 500
val_max_scenes: 40
checkpoint_every: 250
keep_checkpoints: 2
log_every: 25
augment: true
augment_rotation: true
seed: 0
device: cpu
num_threads: 1
