#!/bin/bash
# Sensitivity to the blend's alpha: rot2 and rot3 blended at 0.3 (0.3 fine-tuned + 0.7 train-long), the two Strecha scenes
# at make eval-real STEER=1's settings, one thread each, side by side, once lr3eval.sh ends; eval code 3c9c990 (r2).
set -x
while pgrep -f lr3eval.sh >/dev/null; do sleep 20; done
date
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
for run in rot2 rot3; do
  .venv/bin/python <scratch>/wise/wise.py <scratch>/$run/run/checkpoints/last.ckpt 0.3 <scratch>/wise/${run}_a30.pt || exit 1
done
for run in rot2 rot3; do
  ( for scene in strecha_fountain_p11 strecha_herz_jesus_p8; do
      .venv/bin/capslight-eval benchmark=pose benchmark.root=../shared/data/pose/$scene benchmark.resize=640 benchmark.max_keypoints=1024 \
        'methods=[caps,sift]' ckpt=<scratch>/wise/${run}_a30.pt method.steer_rotation_bins=8 'method.steer_scales=[2,1.41,1,0.71,0.5,0.35,0.25]' \
        method.steer_canonical_size=5.2 method.steer_keep_upright=true output_dir=<scratch>/wise/${run}_a30_steer/pose_$scene || exit 1
    done ) > <scratch>/wise/${run}_a30.log 2>&1 &
done
wait
echo "alpha 0.3 done"
date
