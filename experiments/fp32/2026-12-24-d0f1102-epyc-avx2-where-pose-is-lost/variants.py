"""Scratch diagnosis for issue 34: where CAPS loses pose at 1 px, and which test-time descriptor variant
(pyramid scales, coarse weight, ratio test) changes it. One extraction per image at the union of scales; every
variant is composed from the per-scale unit levels, so all variants score the same keypoints."""
import glob, json, sys, time
import numpy as np
import torch
from capslight.benchmarks.estimators import estimate_relative_pose
from capslight.benchmarks.metrics import pose_auc, pose_errors, warp_with_depth
from capslight.benchmarks.paired import paired_bootstrap
from capslight.data.shards import ShardReader
from capslight.features.caps import CAPS
from capslight.features.nearest_neighbours import mutual_nn_match
from capslight.geometry import relative_pose
from capslight.keypoints import SiftDetector
import cv2

ckpt, root, out = sys.argv[1], sys.argv[2], sys.argv[3]
union = [float(s) for s in sys.argv[4].split(",")] if len(sys.argv) > 4 else [1.0, 2.0]
max_pairs = int(sys.argv[5]) if len(sys.argv) > 5 else None
caps = CAPS.from_checkpoint(ckpt, device="cpu", scales=union, coarse_weight=1.0)
cdim = caps.net.net.coarse_dim
sift = SiftDetector(1024, unique=True)
sift_desc = cv2.SIFT_create()

def unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)

def compose(by_scale, scales, w):
    c = unit(sum(unit(by_scale[s][:, :cdim]) for s in scales))
    f = unit(sum(unit(by_scale[s][:, cdim:]) for s in scales))
    if w == 0:
        return f
    return np.concatenate([w * c, f], 1) / np.sqrt(w * w + 1)

VARIANTS = {}
for sc in ([1.0, 2.0], [2.0], [1.0], [1.0, 2.0, 3.0], [2.0, 3.0], [3.0]):
    if not set(sc) <= set(union):
        continue
    for w in (0.0, 0.5, 0.75, 1.0):
        VARIANTS[f"caps s={'+'.join(f'{s:g}' for s in sc)} w={w:g}"] = (sc, w)

def match(d0, d1, ratio=None):
    m = mutual_nn_match(torch.from_numpy(d0), torch.from_numpy(d1), ratio=ratio) if ratio else \
        mutual_nn_match(torch.from_numpy(d0), torch.from_numpy(d1))
    idx = getattr(m, "indices", m)
    return np.asarray(idx)

rows = {}
def add(name, pair, scene, m, k0, k1, gt1, valid, T, K0, K1):
    ok = valid[m[:, 0]]
    err = np.linalg.norm(gt1[m[ok, 0]] - k1[m[ok, 1]], axis=1)
    # near-miss: matches off by (1, 3] px whose ground truth has some keypoint of image 1 within 1 px
    dmin = np.linalg.norm(gt1[m[ok, 0]][:, None] - k1[None], axis=2).min(1) if ok.any() else np.zeros(0)
    est = estimate_relative_pose(k0[m[:, 0]], k1[m[:, 1]], K0, K1, threshold_px=1.0)
    eR, et = pose_errors(T, *(est[:2] if est is not None else (None, None)))
    r = rows.setdefault(name, {"mma1": [], "mma3": [], "mma5": [], "n": [], "pose": [], "near": [], "off13": [],
                               "exists1": []})
    r["mma1"].append(float((err <= 1).mean()) if len(err) else 0.0)
    r["mma3"].append(float((err <= 3).mean()) if len(err) else 0.0)
    r["mma5"].append(float((err <= 5).mean()) if len(err) else 0.0)
    r["n"].append(len(m))
    r["pose"].append(float(max(eR, et)))
    off = (err > 1) & (err <= 3)
    r["off13"].append(int(off.sum()))
    r["near"].append(int((off & (dmin <= 1)).sum()))
    r["exists1"].append(int((dmin <= 1).sum()))

scenes = []
t0 = time.time()
todo = [(ShardReader(p), i) for p in sorted(glob.glob(f"{root}/*.h5")) for i in range(len(ShardReader(p)))]
if max_pairs:
    todo = todo[:max_pairs]
