"""``CAPSModule``: the LightningModule that wraps the CAPS network, its matching layer and the chosen loss."""

from __future__ import annotations

import logging
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf

from capslight.geometry import epipolar_lines, point_line_distance
from capslight.training.callbacks import time_budget
from capslight.training.levers import IMAGE_SIZE_SWITCH_KEY, INPUT_NORM_SWITCH_KEY, curriculum_switch_due

log = logging.getLogger(__name__)

PCK_THRESHOLDS = (1.0, 3.0, 5.0)


def _as_container(cfg: DictConfig | dict) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return cfg


class NonFiniteLossError(RuntimeError):
    """Raised after too many consecutive non-finite losses; names the offending batches."""


class CAPSModule(L.LightningModule):
    """Network + loss of ``cfg.supervision`` + Adam with step decay (or warm-up and cosine decay).

    ``cfg`` is the whole resolved training config; it is stored as plain containers in the checkpoint's
    ``hyper_parameters["cfg"]`` so that a weights-only ``torch.load`` can rebuild the network.

    With ``optim.ema_decay`` the module keeps ``ema_net``, an exponential moving average of ``net``
    (:mod:`capslight.training.levers`). The choice: the EMA is *the* model of the run. Validation (and so the
    best-checkpoint choice), the learning curve and the post-training evaluation use it, and a checkpoint's
    ``state_dict`` holds it as ``net.*`` (what ``CAPS.from_checkpoint`` and ``init_from`` read), with the weights the
    optimizer trains beside it as ``train_net.*``; :meth:`on_load_checkpoint` swaps them back on a resume, which
    continues both bit-identically. ``curriculum.window_frac_start`` widens the fine window of the training steps
    (validation uses ``model.matching.window_frac``). ``curriculum.input_norm_to`` switches what the network (and its
    EMA) reads part-way through the run (:func:`~capslight.training.levers.curriculum_switch_due`): from then on the
    module's stored config says the new input, so every checkpoint describes the network it holds, and the
    checkpoint records the step (``levers.INPUT_NORM_SWITCH_KEY``) for a resume. ``curriculum.image_size_start``
    loads the training images of the first steps smaller (progressive resizing), through the datamodule's sampler,
    and the checkpoint records the switch (``levers.IMAGE_SIZE_SWITCH_KEY``).
    """

    def __init__(self, cfg: DictConfig | dict):
        super().__init__()
        from capslight.losses import build_loss
        from capslight.models.caps_net import CAPSNet
        from capslight.training.builders import schema_section

        cfg = _as_container(cfg)
        self.save_hyperparameters({"cfg": cfg})
        c = OmegaConf.create(cfg)
        self.c = c
        # the network and the loss take the schema's dataclasses (they never see OmegaConf)
        self.net = CAPSNet.from_config(schema_section("model", c.model))
        self.loss_fn = build_loss(schema_section("supervision", c.supervision),
                                  drop_terms=list(c.get("ablation", {}).get("drop_terms") or ()))
        self._loss_keys = self.loss_fn.output_keys(coarse=bool(c.model.coarse_to_fine))
        self.nonfinite_total = 0
        self._nonfinite_run: list[str] = []
        self.max_consecutive_nonfinite = int(c.callbacks.max_consecutive_nonfinite)
        self.ema_decay = c.optim.get("ema_decay")
        self.ema_net = None
        if self.ema_decay is not None:
            import copy

            self.ema_net = copy.deepcopy(self.net).requires_grad_(False)
        self._time_progress = 0.0  # the spent share of the time budget (optim.schedule=cooldown; _update_time_progress)
        self.ema_updates = 0  # the k of the EMA's decay warm-up (in the checkpoint: a resume continues it)
        self._ema_restored = False
        self._ema_seen_step = 0
        self._window_hits = [0, 0]  # fine-window hits, queries since the learning curve last read them
        cur = c.get("curriculum") or {}
        self._norm_to = cur.get("input_norm_to")
        self.input_norm_switch: dict[str, Any] | None = None  # {"step", "from", "to"} once switched
        start = cur.get("image_size_start")
        self._size_start = None if start is None else (int(start[0]), int(start[1]))
        self.image_size_switch: dict[str, Any] | None = None  # {"step", "from", "to"} once switched

    def set_input_norm(self, norm: str) -> None:
        """What the network, its EMA and the module's stored config (``model.input_norm``) read from now on."""
        for net in (self.net, self.ema_net):
            if net is not None:
                net.input_norm = norm
        self.hparams["cfg"]["model"]["input_norm"] = norm
        self.c.model.input_norm = norm

    def _rank0_clock(self) -> tuple[float, float] | None:
        """``(elapsed, budget)`` seconds of ``trainer.max_time`` as rank 0 measures them (None without a budget):
        a clock differs per rank, and what the levers decide from it (the lr, the input switch) must not."""
        tr = self.trainer
        clock = time_budget(tr)
        if clock is not None and tr.world_size > 1:
            clock = tuple(tr.strategy.broadcast(clock, src=0))
        return clock

    def _update_time_progress(self) -> None:
        """The spent share of ``trainer.max_time`` that ``optim.schedule=cooldown`` reads (0 without a budget)."""
        if self.c.optim.get("schedule") != "cooldown":
            return
        clock = self._rank0_clock()
        self._time_progress = 0.0 if clock is None else clock[0] / max(clock[1], 1e-9)

    def _switch_due(self, step: int, switch_step: int) -> bool:
        """Whether a curriculum switch set at ``switch_step`` applies to ``step``, by steps or rank 0's clock."""
        return curriculum_switch_due(step, int(switch_step), int(self.c.trainer.max_steps),
                                     *(self._rank0_clock() or (None, None)))

    def _maybe_switch_input_norm(self) -> None:
        if self._norm_to is None or self.input_norm_switch is not None:
            return
        step = int(self.trainer.global_step)
        if not self._switch_due(step, self.c.curriculum.input_norm_switch_step):
            return
        self.input_norm_switch = {"step": step, "from": str(self.net.input_norm), "to": str(self._norm_to)}
        self.set_input_norm(self._norm_to)
        log.info("curriculum: the network reads input_norm=%s from step %d on (was %s)", self._norm_to, step,
                 self.input_norm_switch["from"])

    def _maybe_switch_image_size(self) -> None:
        """Progressive resizing (``curriculum.image_size_start``): tell the loader the size of the next samples."""
        if self._size_start is None:
            return
        if self.image_size_switch is None:
            step = int(self.trainer.global_step)
            if self._switch_due(step, self.c.curriculum.image_size_switch_step):
                self.image_size_switch = {"step": step, "from": list(self._size_start),
                                          "to": [int(v) for v in self.c.data.image_size]}
                log.info("curriculum: training images at %s from step %d on (were %s)", self.image_size_switch["to"],
                         step, self.image_size_switch["from"])
        dm = getattr(self.trainer, "datamodule", None)
        if dm is None or not hasattr(dm, "set_train_image_size"):
            raise RuntimeError("curriculum.image_size_start needs the training data from a PosePairDataModule "
                               f"(trainer.fit(..., datamodule=...)); got {type(dm).__name__}")
        dm.set_train_image_size(None if self.image_size_switch is not None else self._size_start)

    @property
    def eval_net(self) -> torch.nn.Module:
        """The network validation and evaluation use: the EMA when there is one, else ``net``."""
        return self.ema_net if self.ema_net is not None else self.net

    def take_window_hit_rate(self) -> float | None:
        """The fraction of training queries whose true match was inside the fine window since the last call."""
        hit, n = (int(v) for v in self._window_hits)  # the one host sync, once per curve point
        self._window_hits = [0, 0]
        return hit / n if n else None

    def logged_metrics(self) -> set[str]:
        """Every metric name this module logs (``train/...``, ``val/...``), for checking a monitor up front."""
        loss = self._loss_keys
        val = {f"val/{k}" for k in loss} | {"val/epipolar_px"} | {f"val/pck@{t:g}px" for t in PCK_THRESHOLDS}
        hits = {"train/fine_window_hit", "val/fine_window_hit"} if self.net.coarse_to_fine else set()
        return {f"train/{k}" for k in loss} | {"train/nonfinite_steps"} | val | hits

    def check_monitor(self, monitor: str | None) -> None:
        """Raise ``ValueError`` naming ``callbacks.checkpoint_monitor`` when the module never logs ``monitor``."""
        if monitor is None:
            return
        names = self.logged_metrics()
        if monitor not in names:
            import difflib

            close = difflib.get_close_matches(monitor, sorted(names), n=3)
            raise ValueError(f"callbacks.checkpoint_monitor={monitor!r} is not a metric this run logs"
                             + (f" (did you mean {', '.join(close)}?)" if close else "")
                             + f"; the val/ metrics: {', '.join(sorted(n for n in names if n.startswith('val/')))}")

    # ----------------------------------------------------------------------------------------------- training
    def forward(self, batch: dict[str, Any]) -> dict[str, Any]:
        return self.net(batch["image0"], batch["image1"], batch["query0"])

    def on_train_batch_start(self, batch: Any, batch_idx: int) -> None:
        # Lightning counts one stepped batch too many when it resumes from a checkpoint written after a validation
        # at the end of a run (measured: the resumed run's first row is logged at step N+1): keep the logging step
        # equal to the optimizer step, so the rows of a resumed run continue the history it carries.
        epoch_loop = self.trainer.fit_loop.epoch_loop
        if epoch_loop._batches_that_stepped != self.trainer.global_step:
            epoch_loop._batches_that_stepped = self.trainer.global_step
        self._maybe_switch_input_norm()
        self._maybe_switch_image_size()
        self._update_time_progress()
        cur = self.c.get("curriculum")
        if cur is not None and cur.window_frac_start is not None:
            from capslight.training.levers import set_window_frac, window_frac_at

            set_window_frac(self.net, window_frac_at(self.trainer.global_step, cur.window_frac_start,
                                                     self.c.model.matching.window_frac, cur.steps))

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        # One EMA update per optimizer step (not per batch: gradient accumulation, skipped non-finite steps).
        if self.ema_net is None or self.trainer.global_step == self._ema_seen_step:
            return
        from capslight.training.levers import ema_decay_at, ema_update

        self._ema_seen_step = self.trainer.global_step
        self.ema_updates += 1
        ema_update(self.ema_net, self.net, ema_decay_at(self.ema_updates, self.ema_decay))

    def on_fit_start(self) -> None:
        self._ema_seen_step = self.trainer.global_step
        if self.ema_net is not None and not self._ema_restored:
            # the EMA starts at the weights training starts from (after init_from, which sets net's)
            self.ema_net.load_state_dict(self.net.state_dict())

    def on_validation_start(self) -> None:
        from capslight.training.levers import set_window_frac

        # validation (and the checkpoint it chooses) at the model's own window, whatever the curriculum
        set_window_frac(self.eval_net, float(self.c.model.matching.window_frac))

    # A checkpoint's net.* are the EMA weights (the run's model, class docstring); train_net.* the trained ones.
    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        if self.input_norm_switch is not None:
            checkpoint[INPUT_NORM_SWITCH_KEY] = dict(self.input_norm_switch)
        if self.image_size_switch is not None:
            checkpoint[IMAGE_SIZE_SWITCH_KEY] = dict(self.image_size_switch)
        if self.ema_net is None:
            return
        sd = checkpoint["state_dict"]
        for k in [k for k in sd if k.startswith("net.")]:
            sd["train_" + k] = sd[k]
            sd[k] = sd.pop("ema_" + k)
        checkpoint["ema_updates"] = self.ema_updates

    def load_state_dict(self, state_dict, strict: bool = True, **kwargs):
        """Also reads the checkpoint layout of an EMA run (``net.*`` the EMA, ``train_net.*`` the trained
        weights): into ``ema_net`` and ``net`` with an EMA, else its ``net.*`` (the run's model) into ``net``."""
        if any(k.startswith("train_net.") for k in state_dict):
            if self.ema_net is not None:
                state_dict = {("ema_" + k if k.startswith("net.") else k[len("train_"):] if k.startswith(
                    "train_net.") else k): v for k, v in state_dict.items()}
            else:
                state_dict = {k: v for k, v in state_dict.items() if not k.startswith("train_net.")}
        return super().load_state_dict(state_dict, strict=strict, **kwargs)

    def use_ema_weights(self) -> None:
        """Put the EMA into ``net`` and drop the average (after training: evaluate and export the run's model)."""
        if self.ema_net is not None:
            self.net.load_state_dict(self.ema_net.state_dict())
            self.ema_net = None

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # (load_state_dict, which Lightning calls next, puts the two sets of weights where they belong)
        switch = checkpoint.get(INPUT_NORM_SWITCH_KEY)
        if switch is not None:  # the run had switched its input: continue on the second one
            self.input_norm_switch = dict(switch)
            self.set_input_norm(str(switch["to"]))
        size_switch = checkpoint.get(IMAGE_SIZE_SWITCH_KEY)
        if size_switch is not None:  # the run had switched to data.image_size: a resume stays there
            self.image_size_switch = dict(size_switch)
        sd = checkpoint["state_dict"]
        if self.ema_net is None:
            if any(k.startswith("train_net.") for k in sd):
                raise ValueError("the checkpoint holds EMA weights (optim.ema_decay was set) but this run has "
                                 "optim.ema_decay=null: resume with the checkpoint's optim.ema_decay")
            return
        if not any(k.startswith("train_net.") for k in sd):
            raise ValueError(f"optim.ema_decay={self.ema_decay}: the checkpoint has no EMA weights (it was trained "
                             "with optim.ema_decay=null); start the EMA with init_from=<checkpoint> instead")
        self.ema_updates = int(checkpoint.get("ema_updates", 0))
        self._ema_restored = True

    def on_train_start(self) -> None:
        # A LambdaLR sets the lr only when it steps: after a resume the optimizer would run its first step at the
        # lr the checkpoint saved, which was computed for the old run's trainer.max_steps (cosine). Set it for
        # this run's schedule (the same value when nothing changed).
        sched = self.lr_schedulers()
        if isinstance(sched, torch.optim.lr_scheduler.LambdaLR):
            for g, base, fn in zip(sched.optimizer.param_groups, sched.base_lrs, sched.lr_lambdas, strict=True):
                g["lr"] = base * fn(sched.last_epoch)
        # Let a resumable train loader report the trainer's own progress (not its prefetch position) at save time.
        loaders = self.trainer.train_dataloader
        for dl in loaders if isinstance(loaders, list | tuple) else [loaders]:
            if hasattr(dl, "progress_fn"):
                tr = self.trainer
                dl.progress_fn = lambda tr=tr: tr.fit_loop.epoch_loop.batch_progress.total.processed
        # before the first batch is fetched: the first steps load at curriculum.image_size_start
        self._maybe_switch_image_size()

    def _norm_buffers(self) -> list[torch.Tensor]:
        """The running statistics of every BatchNorm layer (updated by the forward pass, not by the optimizer)."""
        return [b for m in self.net.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)
                for b in (m.running_mean, m.running_var, m.num_batches_tracked) if b is not None]

    def training_step(self, batch: dict[str, Any], batch_idx: int):
        # A forward that gives a non-finite loss may also have put inf/NaN into BatchNorm's running statistics,
        # which would poison every later evaluation: keep a copy (a few thousand numbers) to put back.
        norm_state = [b.detach().clone() for b in self._norm_buffers()]
        out = self(batch)
        losses = self.loss_fn(out, batch)
        total = losses["total"]
        bs = batch["image0"].shape[0]
        if not torch.isfinite(total):
            # Never let a non-finite loss reach the weights: returning None skips the optimizer step.
            with torch.no_grad():
                for b, saved in zip(self._norm_buffers(), norm_state, strict=True):
                    b.copy_(saved)
            self.nonfinite_total += 1
            self._nonfinite_run.append(",".join(batch.get("pair_id", [f"batch {batch_idx}"])))
            self.log("train/nonfinite_steps", float(self.nonfinite_total), batch_size=bs)
            if len(self._nonfinite_run) >= self.max_consecutive_nonfinite:
                raise NonFiniteLossError(
                    f"{len(self._nonfinite_run)} consecutive non-finite losses (step {self.global_step}); "
                    f"pairs of the last batch: {self._nonfinite_run[-1]}; of all: {self._nonfinite_run}"
                )
            return None
        self._nonfinite_run.clear()
        for k, v in losses.items():
            self.log(f"train/{k}", v.detach().float(), batch_size=bs, prog_bar=(k == "total"))
        self.log("train/nonfinite_steps", float(self.nonfinite_total), batch_size=bs)
        self._log_window_hits("train", batch, out, self.net, bs)
        # Kept for the figure callback; detached so the graph is freed.
        self._last_train = (batch, {"xy1_f": out["xy1_f"].detach()})
        return total

    def on_before_optimizer_step(self, optimizer) -> None:
        # A finite loss can still give non-finite gradients (bf16 overflow): drop them so Adam skips the step.
        grads = [p.grad for p in self.parameters() if p.grad is not None]
        if grads and not all(torch.isfinite(g).all() for g in grads):
            self.nonfinite_total += 1
            optimizer.zero_grad(set_to_none=True)

    # --------------------------------------------------------------------------------------------- validation
    @torch.no_grad()
    def prediction_errors(self, batch: dict[str, Any], out: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Per-query epipolar distance (px) of the fine predictions and, where ground truth exists, the error."""
        xy1 = out["xy1_f"].float()
        lines = epipolar_lines(batch["F"].float(), batch["query0"].float())
        epi = point_line_distance(xy1, lines)
        mask = batch["query_mask"]
        res = {"epipolar_px": epi[mask]}
        gmask = batch["gt_mask"] & mask
        if gmask.any():
            res["gt_err_px"] = (xy1 - batch["gt1"].float()).norm(dim=-1)[gmask]
        return res

    def _log_window_hits(self, split: str, batch: dict[str, Any], out: dict[str, Any], net, bs: int) -> None:
        """``<split>/fine_window_hit``: the fraction of queries with ground truth whose true match lies inside
        the fine window searched (what limits the fine level: outside it the fine loss cannot find the match)."""
        from capslight.training.levers import fine_window_hits

        if "gt1" not in batch:
            return
        hits = fine_window_hits(out, batch["gt1"], batch["gt_mask"] & batch["query_mask"], net.matcher)
        if hits is None or not hits.numel():
            return
        if split == "train":  # summed on the device: no host sync in the training step
            self._window_hits[0] = self._window_hits[0] + hits.sum()
            self._window_hits[1] += hits.numel()
        self.log(f"{split}/fine_window_hit", hits.float().mean(), batch_size=bs, sync_dist=split == "val")

    def validation_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        net = self.eval_net
        out = net(batch["image0"], batch["image1"], batch["query0"])
        losses = self.loss_fn(out, batch)
        bs = batch["image0"].shape[0]
        for k, v in losses.items():
            if torch.isfinite(v):
                self.log(f"val/{k}", v.float(), batch_size=bs, sync_dist=True)
        err = self.prediction_errors(batch, out)
        if err["epipolar_px"].numel():
            self.log("val/epipolar_px", err["epipolar_px"].mean(), batch_size=bs, sync_dist=True)
        if "gt_err_px" in err:
            for t in PCK_THRESHOLDS:
                self.log(f"val/pck@{t:g}px", (err["gt_err_px"] <= t).float().mean() * 100, batch_size=bs,
                         sync_dist=True)
        self._log_window_hits("val", batch, out, net, bs)
        if batch_idx == 0:
            self._last_val = (batch, {"xy1_f": out["xy1_f"].detach()})

    # ------------------------------------------------------------------------------------------- optimisation
    def configure_optimizers(self):
        o = self.c.optim
        params = [p for n, p in self.named_parameters() if not n.startswith("ema_net.")]
        opt = torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)
        if o.get("schedule", "step") == "step" and not o.get("warmup_steps", 0):
            sched = torch.optim.lr_scheduler.StepLR(opt, step_size=o.lr_step, gamma=o.lr_gamma)
        else:  # warm-up and/or cosine: the closed form of capslight.training.levers.lr_factor
            from capslight.training.levers import lr_factor

            max_steps = int(self.c.trainer.max_steps)
            sched = torch.optim.lr_scheduler.LambdaLR(
                opt, lambda s: lr_factor(s, o, max_steps, self._time_progress))
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step", "frequency": 1}}
