# An experiment, not used by any shipped checkpoint: fine-tuning a checkpoint
# trained with train_cpu_40.yaml on the same batches plus geometric hard negatives (not in
# the paper):
#   miscgrasp train --model miscgrasp --data data/train_pile,data/train_packed \
#     --out runs/trial_finetune/release_miscgrasp_40_ft \
#     --config models/tools/finetune_geometric_40.yaml \
#     --init-weights runs/release_miscgrasp_40 --steps 400 --num-threads 2
# At 512 band voxels per scene the network's own grasp is checked by geometry (it closes on
# no object voxel, or the gripper enters one: learning/grasp_checks.py) and the 32 highest-scoring failures of each scene are
# trained toward quality 0. From scratch this term kept MISCGrasp below quality 0.5 at every
# labelled grasp (validation recall 0 at steps 200-600), so here it starts from learned
# weights at a tenth of the learning rate. Measured: quality fell everywhere (max 0.46 on the
# validation grasps) without a better ranking (average precision 0.217 vs 0.233).
scenes_per_batch: 4
positives_per_scene: 8
negatives_per_scene: 16
lr_initial: 1.0e-5
lr_max: 1.0e-4
pct_start: 0.2
contrast_weight: 0.5
geometric_queries_per_scene: 512
geometric_hardest_per_scene: 32
geometric_weight: 0.5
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
