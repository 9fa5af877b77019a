"""The ``extract`` row: one real photograph at ``extract_size`` with ``num_keypoints`` SIFT keypoints: SIFT
detection, the dense forward, descriptors at the keypoints, and ``CAPS.extract`` end to end (images/s)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from capslight.perf.config import BenchConfig
from capslight.perf.measure import autocast, time_interleaved
from capslight.perf.steps import build_net
from capslight.perf.worker import make_spec

__all__ = ["section_extract"]


def _photo(hw: tuple[int, int]):
    """A real photograph (scikit-image's astronaut) resized to ``hw``, uint8 RGB ``(H, W, 3)``."""
    import cv2
    from skimage import data as skdata

    return cv2.resize(skdata.astronaut(), (hw[1], hw[0]), interpolation=cv2.INTER_AREA)


def section_extract(cfg: BenchConfig, log: Callable[[str], None]) -> list[dict[str, Any]]:
    import numpy as np
    import torch

    from capslight.data.transforms import normalize
    from capslight.keypoints import detect_keypoints

    hw = tuple(cfg.extract_size)
    img = _photo(hw)
    net = build_net(make_spec(cfg, backbone=cfg.backbones[0])).eval()
    x = torch.from_numpy(img).permute(2, 0, 1).float().div(255)
    x = normalize(x)[None]
    x = x.to(cfg.device)
    it, wu, dev, prec = cfg.iters, cfg.warmup, cfg.device, cfg.precision
    det = detect_keypoints(img, "sift", cfg.num_keypoints)
    kp = det[0] if isinstance(det, tuple) else det
    kp = np.asarray(kp, np.float32)
    if len(kp) < cfg.num_keypoints:  # a small image has fewer SIFT points: top up with random ones
        rng = np.random.default_rng(cfg.seed)
        extra = rng.uniform(0, 1, (cfg.num_keypoints - len(kp), 2)) * np.array([hw[1] - 1, hw[0] - 1])
        kp = np.concatenate([kp, extra.astype(np.float32)])
    xy = torch.from_numpy(kp[: cfg.num_keypoints])[None].to(dev)

    def sift():
        detect_keypoints(img, "sift", cfg.num_keypoints)

    def fwd():
        with torch.no_grad(), autocast(dev, prec):
            return net.features(x)

    def fwd_describe():
        with torch.no_grad(), autocast(dev, prec):
            return net.describe(net.features(x), xy, hw)

    feats = fwd()

    def describe():
        with torch.no_grad(), autocast(dev, prec):
            return net.describe(feats, xy, hw)

    from capslight.features.caps import CAPS

    caps = CAPS(net, device=dev)
    kp_np = kp[: cfg.num_keypoints]

    def api_given():
        with autocast(dev, prec):
            caps.extract(img, keypoints=kp_np)

    def api_sift():
        with autocast(dev, prec):
            caps.extract(img, keypoints="sift", max_keypoints=cfg.num_keypoints)

    t = time_interleaved({"sift": sift, "fwd": fwd, "fwd_describe": fwd_describe, "describe": describe,
                          "api_given": api_given, "api_sift": api_sift}, it, wu, dev)
    row = {"section": "extract", "backbone": cfg.backbones[0], "H": hw[0], "W": hw[1],
           "keypoints": int(xy.shape[1]), "precision": prec, "sift_s": t["sift"], "dense_fwd_s": t["fwd"],
           "describe_s": t["describe"], "fwd_describe_s": t["fwd_describe"],
           # the cost of descriptors at keypoints relative to the forward, from the separately timed parts (robust
           # to load) and end to end (forward + describe in one call; CAPS.extract with given keypoints)
           "describe_over_fwd": 1.0 + t["describe"] / t["fwd"], "extract_over_fwd": t["fwd_describe"] / t["fwd"],
           "api_given_kp_s": t["api_given"], "api_sift_s": t["api_sift"], "api_over_fwd": t["api_given"] / t["fwd"],
           "images_per_s": 1.0 / t["api_sift"]}
    log(f"extract {hw[1]}x{hw[0]} {row['keypoints']} kp: SIFT {t['sift']:.3f}s, dense fwd {t['fwd']:.3f}s, "
        f"describe {t['describe']:.3f}s, fwd+describe {t['fwd_describe']:.3f}s (x{row['extract_over_fwd']:.3f}), "
        f"{row['images_per_s']:.2f} images/s")
    return [row]
