"""The evaluation that ends ``make train``: trained CAPS descriptors against SIFT descriptors at the same SIFT
keypoints on the test split of the training data (MMA from depth + pose ground truth, relative pose accuracy)."""

from __future__ import annotations

import glob
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

log = logging.getLogger(__name__)


def _load_best_into(module, ckpt_path: str | None) -> None:
    if not ckpt_path or not Path(ckpt_path).is_file():
        return
    state = torch.load(ckpt_path, map_location="cpu", weights_only=True)["state_dict"]
    module.load_state_dict(state)


def _caps_describers(caps, per_level: bool) -> dict[str, Any]:
    """``caps`` (coarse ‖ fine) and, with ``per_level``, ``caps[coarse]`` and ``caps[fine]``.

    The per-level descriptors are the two halves of the concatenated one (each level is unit-norm in it, scaled
    by 1/sqrt(2); ``CAPSNet.describe``), so each image goes through the network once for all three rows.
    """
    if not per_level:  # also single-level nets (no_c2f): only the fine descriptor exists
        return {"caps": lambda image, kpts: caps.extract(image, keypoints=kpts)["descriptors"]}
    last: dict[str, Any] = {}

    def both(image, kpts) -> np.ndarray:
        # The shards evaluation hands every describer the same image and keypoint arrays; holding references to
        # them keeps their ids from being reused while they key the cache.
        if last.get("inputs") is None or last["inputs"][0] is not image or last["inputs"][1] is not kpts:
            last["inputs"], last["desc"] = (image, kpts), caps.extract(image, keypoints=kpts)["descriptors"]
        return last["desc"]

    cc = caps.net.net.coarse_dim
    return {"caps": both,
            "caps[coarse]": lambda image, kpts: both(image, kpts)[:, :cc] * np.float32(np.sqrt(2)),
            "caps[fine]": lambda image, kpts: both(image, kpts)[:, cc:] * np.float32(np.sqrt(2))}


def evaluate_after_training(cfg: DictConfig, module, ckpt_path: str | None, run_dir: Path) -> dict[str, Any]:
    from capslight.evaluation.api import CAPS
    from capslight.evaluation.shards_eval import evaluate_shards, format_markdown, sift_describer

    shards = sorted(glob.glob(cfg.data.test_shards))
    if not shards:
        log.warning("no test shards match data.test_shards=%s: skipping the evaluation", cfg.data.test_shards)
        return {}
    _load_best_into(module, ckpt_path)
    net = module.net.eval()
    device = "cuda" if torch.cuda.is_available() and cfg.trainer.accelerator in ("auto", "gpu", "cuda") else "cpu"
    caps = CAPS(net.to(device), device=device)
    e = cfg.evaluation
    methods = {**_caps_describers(caps, e.per_level and net.coarse_to_fine), "sift": sift_describer()}
    # MMA at 1..10 px for the curves; the table shows evaluation.thresholds.
    res = evaluate_shards(shards, methods, max_pairs=e.max_pairs, num_keypoints=e.num_keypoints,
                          thresholds=sorted(set(range(1, 11)) | {float(t) for t in e.thresholds}))
    shown = {**res, "thresholds": [float(t) for t in e.thresholds],
             "methods": {m: {**r, "mma": [r["mma"][res["thresholds"].index(float(t))] for t in e.thresholds]}
                         for m, r in res["methods"].items()}}
    table = format_markdown(shown)
    header = (f"# {cfg.experiment_name}: CAPS ({cfg.model.backbone.name}, supervision={cfg.supervision.name}, "
              f"ablation={cfg.ablation.name}, {int(module.global_step)} steps) vs SIFT at the same SIFT keypoints\n\n"
              f"Test split: {len(shards)} shard(s) matching `{cfg.data.test_shards}`.\n\n")
    (run_dir / "results.md").write_text(header + table + "\n")
    (run_dir / "evaluation.json").write_text(json.dumps(res, indent=2, default=float))
    print("\n" + header + table, flush=True)
    return res
