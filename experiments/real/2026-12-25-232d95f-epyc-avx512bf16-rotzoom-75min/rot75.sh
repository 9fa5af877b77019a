#!/bin/bash
# usage: rot75.sh -- experiment=real (the shipped weights, the six train_photos collections with et held out, the
# embedded pairs) pooled with the rolled-and-zoomed renders of the embedded training scenes, for the full 75 minutes
# (max_steps 12000), bf16 on this CPU, in the lever clone; then make eval-real with the pyramid
cd <clone>
export WANDB_MODE=offline
d=<scratch>/rot75; mkdir -p $d; git rev-parse --short HEAD > $d/commit
s=$(date +%s)
make real-data > $d/real_data.log 2>&1
echo "real-data rc=$? $(( $(date +%s) - s ))" > $d/times
t=$(date +%s)
[ -f data/synth_rotzoom/.complete ] || { .venv/bin/capslight-data synth out=data/synth_rotzoom inplane_deg=45 scale_range=0.63,1.6 splits=train > $d/rotzoom.log 2>&1 && touch data/synth_rotzoom/.complete; }
echo "rotzoom rc=$? $(( $(date +%s) - t ))" >> $d/times
t=$(date +%s)
.venv/bin/capslight-train experiment=real data.root=data/real 'data.extra_train_shards=[data/synth/train/*.h5,data/synth_rotzoom/train/*.h5]' \
  trainer.max_steps=12000 hydra.run.dir=$d/run > $d/train.log 2>&1
echo "train rc=$? $(( $(date +%s) - t ))" >> $d/times
t=$(date +%s)
make eval-real CKPT=$d/run/checkpoints/last.ckpt ARGS="method.scales=[1,2]" > $d/eval_real.log 2>&1
echo "eval-real rc=$? $(( $(date +%s) - t ))" >> $d/times
touch $d/done
