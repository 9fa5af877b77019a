"""CAPS-only 1000-pair results against SIFT's per-pair results from the bf16 checkpoint's run on this machine
(the same pairs, the same keypoints): MMA@1/3/5 and pose AUC@10 differences, the 100 scenes drawn together.
usage: pair_here.py SIFT_RESULTS NAME=RESULTS ..."""
import json, sys
import numpy as np
from capslight.benchmarks.paired import paired_differences
from capslight.benchmarks.metrics import pose_auc
def load(p):
    r = json.load(open(p)); return r["results"]["per_pair"] if "results" in r else r["per_pair"]
def entry(pp, m):
    e = np.array([np.inf if v is None else v for v in pp["methods"][m]["pose_error_deg"]], float)
    return {"mma": np.array(pp["methods"][m]["mma"], float), "pose_error": e}
base = load(sys.argv[1])
out = {}
for name, path in (a.split("=", 1) for a in sys.argv[2:]):
    pp = load(path)
    assert pp["pair"] == base["pair"], "not the same pairs"
    per = {"sift": entry(base, "sift"), name: entry(pp, "caps")}
    d = paired_differences(per, "sift", mma_thresholds=[1.0, 3.0, 5.0], auc_thresholds=(10.0,),
                           groups=base["scene"])[name]
    out[f"{name} vs sift"] = d
    f = lambda k: f"{100*d[k]['diff']:+.1f} [{100*d[k]['low']:+.1f}, {100*d[k]['high']:+.1f}]"
    m = per[name]["mma"].mean(0) * 100
    print(f"{name}: MMA@1/3 {m[0]:.1f}/{m[1]:.1f} AUC@10 {100*pose_auc(per[name]['pose_error'], (10.0,))[0]:.1f}; "
          f"vs sift: MMA@1 {f('mma@1')} MMA@3 {f('mma@3')} AUC@10 {f('auc@10')}")
json.dump(out, sys.stdout if False else open("paired1000.json", "w"), indent=1, default=float)
