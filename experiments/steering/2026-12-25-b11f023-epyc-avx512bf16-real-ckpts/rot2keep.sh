#!/bin/bash
# rot2's last checkpoint (8869 steps, code d66f636) scored by make eval-real STEER=1 (keep_upright), one thread, code b11f023.
set -x
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
date
make eval-real CKPT=<scratch>/rot2/run/checkpoints/last.ckpt STEER=1 OUT=<scratch>/steer/rot2/keep
echo "eval rc=$?"
date
