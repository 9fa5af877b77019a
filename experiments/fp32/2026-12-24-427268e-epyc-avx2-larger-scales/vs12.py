"""Each pyramid variant against the recipe's [1, 2] on the same pairs: pose AUC@10 and MMA@3 differences, 95%
cluster-bootstrap intervals (scenes drawn together), per checkpoint."""
import json, sys
import numpy as np
from capslight.benchmarks.metrics import pose_auc
from capslight.benchmarks.paired import paired_bootstrap
out = {}
for path in sys.argv[1:]:
    r = json.load(open(path)); pp = r["per_pair"]; sc = pp["scene"]
    e = lambda m: np.array([np.inf if v is None else v for v in pp["methods"][m]["pose_error_deg"]], float)
    m3 = lambda m: np.array([row[1] for row in pp["methods"][m]["mma"]], float)
    rows = {}
    for m in pp["methods"]:
        if m in ("caps[1+2]", "sift"):
            continue
        d = paired_bootstrap(e(m), e("caps[1+2]"), lambda x: pose_auc(x, (10.0,))[0], groups=sc)
        dm = paired_bootstrap(m3(m), m3("caps[1+2]"), np.mean, groups=sc)
        rows[m] = {"d_auc10": [round(100 * d[k], 1) for k in ("diff", "low", "high")],
                   "d_mma3": [round(100 * dm[k], 1) for k in ("diff", "low", "high")]}
        print(path.split("/")[-1], f"{m:20s} vs [1+2]: AUC@10 {rows[m]['d_auc10']} MMA@3 {rows[m]['d_mma3']}")
    out[path.split("/")[-1]] = rows
json.dump(out, open("vs12.json", "w"), indent=1)
