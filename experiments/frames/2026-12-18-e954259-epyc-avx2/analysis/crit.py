# per-pair candidate statistics of the frame search, to compare selection rules offline
import sys, glob, hashlib, json, numpy as np, torch
from capslight.features.matching import mutual_nn_match
from capslight.benchmarks.datasets import list_sequences, load_sequence
from capslight.benchmarks.metrics import warp_points as hwarp
torch.set_num_threads(1)
mode = sys.argv[1]; out = sys.argv[2]
def cands(f0, fr0, f1, fr1):
    c = [(0, 0)] + [(0, f) for f in range(1, fr1.shape[1])] + [(f, 0) for f in range(1, fr0.shape[1])]
    rows = []
    for a, b in c:
        d0 = f0 if a == 0 else fr0[:, a].astype(np.float32)
        d1 = f1 if b == 0 else fr1[:, b].astype(np.float32)
        m = mutual_nn_match(d0, d1)
        rows.append((m.indices, m.distances, m.ratios))
    return rows
res = []
if mode == "hp":
    d = sys.argv[3]
    def load(key):
        z = np.load(f"{d}/features/{hashlib.sha1(key.encode()).hexdigest()}.npz")
        return {n: z[n] for n in z["__names__"]}
    for sd in list_sequences("../shared/data/homography"):
        seq = load_sequence(sd)
        F = [load(f"{seq.name}/{i+1}") for i in range(6)]
        for k in range(2, 7):
            a, b = F[0], F[k-1]
            rows = cands(a["descriptors"], a["frame_descriptors"], b["descriptors"], b["frame_descriptors"])
            p = hwarp(a["keypoints"], seq.homographies[k])
            st = []
            for idx, dist, rat in rows:
                err = np.linalg.norm(p[idx[:, 0]] - b["keypoints"][idx[:, 1]], axis=1)
                st.append([len(idx), float((rat < 0.9).sum()), float((rat < 0.8).sum()), float((1 - dist**2 / 2).sum()), float((err <= 3).mean()) if len(idx) else 0.0])
            res.append({"pair": f"{seq.name}/{k}", "stats": st})
else:
    from capslight.features.caps import CAPS
    from capslight.features.caps_method import CapsMethod
    from capslight.benchmarks.shards import ShardReader, warp_with_depth, relative_pose, SiftDetector
    caps = CAPS.from_checkpoint(sys.argv[3], device="cpu")
    m = CapsMethod(caps=caps, coarse_weight=0.75, frame_rotations_deg=[0,45,-45,90,-90], frame_scales=[1,1.41,2,0.71,0.5])
    sift = SiftDetector(1024, unique=True)
    todo = []
    for sp in sorted(glob.glob(sys.argv[5] if len(sys.argv) > 5 else "data/synth/test/*.h5")):
        r = ShardReader(sp); todo += [(r, i) for i in range(len(r))]
    for r, i in todo[: int(sys.argv[4])]:
        p = r.pair(i); j0, j1 = p["image0"], p["image1"]
        depth0 = r.depth(j0)
        if depth0 is None: continue
        im0, im1 = r.image(j0), r.image(j1); c0, c1 = r.camera(j0), r.camera(j1)
        T = relative_pose(c0["T_w2c"], c1["T_w2c"])
        k0, k1 = sift.detect(im0)[0], sift.detect(im1)[0]
        gt1, valid = warp_with_depth(k0, depth0, c0["K"], c1["K"], T, im1.shape[:2], r.depth(j1))
        d0, d1 = m.describe(im0, k0), m.describe(im1, k1)
        fr0, fr1 = m.describe_frames(im0, k0, d0), m.describe_frames(im1, k1, d1)
        st = []
        for idx, dist, rat in cands(d0, fr0, d1, fr1):
            ok = valid[idx[:, 0]]
            err = np.linalg.norm(gt1[idx[ok, 0]] - k1[idx[ok, 1]], axis=1)
            st.append([len(idx), float((rat < 0.9).sum()), float((rat < 0.8).sum()), float((1 - dist**2 / 2).sum()), float((err <= 3).mean()) if len(err) else 0.0])
        res.append({"pair": i, "stats": st})
        print(i, flush=True)
json.dump(res, open(out, "w"))
