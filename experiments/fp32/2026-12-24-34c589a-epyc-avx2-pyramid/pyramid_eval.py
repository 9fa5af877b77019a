"""Scratch: the descriptor pyramid as capslight implements it (CAPS.with_scales([s]) per scale, CAPSNet.fuse_scales),
each scale computed once per image, combos as rows; synth split.  usage: DATA=data/synth OMP_NUM_THREADS=1 python pyramid_eval.py SPLIT OUT.json CKPT..."""
import json, os, sys, glob, time
import numpy as np, torch
from capslight.benchmarks.shard_pairs import evaluate_shards
from capslight.features.caps import CAPS
from capslight.features.methods import build_method
split, out, ckpts = sys.argv[1], sys.argv[2], sys.argv[3:]
SCALES = (1.0, 1.25, 1.5, 2.0)
COMBOS = {"1": [1.0], "1.5": [1.5], "2": [2.0], "1+1.5": [1.0, 1.5], "1+2": [1.0, 2.0], "1+1.5+2": [1.0, 1.5, 2.0],
          "1+1.25+1.5+2": [1.0, 1.25, 1.5, 2.0]}
class Pyramid:
    def __init__(self, caps):
        self.caps, self.one = caps, {s: caps.with_scales([s]) for s in SCALES}
        self.memo = []
    def scales(self, im, k):
        for a, b, d in self.memo:
            if a is im and b is k:
                return d
        d = {s: torch.from_numpy(c.extract(im, keypoints=np.asarray(k, np.float32))["descriptors"]) for s, c in self.one.items()}
        self.memo = (self.memo + [(im, k, d)])[-2:]
        return d
class Row:
    def __init__(self, pyr, sizes): self.pyr, self.sizes = pyr, sizes
    def describe(self, im, k):
        ds = self.pyr.scales(im, k)
        return self.pyr.caps.net.fuse_scales([ds[s] for s in self.sizes]).numpy()
paths = sorted(glob.glob(f"{os.environ.get('DATA', 'data/synth')}/{split}/*.h5"))
allres = {}
for ckpt in ckpts:
    pyr = Pyramid(CAPS.from_checkpoint(ckpt))
    t = time.time()
    rows = {n: Row(pyr, s) for n, s in COMBOS.items()}
    if ckpt == ckpts[0]:
        rows["sift"] = build_method("sift")
    res = evaluate_shards(paths, rows, progress=False)
    print(ckpt, split, res["num_pairs"], f"pairs {time.time()-t:.0f} s", flush=True)
    for k, v in res["methods"].items():
        print(f"  {k:14s} mma@1/3/5", [round(100*x, 1) for x in v["mma"]], "auc@5/10/20",
              [round(100*v["pose"][f"auc@{t}"], 1) for t in (5, 10, 20)], "matches", round(v["num_matches"], 1), flush=True)
    allres[ckpt] = res
    json.dump(allres, open(out, "w"), indent=1)
