"""Pose AUC@10 of one checkpoint's matches (CAPS and SIFT) under the RANSAC threshold 1, 2 and 3 px, plus MMA of
the inlier sets (scratch diagnosis: does CAPS lose pose at 1 px because its matches are off by a pixel or two?)."""
import glob, json, sys
import numpy as np
import capslight.benchmarks.shard_pairs as sp
from capslight.benchmarks.estimators import estimate_relative_pose
from capslight.benchmarks.metrics import pose_auc, pose_errors
from capslight.benchmarks.paired import paired_bootstrap
from capslight.features.caps import CAPS
from capslight.features.caps_method import CapsMethod
from capslight.features.classical import SiftMethod

ckpt, root, out = sys.argv[1], sys.argv[2], sys.argv[3]
calls = []
def rec(xy0, xy1, K0, K1, threshold_px=1.0, **kw):
    calls.append((xy0.copy(), xy1.copy(), K0, K1))
    return estimate_relative_pose(xy0, xy1, K0, K1, threshold_px=threshold_px, **kw)
sp.estimate_relative_pose = rec
methods = {"caps": CapsMethod(caps=CAPS.from_checkpoint(ckpt, device="cpu")), "sift": SiftMethod()}
shards = sorted(glob.glob(f"{root}/*.h5"))
res = sp.evaluate_shards(shards, methods, num_keypoints=1024, progress=False, pose_workers=1, thresholds=[1.0, 3.0])
scenes = res["per_pair"]["scene"]
Ts = []
for p in shards:
    r = sp.ShardReader(p)
    for i in range(len(r)):
        pr = r.pair(i)
        Ts.append(sp.relative_pose(r.camera(pr["image0"])["T_w2c"], r.camera(pr["image1"])["T_w2c"]))
assert len(calls) == 2 * len(Ts)
report = {"ckpt": ckpt, "root": root, "first": {m: r["pose"]["auc@10"] for m, r in res["methods"].items()}}
for thr in (1.0, 2.0, 3.0):
    err = {m: np.zeros(len(Ts)) for m in methods}
    for k, (xy0, xy1, K0, K1) in enumerate(calls):
        m, p = ("caps", "sift")[k % 2], k // 2
        est = estimate_relative_pose(xy0, xy1, K0, K1, threshold_px=thr)
        eR, et = pose_errors(Ts[p], *(est[:2] if est is not None else (None, None)))
        err[m][p] = max(eR, et)
    auc = {m: 100 * pose_auc(e, (10.0,))[0] for m, e in err.items()}
    d = paired_bootstrap(err["caps"], err["sift"], lambda e: pose_auc(e, (10.0,))[0], groups=scenes)
    report[f"{thr:g}px"] = {"auc@10": auc, "diff": d}
    print(f"threshold {thr:g} px: CAPS {auc['caps']:.1f}, SIFT {auc['sift']:.1f}, diff {100*d['diff']:+.1f} "
          f"[{100*d['low']:+.1f}, {100*d['high']:+.1f}]", flush=True)
json.dump(report, open(out, "w"), indent=1)
