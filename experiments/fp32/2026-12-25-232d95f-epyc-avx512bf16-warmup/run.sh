#!/bin/bash
# usage: run.sh NAME OVERRIDES... -- make train's recipe in fp32 cut to the AVX2 lr-2e-4 run's 1449 steps (switch to
# 192x256 at step 1062, no time budget), one thread, in the lever clone; then CAPS on the 1000-pair and 300-pair draws
name=$1; shift
cd <clone>
export WANDB_MODE=offline OMP_NUM_THREADS=1
d=<scratch>/wu/$name; mkdir -p $d
git rev-parse --short HEAD > $d/commit
s=$(date +%s)
.venv/bin/capslight-train experiment=cpu_default data.root=data/synth trainer.precision=32-true trainer.max_time=null \
  trainer.max_steps=1449 curriculum.image_size_switch_step=1062 "$@" hydra.run.dir=$d/run > $d/train.log 2>&1
echo "train rc=$? $(( $(date +%s) - s ))" > $d/times
for draw in test1000 tune300; do
  t=$(date +%s)
  .venv/bin/capslight-eval benchmark=shards benchmark.root=<scratch>/$draw/test 'methods=[caps]' \
    progress=false cache.enabled=false ckpt=$d/run/checkpoints/last.ckpt output_dir=$d/$draw > $d/$draw.log 2>&1
  echo "$draw rc=$? $(( $(date +%s) - t ))" >> $d/times
done
touch $d/done
