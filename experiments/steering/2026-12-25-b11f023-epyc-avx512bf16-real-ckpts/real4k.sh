#!/bin/bash
# Second-clone run at b11f023: make train-real's own recipe (experiment=real defaults, 4000 steps), one thread,
# started when rot2keep's eval ends; then scored by make eval-real STEER=1 at one thread.
set -x
while pgrep -f rot2keep.sh >/dev/null; do sleep 20; done
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
date
git log --oneline | head -1
.venv/bin/capslight-train experiment=real data.root=data/real hydra.run.dir=<scratch>/real4k/run
echo "train rc=$?"
date
make eval-real CKPT=<scratch>/real4k/run/checkpoints/last.ckpt STEER=1 OUT=<scratch>/real4k/eval_real_steer
echo "eval rc=$?"
date
