"""Paired differences on the same draw: each NAME=RESULTS's caps row against REF's method (sift, or caps of another
checkpoint), the scenes drawn together. usage: pair.py REF_RESULTS REF_METHOD OUT.json NAME=RESULTS ..."""
import json, sys
import numpy as np
from capslight.benchmarks.paired import paired_differences
from capslight.benchmarks.metrics import pose_auc
def load(p):
    r = json.load(open(p)); return r["results"]["per_pair"] if "results" in r else r["per_pair"]
def entry(pp, m):
    e = np.array([np.inf if v is None else v for v in pp["methods"][m]["pose_error_deg"]], float)
    return {"mma": np.array(pp["methods"][m]["mma"], float), "pose_error": e}
base = load(sys.argv[1]); ref = sys.argv[2]; out_path = sys.argv[3]
out = {}
for name, path in (a.split("=", 1) for a in sys.argv[4:]):
    pp = load(path)
    assert pp["pair"] == base["pair"], "not the same pairs"
    per = {"ref": entry(base, ref), name: entry(pp, "caps")}
    d = paired_differences(per, "ref", mma_thresholds=[1.0, 3.0, 5.0], auc_thresholds=(10.0,), groups=base["scene"])[name]
    out[f"{name} vs {ref}"] = d
    f = lambda k: f"{100*d[k]['diff']:+.1f} [{100*d[k]['low']:+.1f}, {100*d[k]['high']:+.1f}]"
    m = per[name]["mma"].mean(0) * 100
    print(f"{name}: MMA@1/3 {m[0]:.1f}/{m[1]:.1f} AUC@10 {100*pose_auc(per[name]['pose_error'], (10.0,))[0]:.1f}; "
          f"vs {ref}: MMA@1 {f('mma@1')} MMA@3 {f('mma@3')} AUC@10 {f('auc@10')}")
json.dump(out, open(out_path, "w"), indent=1, default=float)
