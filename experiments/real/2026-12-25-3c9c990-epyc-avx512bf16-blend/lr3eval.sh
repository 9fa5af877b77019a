#!/bin/bash
# Once lr3.sh ends: lr3's last checkpoint and its blend (0.5, with the train-long weights it started from, e04881d's caps.pt copied
# before the blend shipped) scored by make eval-real STEER=1, one thread each, side by side; eval code 3c9c990 (r2), blend by capslight.pretrained at b7e6090 (main).
set -x
while pgrep -f lr3.sh >/dev/null; do sleep 20; done
date
cd <clone-main> && OMP_NUM_THREADS=1 .venv/bin/python -m capslight.pretrained ckpt=<scratch>/lr3/run/checkpoints/last.ckpt \
  blend_with=<scratch>/wise/caps_e04881d.pt blend_alpha=0.5 out=<scratch>/lr3/blend_a50.pt || exit 1
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
make eval-real CKPT=<scratch>/lr3/run/checkpoints/last.ckpt STEER=1 OUT=<scratch>/lr3/eval_real_steer > <scratch>/lr3eval_plain.log 2>&1 &
make eval-real CKPT=<scratch>/lr3/blend_a50.pt STEER=1 OUT=<scratch>/lr3/blend_a50_steer > <scratch>/lr3eval_blend.log 2>&1
wait
echo "evals done"
date
