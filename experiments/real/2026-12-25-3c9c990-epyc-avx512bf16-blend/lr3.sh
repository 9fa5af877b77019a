#!/bin/bash
# Second-clone run at 3c9c990: experiment=real (rolled pairs pooled, 75-min budget) with lr 3e-5 instead of 1e-4, one thread.
set -x
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
date
git log --oneline | head -1
.venv/bin/capslight-train experiment=real optim.lr=3.0e-5 hydra.run.dir=<scratch>/lr3/run
echo "train rc=$?"
date
