#!/bin/bash
# usage: lever_run.sh NAME OVERRIDE... -- make train's recipe (its budget, 2 threads, alone) with the overrides, from the
# clone <clone> (427268e), then CAPS on the 1000 pairs (paired against SIFT's per_pair from e2/recipe1664 later).
n=$1; shift
cd <clone>
export WANDB_MODE=offline PYTHONPATH=<clone>/src
date +%s > <scratch>/${n}_start
<repo>/.venv/bin/capslight-train experiment=cpu_default data.root=<data>/synth "$@" \
  hydra.run.dir=<scratch>/${n}_run > <scratch>/${n}.log 2>&1
date +%s > <scratch>/${n}_trained
<repo>/.venv/bin/capslight-eval benchmark=shards benchmark.root=<scratch>/test1000/test 'methods=[caps]' \
  progress=false cache.enabled=false ckpt=<scratch>/${n}_run/checkpoints/last.ckpt \
  output_dir=<scratch>/e1000c/$n > <scratch>/e1000c_$n.log 2>&1
date +%s > <scratch>/${n}_end
