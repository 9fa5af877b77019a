"""Pose AUC@10 of one checkpoint's matches under RANSAC seeds 0..S-1 (scratch measurement)."""
import json, sys, glob
import numpy as np
import capslight.benchmarks.shard_pairs as sp
from capslight.benchmarks.estimators import estimate_relative_pose
from capslight.benchmarks.metrics import pose_auc
from capslight.features.caps import CAPS
from capslight.features.caps_method import CapsMethod
from capslight.features.classical import SiftMethod
from capslight.benchmarks.metrics import pose_errors

ckpt, out, S = sys.argv[1], sys.argv[2], int(sys.argv[3])
calls = []
def rec(xy0, xy1, K0, K1, threshold_px=1.0, **kw):
    calls.append((xy0.copy(), xy1.copy(), K0, K1))
    return estimate_relative_pose(xy0, xy1, K0, K1, threshold_px=threshold_px, **kw)
sp.estimate_relative_pose = rec
caps = CAPS.from_checkpoint(ckpt, device="cpu")
methods = {"caps": CapsMethod(caps=caps), "sift": SiftMethod()}
res = sp.evaluate_shards(sorted(glob.glob("data/synth/test/*.h5")), methods, num_keypoints=1024, progress=False, pose_workers=1,
                         thresholds=[3.0])
print({m: (round(100*r["mma"][0], 1), round(100*r["pose"]["auc@10"], 1)) for m, r in res["methods"].items()})
names = ["caps", "sift"] * (len(calls) // 2)
# the truth: re-derive T per pair from the recorded order (pairs in order, caps then sift)
Ts = []
for r, i in [(sp.ShardReader(p), i) for p in sorted(glob.glob("data/synth/test/*.h5")) for i in range(len(sp.ShardReader(p)))]:
    pr = r.pair(i); Ts.append(sp.relative_pose(r.camera(pr["image0"])["T_w2c"], r.camera(pr["image1"])["T_w2c"]))
err = {m: np.zeros((S, len(Ts))) for m in ("caps", "sift")}
for s in range(S):
    for k, (xy0, xy1, K0, K1) in enumerate(calls):
        m, p = names[k], k // 2
        est = estimate_relative_pose(xy0, xy1, K0, K1, threshold_px=1.0, seed=s)
        eR, et = pose_errors(Ts[p], *(est[:2] if est is not None else (None, None)))
        err[m][s, p] = max(eR, et)
auc = {m: [100 * pose_auc(err[m][s], (10.0,))[0] for s in range(S)] for m in err}
d = np.array(auc["caps"]) - np.array(auc["sift"])
print("auc@10 per seed", {m: [round(a, 1) for a in v] for m, v in auc.items()})
print({m: (round(float(np.mean(v)), 2), round(float(np.std(v)), 2)) for m, v in auc.items()}, "diff", round(float(d.mean()), 2), round(float(d.std()), 2), "caps>=sift", int((d >= 0).sum()), "/", S)
json.dump({"ckpt": ckpt, "first": {m: r["pose"]["auc@10"] for m, r in res["methods"].items()}, "auc": auc,
           "err": {m: v.tolist() for m, v in err.items()}}, open(out, "w"))
