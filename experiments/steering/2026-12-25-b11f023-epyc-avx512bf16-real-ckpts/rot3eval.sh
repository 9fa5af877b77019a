#!/bin/bash
# rot3's last checkpoint scored by make eval-real STEER=1 at one thread, code b11f023, once rot3.sh ends.
set -x
while pgrep -f rot3.sh >/dev/null; do sleep 20; done
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
date
make eval-real CKPT=<scratch>/rot3/run/checkpoints/last.ckpt STEER=1 OUT=<scratch>/rot3/eval_real_steer
echo "eval rc=$?"
date
