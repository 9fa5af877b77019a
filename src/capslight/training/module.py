"""``CAPSModule``: the LightningModule that wraps the CAPS network, its matching layer and the chosen loss."""

from __future__ import annotations

from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf

from capslight.geometry import epipolar_lines, point_line_distance

PCK_THRESHOLDS = (1.0, 3.0, 5.0)


def _as_container(cfg: DictConfig | dict) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return cfg


class NonFiniteLossError(RuntimeError):
    """Raised after too many consecutive non-finite losses; names the offending batches."""


class CAPSModule(L.LightningModule):
    """Network + loss of ``cfg.supervision`` + Adam with step decay.

    ``cfg`` is the whole resolved training config; it is stored as plain containers in the checkpoint's
    ``hyper_parameters["cfg"]`` so that a weights-only ``torch.load`` can rebuild the network.
    """

    def __init__(self, cfg: DictConfig | dict):
        super().__init__()
        from capslight.losses import build_loss
        from capslight.models.caps_net import CAPSNet

        cfg = _as_container(cfg)
        self.save_hyperparameters({"cfg": cfg})
        c = OmegaConf.create(cfg)
        self.c = c
        self.net = CAPSNet.from_config(c.model)
        self.loss_fn = build_loss(c.supervision, drop_terms=c.get("ablation", {}).get("drop_terms") or ())
        self._loss_keys = self.loss_fn.output_keys(coarse=bool(c.model.coarse_to_fine))
        self.nonfinite_total = 0
        self._nonfinite_run: list[str] = []
        self.max_consecutive_nonfinite = int(c.callbacks.max_consecutive_nonfinite)

    def logged_metrics(self) -> set[str]:
        """Every metric name this module logs (``train/...``, ``val/...``), for checking a monitor up front."""
        loss = self._loss_keys
        val = {f"val/{k}" for k in loss} | {"val/epipolar_px"} | {f"val/pck@{t:g}px" for t in PCK_THRESHOLDS}
        return {f"train/{k}" for k in loss} | {"train/nonfinite_steps"} | val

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

    def on_train_start(self) -> None:
        # Let a resumable train loader report the trainer's own progress (not its prefetch position) at save time.
        loaders = self.trainer.train_dataloader
        for dl in loaders if isinstance(loaders, list | tuple) else [loaders]:
            if hasattr(dl, "progress_fn"):
                tr = self.trainer
                dl.progress_fn = lambda tr=tr: tr.fit_loop.epoch_loop.batch_progress.total.processed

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

    def validation_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        out = self(batch)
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
        if batch_idx == 0:
            self._last_val = (batch, {"xy1_f": out["xy1_f"].detach()})

    # ------------------------------------------------------------------------------------------- optimisation
    def configure_optimizers(self):
        o = self.c.optim
        opt = torch.optim.Adam(self.parameters(), lr=o.lr, weight_decay=o.weight_decay)
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=o.lr_step, gamma=o.lr_gamma)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step", "frequency": 1}}
