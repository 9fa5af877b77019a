#!/bin/bash
# With the scene bootstrap and per-pair records (code of <repo> at the time each starts; commit noted):
# the sixth fresh run's checkpoint on the embedded 100-pair test split, then it and the 2400-step stand-in on the
# fresh 1000-pair split (capslight-data synth seed=1 test_pairs=1000 splits=[test]).
while pgrep -f "bash eval1000.sh" > /dev/null; do sleep 10; done
cd <repo>
export WANDB_MODE=offline
R=<clone>/outputs/train/cpu_default/2026-12-24_12-58-17-386491/checkpoints/last.ckpt
S=<scratch>/proxy2400r/checkpoints/last.ckpt
for job in "recipe1664_t100:$R:<scratch-clone>/data/synth/test" "recipe1664:$R:<scratch>/test1000/test" "standin2400:$S:<scratch>/test1000/test"; do
  IFS=: read name ck root <<< "$job"
  git -C <repo> log --oneline -1 > <scratch>/e2/$name.commit
  /usr/bin/time -v .venv/bin/capslight-eval benchmark=shards benchmark.root=$root 'methods=[caps,sift]' ckpt=$ck \
    output_dir=<scratch>/e2/$name progress=false cache.dir=<scratch>/e2/cache > <scratch>/e2/$name.log 2>&1
done
