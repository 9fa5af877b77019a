#!/bin/bash
# usage: short1449.sh -- make train's recipe in fp32 on this CPU, cut to the AVX2 lr-2e-4 run's 1449 steps with its
# switch to 192x256 at step 1062 (no time budget), in the fp32 fresh clone; then CAPS on the 1000-pair draw
cd <clone>
export WANDB_MODE=offline
s=$(date +%s)
.venv/bin/capslight-train experiment=cpu_default data.root=data/synth trainer.precision=32-true trainer.max_time=null \
  trainer.max_steps=1449 curriculum.image_size_switch_step=1062 hydra.run.dir=<scratch>/short1449_run > <scratch>/short1449.log 2>&1
echo "train rc=$? $(( $(date +%s) - s ))" > <scratch>/short1449_times
t=$(date +%s)
.venv/bin/capslight-eval benchmark=shards benchmark.root=<scratch>/test1000/test 'methods=[caps]' \
  progress=false cache.enabled=false ckpt=<scratch>/short1449_run/checkpoints/last.ckpt \
  output_dir=<scratch>/e1000/short1449 > <scratch>/e1000_short1449.log 2>&1
echo "score rc=$? $(( $(date +%s) - t ))" >> <scratch>/short1449_times
