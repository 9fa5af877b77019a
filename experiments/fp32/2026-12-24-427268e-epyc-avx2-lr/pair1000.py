"""CAPS-only 1000-pair results against SIFT's and the recipe checkpoint's (step 1664) per-pair results of
e2/recipe1664 (the same pairs, the same keypoints): MMA@1/3/5 and pose AUC@10 differences, scenes drawn together."""
import json, sys
import numpy as np
from capslight.benchmarks.paired import paired_differences
base = json.load(open("<scratch>/e2/recipe1664/results.json"))["results"]["per_pair"]
def load(p):
    r = json.load(open(p)); return r["results"]["per_pair"] if "results" in r else r["per_pair"]
def entry(pp, m):
    e = np.array([np.inf if v is None else v for v in pp["methods"][m]["pose_error_deg"]], float)
    return {"mma": np.array(pp["methods"][m]["mma"], float), "pose_error": e}
out = {}
for name, path in (a.split("=", 1) for a in sys.argv[1:]):
    pp = load(path)
    assert pp["pair"] == base["pair"], "not the same pairs"
    per = {"sift": entry(base, "sift"), "recipe1664": entry(base, "caps"), name: entry(pp, "caps")}
    thr = [1.0, 3.0, 5.0] if len(per[name]["mma"][0]) == 3 else list(range(1, 11))
    for ref in ("sift", "recipe1664"):
        d = paired_differences({k: v for k, v in per.items() if k in (name, ref)}, ref, mma_thresholds=thr,
                               auc_thresholds=(10.0,), groups=base["scene"])[name]
        out[f"{name} vs {ref}"] = d
        f = lambda k: f"{100*d[k]['diff']:+.1f} [{100*d[k]['low']:+.1f}, {100*d[k]['high']:+.1f}]"
        print(f"{name} vs {ref}: MMA@1 {f('mma@1')} MMA@3 {f('mma@3')} AUC@10 {f('auc@10')}")
    m = per[name]["mma"].mean(0) * 100
    from capslight.benchmarks.metrics import pose_auc
    print(f"  {name}: MMA@1/3 {m[0]:.1f}/{m[thr.index(3.0)]:.1f} AUC@10 {100*pose_auc(per[name]['pose_error'], (10.0,))[0]:.1f}")
json.dump(out, open(sys.argv[1].split("=")[0] + "_paired1000.json", "w"), indent=1, default=float)
