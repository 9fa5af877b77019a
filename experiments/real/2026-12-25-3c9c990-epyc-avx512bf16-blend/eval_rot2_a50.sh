#!/bin/bash
# WiSE blend 0.5 of rot2 with the shipped weights (the replicate), make eval-real STEER=1 at one thread, code 3c9c990.
set -x

cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
date
make eval-real CKPT=<scratch>/wise/rot2_a50.pt STEER=1 OUT=<scratch>/wise/rot2_a50_steer
echo "eval rc=$?"
date
