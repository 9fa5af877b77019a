"""Scratch: weight-space blend (WiSE-FT) of a fine-tuned capslight checkpoint with the shipped weights it started from.
usage: python wise.py CKPT ALPHA OUT   (alpha = weight of the fine-tuned net; 0 = shipped, 1 = CKPT)"""
import sys, torch
from capslight.pretrained import load_checkpoint_net, load_pretrained, export_weights, FORMAT, VERSION, state_digest
ckpt, alpha, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
ft, cfg = load_checkpoint_net(ckpt)
base, bcfg, _ = load_pretrained()
fs, bs = ft.state_dict(), base.state_dict()
assert fs.keys() == bs.keys()
state = {}
for k in fs:
    v = (alpha * fs[k].float() + (1 - alpha) * bs[k].float()) if fs[k].is_floating_point() else fs[k]
    state[k] = v.to(torch.float16) if v.is_floating_point() else v.clone()
doc = {"format": FORMAT, "version": VERSION, "model": cfg, "state_dict": state, "sha256": state_digest(state),
       "provenance": {"wise_alpha": alpha, "finetuned": ckpt, "base": "shipped caps.pt"}}
torch.save(doc, out)
print("wrote", out)
