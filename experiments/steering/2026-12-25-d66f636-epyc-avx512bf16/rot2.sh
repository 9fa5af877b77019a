#!/bin/bash
# Second-clone run at d66f636: experiment=real + rolled/zoomed renders, 12000 steps, then scored with STEER=1.
set -x
cd <clone-r2>
export OMP_NUM_THREADS=1 WANDB_MODE=offline
date
make setup data || exit 1
date
make real-data || exit 1
date
.venv/bin/capslight-data synth out=data/synth_rotzoom inplane_deg=45 scale_range=0.63,1.6 splits=train || exit 1
date
.venv/bin/capslight-train experiment=real data.root=data/real 'data.extra_train_shards=[data/synth/train/*.h5,data/synth_rotzoom/train/*.h5]' trainer.max_steps=12000 hydra.run.dir=<scratch>/rot2/run
echo "train rc=$?"
date
