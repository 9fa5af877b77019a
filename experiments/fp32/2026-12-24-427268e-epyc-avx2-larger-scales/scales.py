"""Scratch (issue 34): larger test-time pyramid scales on the tuning draw. One CapsMethod at the union of scales;
each variant is a view that fuses a subset of its per-scale descriptors (as CAPSNet.fuse_scales does), so every
variant scores the same keypoints and each image goes through the network once per scale."""
import glob, json, sys, time
import numpy as np
from capslight.benchmarks.shard_pairs import evaluate_shards
from capslight.features.caps import CAPS
from capslight.features.caps_method import CapsMethod
from capslight.features.classical import SiftMethod
from capslight.features.methods import FeatureMethod

ckpt, root, out = sys.argv[1], sys.argv[2], sys.argv[3]
union = [float(s) for s in sys.argv[4].split(",")]
subsets = [[float(s) for s in v.split("+")] for v in sys.argv[5].split(",")]
caps = CAPS.from_checkpoint(ckpt, device="cpu", scales=union)
parent = CapsMethod(caps=caps)
cdim = caps.net.net.coarse_dim
w = caps.descriptor_coarse_weight

def unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)

class Subset(type(parent.one_pass())):
    def __init__(self, parent, scales):
        FeatureMethod.__init__(self, parent.cfg)
        self.parent, self.scales = parent, scales
        self.name = "caps[" + "+".join(f"{s:g}" for s in scales) + "]"
    def _fuse(self, by):
        c = unit(sum(unit(by[s][:, :cdim]) for s in self.scales))
        f = unit(sum(unit(by[s][:, cdim:]) for s in self.scales))
        return (np.concatenate([w * c, f], 1) / np.sqrt(w * w + 1)).astype(np.float32)
    def describe(self, image, keypoints):
        return self._fuse(self.parent.describe_scales(image, keypoints))
    def _describe(self, image, xy):
        return self._fuse(self.parent._describe_scales(image, xy, resize=False)[1])
    def _config(self):
        return {**self.parent._config(), "scales": self.scales}

methods = {Subset(parent, s).name: Subset(parent, s) for s in subsets}
methods["sift"] = SiftMethod()
t0 = time.time()
res = evaluate_shards(sorted(glob.glob(f"{root}/*.h5")), methods, num_keypoints=1024,
                      thresholds=[1.0, 3.0, 5.0], progress=False, max_pairs=int(sys.argv[6]) if len(sys.argv) > 6 else None)
print(f"{time.time()-t0:.0f}s")
for m, r in res["methods"].items():
    p = res.get("paired", {}).get(m, {})
    d = p.get("auc@10", {})
    dm = p.get("mma@3", {})
    f = lambda x: "nan" if x is None else f"{100*x:+.1f}"
    print(f"{m:20s} MMA@1/3/5 {'/'.join(f'{100*v:.1f}' for v in r['mma'])} AUC@10 {100*r['pose']['auc@10']:.1f} "
          f"dAUC {f(d.get('diff'))} [{f(d.get('low'))},{f(d.get('high'))}] dMMA3 {f(dm.get('diff'))} n {r['num_matches']:.0f}")
json.dump(res, open(out, "w"), default=float)