for n, (r, i) in enumerate(todo):
    p = r.pair(i)
    j0, j1 = p["image0"], p["image1"]
    c0, c1 = r.camera(j0), r.camera(j1)
    d0m, d1m = r.depth(j0), r.depth(j1)
    im0, im1 = r.image(j0), r.image(j1)
    T = relative_pose(c0["T_w2c"], c1["T_w2c"])
    k0, k1 = sift.detect(im0)[0], sift.detect(im1)[0]
    gt1, valid = warp_with_depth(k0, d0m, c0["K"], c1["K"], T, im1.shape[:2], d1m)
    scene = f"{r.path.name}:{p.get('scene', i)}"
    scenes.append(scene)
    e0 = caps.extract(im0, k0, return_scales=True)["descriptors_by_scale"]
    e1 = caps.extract(im1, k1, return_scales=True)["descriptors_by_scale"]
    for name, (sc, w) in VARIANTS.items():
        D0, D1 = compose(e0, sc, w), compose(e1, sc, w)
        add(name, n, scene, match(D0, D1), k0, k1, gt1, valid, T, c0["K"], c1["K"])
        if sc == [1.0, 2.0] and w == 0.75:
            for ratio in (0.9, 0.95):
                add(f"{name} ratio={ratio}", n, scene, match(D0, D1, ratio), k0, k1, gt1, valid, T, c0["K"], c1["K"])
    g0 = cv2.cvtColor(im0, cv2.COLOR_RGB2GRAY); g1 = cv2.cvtColor(im1, cv2.COLOR_RGB2GRAY)
    from capslight.features.classical import SiftMethod
    if n == 0:
        sm = SiftMethod()
    S0, S1 = np.asarray(sm.describe(im0, k0), np.float32), np.asarray(sm.describe(im1, k1), np.float32)
    add("sift", n, scene, match(S0, S1), k0, k1, gt1, valid, T, c0["K"], c1["K"])
    for ratio in (0.9, 0.95):
        add(f"sift ratio={ratio}", n, scene, match(S0, S1, ratio), k0, k1, gt1, valid, T, c0["K"], c1["K"])
    if n % 20 == 0:
        print(n, f"{time.time()-t0:.0f}s", flush=True)

ref = np.array(rows["sift"]["pose"])
summary = {}
for name, r in rows.items():
    e = np.array(r["pose"])
    auc = 100 * pose_auc(e, (10.0,))[0]
    d = paired_bootstrap(e, ref, lambda x: pose_auc(x, (10.0,))[0], groups=scenes)
    dm = paired_bootstrap(np.array(r["mma3"]), np.array(rows["sift"]["mma3"]), np.mean, groups=scenes)
    s = {"mma1": 100 * np.mean(r["mma1"]), "mma3": 100 * np.mean(r["mma3"]), "mma5": 100 * np.mean(r["mma5"]),
         "auc10": auc, "n": np.mean(r["n"]), "d_auc10": [100 * d["diff"], 100 * d["low"], 100 * d["high"]],
         "d_mma3": [100 * dm["diff"], 100 * dm["low"], 100 * dm["high"]],
         "off13_share": sum(r["off13"]) / max(1, sum(r["n"])),
         "near_of_off13": sum(r["near"]) / max(1, sum(r["off13"]))}
    summary[name] = s
    print(f"{name:36s} MMA@1/3/5 {s['mma1']:.1f}/{s['mma3']:.1f}/{s['mma5']:.1f} AUC@10 {auc:.1f} "
          f"dAUC {s['d_auc10'][0]:+.1f} [{s['d_auc10'][1]:+.1f},{s['d_auc10'][2]:+.1f}] dMMA3 {s['d_mma3'][0]:+.1f} "
          f"n {s['n']:.0f} off(1,3] {100*s['off13_share']:.1f}% near {100*s['near_of_off13']:.0f}%", flush=True)
json.dump({"ckpt": ckpt, "root": root, "union": union, "pairs": len(scenes), "summary": summary,
           "rows": rows, "scenes": scenes}, open(out, "w"))
