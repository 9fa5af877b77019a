"""Scratch diagnosis for issue 34: does refining each CAPS match's point in image 1 by the descriptor's own local
correlation (argmax over a sub-pixel grid around the matched keypoint) make the matches exact at 1 px?"""
import glob, json, sys, time
import numpy as np
import torch
from capslight.benchmarks.estimators import estimate_relative_pose
from capslight.benchmarks.metrics import pose_auc, pose_errors, warp_with_depth
from capslight.benchmarks.paired import paired_bootstrap
from capslight.data.shards import ShardReader
from capslight.features.caps import CAPS
from capslight.features.classical import SiftMethod
from capslight.features.nearest_neighbours import mutual_nn_match
from capslight.geometry import relative_pose
from capslight.keypoints import SiftDetector

ckpt, root, out = sys.argv[1], sys.argv[2], sys.argv[3]
max_pairs = int(sys.argv[4]) if len(sys.argv) > 4 else None
caps = CAPS.from_checkpoint(ckpt, device="cpu", scales=[1.0, 2.0], coarse_weight=1.0)
cdim = caps.net.net.coarse_dim
sift = SiftDetector(1024, unique=True)
sm = SiftMethod()
R, STEP = 2.0, 0.25
g = np.arange(-R, R + 1e-6, STEP, dtype=np.float32)
OFFS = np.stack(np.meshgrid(g, g, indexing="xy"), -1).reshape(-1, 2)

def unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)

def compose(bs, w):
    c = unit(sum(unit(bs[s][..., :cdim]) for s in (1.0, 2.0)))
    f = unit(sum(unit(bs[s][..., cdim:]) for s in (1.0, 2.0)))
    return f if w == 0 else np.concatenate([w * c, f], -1) / np.sqrt(w * w + 1)

def mnn(d0, d1):
    return np.asarray(mutual_nn_match(torch.from_numpy(d0), torch.from_numpy(d1)).indices)

rows, scenes = {}, []
def add(name, x0, x1, gt, T, K0, K1, ok):
    err = np.linalg.norm(gt - x1[ok], axis=1) if len(gt) else np.zeros(0)
    est = estimate_relative_pose(x0, x1, K0, K1, threshold_px=1.0)
    eR, et = pose_errors(T, *(est[:2] if est is not None else (None, None)))
    r = rows.setdefault(name, {"mma1": [], "mma3": [], "pose": [], "n": []})
    for t in (1, 3):
        r[f"mma{t}"].append(float((err <= t).mean()) if len(err) else 0.0)
    r["pose"].append(float(max(eR, et)))
    r["n"].append(len(x0))

todo = [(ShardReader(p), i) for p in sorted(glob.glob(f"{root}/*.h5")) for i in range(len(ShardReader(p)))]
todo = todo[:max_pairs] if max_pairs else todo
t0 = time.time()
for n, (r, i) in enumerate(todo):
    p = r.pair(i)
    j0, j1 = p["image0"], p["image1"]
    c0, c1 = r.camera(j0), r.camera(j1)
    im0, im1 = r.image(j0), r.image(j1)
    T = relative_pose(c0["T_w2c"], c1["T_w2c"])
    k0, k1 = sift.detect(im0)[0], sift.detect(im1)[0]
    gt1, valid = warp_with_depth(k0, r.depth(j0), c0["K"], c1["K"], T, im1.shape[:2], r.depth(j1))
    scenes.append(f"{r.path.name}:{p.get('scene', i)}")
    e0 = caps.extract(im0, k0, return_scales=True)["descriptors_by_scale"]
    e1 = caps.extract(im1, k1, return_scales=True)["descriptors_by_scale"]
    D0, D1 = compose(e0, 0.75), compose(e1, 0.75)
    m = mnn(D0, D1)
    ok = valid[m[:, 0]]
    x0, x1 = k0[m[:, 0]], k1[m[:, 1]]
    add("caps mnn", x0, x1, gt1[m[ok, 0]], T, c0["K"], c1["K"], ok)
    cand = (x1[:, None] + OFFS[None]).reshape(-1, 2)
    ec = caps.extract(im1, cand, return_scales=True)["descriptors_by_scale"]
    ec = {s: v.reshape(len(m), len(OFFS), -1) for s, v in ec.items()}
    for w in (0.0, 0.75):
        q = compose({s: v[m[:, 0]] for s, v in e0.items()}, w)
        sim = np.einsum("md,mkd->mk", q, compose(ec, w))
        for tau in (None, 0.02, 0.05):
            if tau is None:
                xr = x1 + OFFS[sim.argmax(1)]
            else:
                pw = np.exp((sim - sim.max(1, keepdims=True)) / tau)
                pw /= pw.sum(1, keepdims=True)
                xr = x1 + pw @ OFFS
            name = f"caps refined w={w:g} {'argmax' if tau is None else f'soft{tau:g}'}"
            add(name, x0, xr, gt1[m[ok, 0]], T, c0["K"], c1["K"], ok)
    S0, S1 = np.asarray(sm.describe(im0, k0), np.float32), np.asarray(sm.describe(im1, k1), np.float32)
    ms = mnn(S0, S1)
    oks = valid[ms[:, 0]]
    add("sift", k0[ms[:, 0]], k1[ms[:, 1]], gt1[ms[oks, 0]], T, c0["K"], c1["K"], oks)
    if n % 25 == 0:
        print(n, f"{time.time()-t0:.0f}s", flush=True)

ref = np.array(rows["sift"]["pose"])
summary = {}
for name, r in rows.items():
    e = np.array(r["pose"])
    d = paired_bootstrap(e, ref, lambda x: pose_auc(x, (10.0,))[0], groups=scenes)
    s = {"mma1": 100 * np.mean(r["mma1"]), "mma3": 100 * np.mean(r["mma3"]), "auc10": 100 * pose_auc(e, (10.0,))[0],
         "auc5": 100 * pose_auc(e, (5.0,))[0], "d_auc10": [100 * d[k] for k in ("diff", "low", "high")]}
    summary[name] = s
    print(f"{name:34s} MMA@1/3 {s['mma1']:.1f}/{s['mma3']:.1f} AUC@5/10 {s['auc5']:.1f}/{s['auc10']:.1f} "
          f"dAUC10 {s['d_auc10'][0]:+.1f} [{s['d_auc10'][1]:+.1f},{s['d_auc10'][2]:+.1f}]", flush=True)
json.dump({"ckpt": ckpt, "root": root, "pairs": len(scenes), "summary": summary, "rows": rows, "scenes": scenes},
          open(out, "w"))
