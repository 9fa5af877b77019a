#!/bin/bash
# Second-clone run at b11f023: experiment=real + rolled/zoomed renders, its whole 75-min budget (max_steps out of reach), one thread.
set -x
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
date
git log --oneline | head -1
.venv/bin/capslight-train experiment=real data.root=data/real 'data.extra_train_shards=[data/synth/train/*.h5,data/synth_rotzoom/train/*.h5]' trainer.max_steps=30000 hydra.run.dir=<scratch>/rot3/run
echo "train rc=$?"
date
