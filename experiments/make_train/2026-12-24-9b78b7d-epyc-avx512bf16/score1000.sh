#!/bin/bash
# usage: score1000.sh -- builds the 1000-pair draw, then scores the bf16 (caps, sift) and fp32 (caps) fresh-clone checkpoints
cd <repo>
export WANDB_MODE=offline
s=$(date +%s)
.venv/bin/capslight-data synth out=<scratch>/test1000 seed=1 test_pairs=1000 'splits=[test]' > <scratch>/draw.log 2>&1
echo "draw $(( $(date +%s) - s ))" > <scratch>/score1000_times
for spec in "bf16 [caps,sift]" "fp32 [caps]"; do
  set -- $spec; n=$1; m=$2
  ck=$(ls -d <clone>_$n/outputs/train/cpu_default/*/)checkpoints/last.ckpt
  t=$(date +%s)
  .venv/bin/capslight-eval benchmark=shards benchmark.root=<scratch>/test1000/test "methods=$m" \
    progress=false cache.enabled=false ckpt=$ck output_dir=<scratch>/e1000/$n > <scratch>/e1000_$n.log 2>&1
  echo "$n rc=$? $(( $(date +%s) - t ))" >> <scratch>/score1000_times
done
