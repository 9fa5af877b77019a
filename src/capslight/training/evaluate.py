"""The evaluation that ends ``make train``: trained CAPS descriptors against SIFT descriptors at the same SIFT
keypoints on the test split of the training data (MMA from depth + pose ground truth, relative pose accuracy)."""

from __future__ import annotations

import glob
import json
import logging
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from capslight.benchmarks.shard_pairs import evaluate_shards, format_markdown
from capslight.features.caps import CAPS, read_checkpoint
from capslight.features.caps_method import CapsMethod
from capslight.features.classical import SiftMethod

log = logging.getLogger(__name__)


def _load_best_into(module, ckpt_path: str | None) -> int | None:
    """Put the network of ``ckpt_path`` into ``module`` (nothing without a file); returns its step."""
    if not ckpt_path or not Path(ckpt_path).is_file():
        return None
    ckpt = read_checkpoint(ckpt_path)
    module.load_state_dict(ckpt["state_dict"])
    # the input the checkpoint's network was trained on (curriculum.input_norm_to may have switched it since)
    norm = ckpt["hyper_parameters"]["cfg"]["model"].get("input_norm", "imagenet")
    if norm != module.net.input_norm:
        log.info("evaluating %s with the input it was trained on: input_norm=%s", ckpt_path, norm)
        module.set_input_norm(norm)
    return int(ckpt.get("global_step", 0))


def _caps_methods(caps, per_level: bool) -> dict[str, Any]:
    """``caps`` (coarse ‖ fine under the net's ``descriptor_coarse_weight``, at its ``descriptor_scales``) and, with
    ``per_level``, ``caps[coarse]`` and ``caps[fine]``, and ``caps[w=1]`` (the paper's concatenation) when the weight
    is not 1: views of the one method (its descriptor's slices, rescaled), so each image goes through the network
    once for all rows. With a pyramid, ``caps[1x]``: the same descriptor from the one pass at the given size."""
    method = CapsMethod(caps=caps)
    # with a descriptor pyramid, also the one pass at the given size (the paper's), as the row caps[1x]: a view of
    # the pyramid's own scale 1 (no forward pass), or its own method when the pyramid lacks scale 1
    scales = caps.descriptor_scales
    one_pass = ({} if scales == (1.0,) else
                {"caps[1x]": method.one_pass() if 1.0 in scales else CapsMethod(caps=caps.with_scales([1.0]))})
    if not per_level:  # also single-level nets (no_c2f): only the fine descriptor exists
        return {"caps": method, **one_pass}
    rows = {"caps": method, "caps[coarse]": method.level("coarse"), "caps[fine]": method.level("fine")}
    if caps.descriptor_coarse_weight != 1.0:
        rows["caps[w=1]"] = method.reweighted(1.0)
    return {**rows, **one_pass}


def evaluate_after_training(cfg: DictConfig, module, ckpt_path: str | None, run_dir: Path) -> dict[str, Any]:

    shards = sorted(glob.glob(cfg.data.test_shards))
    if not shards:
        log.warning("no test shards match data.test_shards=%s: skipping the evaluation", cfg.data.test_shards)
        return {}
    step = _load_best_into(module, ckpt_path)
    what = (f"checkpoint {Path(ckpt_path).name} of step {step}" if step is not None
            else f"the final weights of step {int(module.global_step)}")
    net = module.net.eval()
    device = "cuda" if torch.cuda.is_available() and cfg.trainer.accelerator in ("auto", "gpu", "cuda") else "cpu"
    caps = CAPS(net.to(device), device=device)
    e = cfg.evaluation
    methods = {**_caps_methods(caps, e.per_level and net.coarse_to_fine), "sift": SiftMethod()}
    # MMA at 1..10 px for the curves; the table shows evaluation.thresholds.
    res = evaluate_shards(shards, methods, max_pairs=e.max_pairs, num_keypoints=e.num_keypoints,
                          thresholds=sorted(set(range(1, 11)) | {float(t) for t in e.thresholds}))
    shown = {**res, "thresholds": [float(t) for t in e.thresholds],
             "methods": {m: {**r, "mma": [r["mma"][res["thresholds"].index(float(t))] for t in e.thresholds]}
                         for m, r in res["methods"].items()}}
    table = format_markdown(shown)
    header = (f"# {cfg.experiment_name}: CAPS ({cfg.model.backbone.name}, supervision={cfg.supervision.name}, "
              f"ablation={cfg.ablation.name}, {int(module.global_step)} steps; scored: {what}) vs SIFT at the same "
              "SIFT keypoints\n\n"
              f"Test split: {len(shards)} shard(s) matching `{cfg.data.test_shards}`.\n\n")
    (run_dir / "results.md").write_text(header + table + "\n")
    (run_dir / "evaluation.json").write_text(json.dumps(res, indent=2, default=float))
    print("\n" + header + table, flush=True)
    return res
