#!/bin/bash
# At 08b45fd (each image described once per scene run), from the clone <clone>, 2 threads, alone:
# 1. the q250 checkpoint on the 1000 pairs again, CAPS only: the same results as at d0f1102 (14 min 16 s), and how long;
# 2. the two checkpoints that chose the recipe's levers (r3 combo_s0/s1, 1760 steps) with the pyramid [1, 2]
#    (their checkpoints carry no descriptor_scales, so the pyramid is asked for), CAPS only.
cd <clone>
export WANDB_MODE=offline PYTHONPATH=<clone>/src
E=<repo>/.venv/bin/capslight-eval
A=(benchmark=shards benchmark.root=<scratch>/test1000/test 'methods=[caps]' progress=false cache.enabled=false)
/usr/bin/time -v $E "${A[@]}" ckpt=<scratch>/lev_q250/checkpoints/last.ckpt output_dir=<scratch>/e1000c/q250 > <scratch>/e1000c_q250.log 2>&1
for s in 0 1; do
  /usr/bin/time -v $E "${A[@]}" ckpt=<scratch>/r3/combo_s$s/checkpoints/last.ckpt 'method.scales=[1,2]' \
    output_dir=<scratch>/e1000c/combo_s$s > <scratch>/e1000c_combo_s$s.log 2>&1
done
echo done > <scratch>/e1000c.done
