#!/bin/bash
# usage: tune2_score.sh NAME -- CAPS (the pyramid [1, 2]) and SIFT of NAME's final checkpoint on the 300-pair tuning draw
n=$1
cd <clone>
export WANDB_MODE=offline PYTHONPATH=<clone>/src
<repo>/.venv/bin/capslight-eval benchmark=shards benchmark.root=<scratch>/tune2/test 'methods=[caps,sift]' \
  progress=false cache.enabled=false ckpt=<scratch>/${n}_run/checkpoints/last.ckpt \
  output_dir=<scratch>/tune2_eval/$n > <scratch>/tune2_eval_$n.log 2>&1
