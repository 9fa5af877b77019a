"""The learning curve of a run: every N steps, validation MMA at SIFT keypoints of the current
weights (the EMA with ``optim.ema_decay``) against SIFT's, on a small fixed set of val pairs with depth.

Each point is the post-training evaluation's protocol (:func:`capslight.benchmarks.shard_pairs.evaluate_shards`: the
first ``evaluation.curve_pairs`` val pairs, ``evaluation.curve_num_keypoints`` SIFT keypoints per image, mutual NN,
MMA from depth and pose), called on the CAPS descriptor alone (from one pass at the given size, also where
``model.descriptor_scales`` makes the final evaluation's descriptor a pyramid); SIFT's value is computed once on the
same pairs and drawn as a horizontal line. Logged as ``curve/caps_mma@{1,3,5}``, ``curve/caps_auc@10`` and
``curve/sift_*`` to every logger (CSV, W&B), with ``curve/fine_window_hit`` (the fraction of training queries whose
true match lay in the fine window since the previous point), and drawn in ``learning_curve.png`` of the run folder,
redrawn at each point. The points travel in the checkpoint (a resumed run's curve continues the old one).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import lightning as L

log = logging.getLogger(__name__)

__all__ = ["LearningCurve", "draw_learning_curve"]

THRESHOLDS = (1.0, 3.0, 5.0)


def _summary(res: dict, name: str) -> dict[str, float]:
    r = res["methods"][name]
    out = {f"mma@{t:g}": float(v) for t, v in zip(res["thresholds"], r["mma"])}
    out["auc@10"] = float(r["pose"]["auc@10"])
    return out


def draw_learning_curve(path: str | Path, points: list[dict[str, Any]], sift: dict[str, float] | None,
                        title: str = "", marks: list[tuple[int, str]] | None = None) -> None:
    """``points`` (``{"step", "caps": {"mma@1", ...}, "fine_window_hit"}``) as MMA (%) against the step, SIFT's
    values as horizontal lines, ``marks`` (``(step, label)``, e.g. an input switch) as vertical lines, and the
    fine-window hit rate in a second panel; written atomically to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    steps = [p["step"] for p in points]
    for t, style in zip(THRESHOLDS, (":", "-", "--")):
        key = f"mma@{t:g}"
        (line,) = ax.plot(steps, [100 * p["caps"][key] for p in points], style, marker="o", ms=3,
                          label=f"CAPS MMA@{t:g}px")
        if sift is not None:
            ax.axhline(100 * sift[key], color=line.get_color(), ls=style, lw=1, alpha=0.6,
                       label=f"SIFT MMA@{t:g}px")
    for step, label in marks or []:
        ax.axvline(step, color="grey", ls="-.", lw=1, label=label)
    ax.set_xlabel("step")
    ax.set_ylabel("val MMA at SIFT keypoints [%]")
    ax.set_title(title or "learning curve")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    hits = [(p["step"], p["fine_window_hit"]) for p in points if p.get("fine_window_hit") is not None]
    if hits:
        ax2.plot([s for s, _ in hits], [100 * h for _, h in hits], marker="o", ms=3)
    ax2.set_ylim(0, 100)
    ax2.set_xlabel("step")
    ax2.set_ylabel("true match inside the fine window [%]")
    ax2.set_title("train queries (since the previous point)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)


class LearningCurve(L.Callback):
    """See the module docstring. ``every_n_steps`` None: the validation interval (``trainer.val_check_batch``
    when ``trainer.val_check_interval`` is a fraction of an epoch)."""

    def __init__(self, val_shards: list[str], out_png: str | Path, every_n_steps: int | None, num_pairs: int = 20,
                 num_keypoints: int = 512, title: str = ""):
        self.val_shards = list(val_shards)
        self.out_png = Path(out_png)
        self.every = every_n_steps
        self.num_pairs, self.num_keypoints = int(num_pairs), int(num_keypoints)
        self.title = title
        self.points: list[dict[str, Any]] = []
        self.sift: dict[str, float] | None = None
        self.seconds = 0.0  # spent computing the curve (the run's overhead)

    # ------------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        return {"points": self.points, "sift": self.sift, "num_pairs": self.num_pairs,
                "num_keypoints": self.num_keypoints}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if (state.get("num_pairs"), state.get("num_keypoints")) != (self.num_pairs, self.num_keypoints):
            log.warning("learning curve: the checkpoint's points were measured on other pairs/keypoints; "
                        "starting a new curve")
            return
        self.points = list(state.get("points", []))
        self.sift = state.get("sift")

    # ------------------------------------------------------------------------------------------------ hooks
    def on_train_start(self, trainer, pl_module) -> None:
        if self.every is None:
            vci = trainer.val_check_interval
            steps = vci if isinstance(vci, int) else int(trainer.val_check_batch) // max(
                1, trainer.accumulate_grad_batches)
            self.every = max(1, int(steps))

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        # At the start of a batch: the weights after global_step steps, logged at that step (before Lightning
        # logs this batch's train metrics at the same step, so W&B's steps never go back).
        step = trainer.global_step
        if step % self.every == 0 and not self._has(step):
            self._point(trainer, pl_module)

    def on_train_end(self, trainer, pl_module) -> None:
        if not self._has(trainer.global_step):
            self._point(trainer, pl_module)

    def _has(self, step: int) -> bool:
        return any(p["step"] == step for p in self.points)

    # ----------------------------------------------------------------------------------------------- points
    def _evaluate(self, methods: dict) -> dict:
        from capslight.benchmarks.shard_pairs import evaluate_shards

        return evaluate_shards(self.val_shards, methods, max_pairs=self.num_pairs, num_keypoints=self.num_keypoints,
                               thresholds=THRESHOLDS, progress=False, reference=None)

    def _point(self, trainer, pl_module) -> None:
        if not trainer.is_global_zero:
            return
        import torch

        from capslight.features.caps import CAPS
        from capslight.features.caps_method import CapsMethod
        from capslight.features.classical import SiftMethod

        t0 = time.perf_counter()
        if self.sift is None:
            res = self._evaluate({"sift": SiftMethod()})
            if not res["num_pairs"]:
                log.warning("learning curve: no val pair with depth in %s; no curve", self.val_shards)
                self.every = 1 << 62
                return
            self.sift = _summary(res, "sift")
        net = pl_module.eval_net
        was_training = net.training
        try:
            with torch.no_grad():
                # the one-pass descriptor even when model.descriptor_scales is a pyramid: a curve point keeps its cost
                # inside the time budget, and its points compare with those of runs without one
                # (CAPS puts the net in eval mode: restored below)
                caps = CAPS(net, device=pl_module.device, scales=[1.0])
                point = {"step": int(trainer.global_step),
                         "caps": _summary(self._evaluate({"caps": CapsMethod(caps=caps)}), "caps"),
                         "fine_window_hit": pl_module.take_window_hit_rate()}
        finally:
            net.train(was_training)
        self.points.append(point)
        metrics = {f"curve/caps_{k}": v for k, v in point["caps"].items()}
        metrics.update({f"curve/sift_{k}": v for k, v in self.sift.items()})
        if point["fine_window_hit"] is not None:
            metrics["curve/fine_window_hit"] = point["fine_window_hit"]
        for lg in trainer.loggers:
            lg.log_metrics(metrics, step=point["step"])
        switch = getattr(pl_module, "input_norm_switch", None)  # curriculum.input_norm_to, once it has switched
        marks = [(int(switch["step"]), f"input: {switch['from']} -> {switch['to']}")] if switch else None
        draw_learning_curve(self.out_png, self.points, self.sift, self.title, marks=marks)
        self.seconds += time.perf_counter() - t0
        log.info("learning curve, step %d: CAPS MMA@3 %.1f%% (SIFT %.1f%%), %.1f s", point["step"],
                 100 * point["caps"]["mma@3"], 100 * self.sift["mma@3"], time.perf_counter() - t0)
