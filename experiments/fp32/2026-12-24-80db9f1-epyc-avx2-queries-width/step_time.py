"""Scratch: seconds per training step (forward + loss + backward + Adam) of make train's recipe and variants,
the real CAPSModule on real batches of the embedded data; median of N timed steps after W warm-up steps.
usage (from the clone's root): OMP_NUM_THREADS=2 python <this folder>/step_time.py OUT.json"""
import json, os, statistics, sys, time
import torch
from hydra import compose, initialize_config_dir
from capslight.config import register_configs, validate
from capslight.data.datamodule import PosePairDataModule
from capslight.training.module import CAPSModule

register_configs()
CONF = os.path.abspath("conf")  # run from the clone's root, after make data
S = "data.image_size=[144,192]"
Q = "data.num_queries=250"
D = ["model.backbone.coarse_dim=64", "model.backbone.fine_dim=64"]
VARIANTS = {
    "recipe 192x256": [],
    "recipe 144x192": [S],
    "q250 192x256": [Q],
    "q250 144x192": [Q, S],
    "d64 192x256": D,
    "d64 144x192": [*D, S],
    "q250+d64 192x256": [Q, *D],
    "q250+d64 144x192": [Q, *D, S],
    "recipe 192x256 again": [],
}
W, N = 5, 25
out = {"threads": torch.get_num_threads(), "rows": {}}
for name, over in VARIANTS.items():
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose(config_name="train", overrides=["experiment=cpu_default", "data.root=data/synth",
                      "paths.output_dir=unused", "logger=csv", "curriculum.image_size_start=null", *over])
    validate(cfg)
    torch.manual_seed(0)
    m = CAPSModule(cfg)
    dm = PosePairDataModule(cfg.data, seed=0)
    dm.setup("fit")
    it = iter(dm.train_dataloader())
    batches = [next(it) for _ in range(W + N)]
    opt = torch.optim.Adam(m.net.parameters(), lr=1e-4)
    times = []
    for k, b in enumerate(batches):
        t = time.perf_counter()
        out_ = m.net(b["image0"], b["image1"], b["query0"])
        loss = m.loss_fn(out_, b)["total"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if k >= W:
            times.append(time.perf_counter() - t)
    out["rows"][name] = {"median_s": statistics.median(times), "min_s": min(times), "overrides": over}
    print(f"{name:48s} {statistics.median(times):.3f} s (min {min(times):.3f})", flush=True)
json.dump(out, open(sys.argv[1], "w"), indent=1)
