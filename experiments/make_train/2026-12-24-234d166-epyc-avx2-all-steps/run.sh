#!/bin/bash
# The bf16 stand-in at make train's recipe of 234d166 (lr 2e-4): all 2400 steps (trainer.max_time=null), fp32, in the
# clone <clone>, 2 threads, alone; then CAPS on the 1000 pairs.
cd <clone>
export WANDB_MODE=offline PYTHONPATH=<clone>/src
date +%s > <scratch>/standin_start
<repo>/.venv/bin/capslight-train experiment=cpu_default data.root=<data>/synth trainer.max_time=null \
  hydra.run.dir=<scratch>/standin_run > <scratch>/standin.log 2>&1
date +%s > <scratch>/standin_trained
