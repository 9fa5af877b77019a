"""Eager vs torch.compile training step (fp32, CPU) at make train's shapes; compile time measured apart."""
import json, statistics, sys, time
import torch
from capslight.perf.steps import synthetic_batch, build_loss_fn
from capslight.config import ModelConfig
from capslight.models.caps_net import CAPSNet

mode = sys.argv[1]; steps = int(sys.argv[2]); threads = int(sys.argv[3])
torch.set_num_threads(threads)
m = ModelConfig(); m.backbone.name = "resnet18"; m.coarse_stride = 8; m.input_norm = "instance"
m.matching.temperature = 0.05; m.channels_last = True
import os
if os.environ.get("L3"): m.backbone.layer3_blocks = int(os.environ["L3"])
if os.environ.get("HW"): HW = tuple(int(v) for v in os.environ["HW"].split("x"))
else: HW = (192, 256)
torch.manual_seed(0)
net = CAPSNet.from_config(m)
loss_fn = build_loss_fn()
opt = torch.optim.Adam(net.parameters(), lr=1e-4)
b = synthetic_batch(2, HW, 500)
if mode == "backbone":
    net.net = torch.compile(net.net)
elif mode == "full":
    net = torch.compile(net)
times = []
for i in range(steps):
    t = time.perf_counter()
    out = net(b["image0"], b["image1"], b["query0"])
    lo = loss_fn(out, b); loss = lo["total"] if isinstance(lo, dict) else lo
    opt.zero_grad(); loss.backward(); opt.step()
    times.append(time.perf_counter() - t)
print(json.dumps({"mode": mode, "threads": threads, "first_s": times[0], "second_s": times[1],
                  "median_s": statistics.median(times[3:]), "times": [round(x, 3) for x in times]}))
