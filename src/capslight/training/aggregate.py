"""Aggregation of a Hydra multirun (``make ablate``): one table (markdown + CSV) and an MMA-vs-threshold plot.

Registered as a Hydra callback in ``conf/hydra/default.yaml``; also usable by hand:
``python -m capslight.training.aggregate experiments/ablate/<time>``.
"""

from __future__ import annotations

import csv
import json
import statistics
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf


def collect(sweep_dir: Path) -> list[dict[str, Any]]:
    rows = []
    for res in sorted(sweep_dir.glob("*/results.json")):
        r = json.loads(res.read_text())
        c = r["config"]
        flat = r.get("evaluation", {}).get("flat", {})
        rows.append({
            "job": res.parent.name,
            "supervision": c["supervision"]["name"],
            "ablation": c["ablation"]["name"],
            "seed": c["seed"],
            "steps": r.get("global_step"),
            "train_s": r.get("train_seconds"),
            "overrides": _job_overrides(res.parent),
            **{k: v for k, v in flat.items()},
        })
    # variant: the job's overrides that the jobs do not share (besides supervision/ablation, their own columns),
    # e.g. +fidelity=window in experiment=fidelity; "-" when the sweep is only supervision x ablation
    common = set.intersection(*[set(r["overrides"]) for r in rows]) if rows else set()
    for r in rows:
        r["variant"] = " ".join(o.lstrip("+") for o in r.pop("overrides") if o not in common
                                and o.split("=")[0].lstrip("+") not in ("supervision", "ablation")) or "-"
    return rows


def _job_overrides(job_dir: Path) -> list[str]:
    p = job_dir / ".hydra" / "overrides.yaml"  # what Hydra records for each job
    return [str(o) for o in OmegaConf.to_container(OmegaConf.load(p))] if p.is_file() else []


def aggregate(sweep_dir: str | Path) -> Path | None:
    """Write ``summary.md``, ``summary.csv`` and ``mma_curves.png`` into ``sweep_dir``; returns the markdown path."""
    sweep_dir = Path(sweep_dir)
    rows = collect(sweep_dir)
    if not rows:
        print(f"[capslight] no results.json under {sweep_dir}: nothing to aggregate", flush=True)
        return None
    metric_keys = sorted({k for r in rows for k in r if "/" in k})
    with open(sweep_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["job", "supervision", "ablation", "variant", "seed", "steps", "train_s",
                                          *metric_keys])
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in w.fieldnames})

    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["supervision"], r["ablation"], r["variant"]), []).append(r)
    shown = [k for k in metric_keys if k.split("/", 1)[1] in ("mma@1", "mma@3", "mma@5", "auc@10")]
    shown = shown or metric_keys
    lines = ["| supervision | ablation | variant | seeds | " + " | ".join(f"{k} [%]" for k in shown) + " |",
             "|---|---|---|---|" + "---|" * len(shown)]
    for (sup, abl, var), rs in sorted(groups.items()):
        cells = []
        for k in shown:
            vals = [100 * float(r[k]) for r in rs if r.get(k) not in (None, "")]  # fractions -> %
            if not vals:
                cells.append("-")
            elif len(vals) == 1:
                cells.append(f"{vals[0]:.1f}")
            else:
                cells.append(f"{statistics.mean(vals):.1f} ± {statistics.stdev(vals):.1f}")
        lines.append(f"| {sup} | {abl} | {var} | {len(rs)} | " + " | ".join(cells) + " |")
    md = sweep_dir / "summary.md"
    md.write_text("\n".join(lines) + "\n")
    _plot(groups, sweep_dir / "mma_curves.png")
    print("\n".join(lines), flush=True)
    print(f"[capslight] sweep summary: {md} , {sweep_dir / 'summary.csv'} , {sweep_dir / 'mma_curves.png'}",
          flush=True)
    return md


def _plot(groups: dict[tuple[str, str, str], list[dict[str, Any]]], path: Path) -> None:
    """MMA against the pixel threshold, one curve per variant (like the paper's Fig. 6), plus SIFT as reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def curve(rs, prefix):
        pts = {}
        for r in rs:
            for k, v in r.items():
                if k.startswith(prefix + "/mma@") and v not in (None, ""):
                    pts.setdefault(float(k[len(prefix) + 5 :]), []).append(100 * float(v))
        xs = sorted(pts)
        return xs, [statistics.mean(pts[x]) for x in xs]

    fig, ax = plt.subplots(figsize=(5, 4))
    for (sup, abl, var), rs in sorted(groups.items()):
        xs, ys = curve(rs, "caps")
        if xs:
            ax.plot(xs, ys, marker="o", ls="-" if sup in ("gt_l2", "triplet") else "--",
                    label=f"{sup} / {abl}" + ("" if var == "-" else f" / {var}"))
    xs, ys = curve([r for rs in groups.values() for r in rs], "sift")
    if xs:
        ax.plot(xs, ys, color="k", lw=1, label="SIFT")
    ax.set_xlabel("threshold [px]")
    ax.set_ylabel("MMA [%]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


class AggregateResults(Callback):
    """Hydra callback: aggregate the sweep when a multirun ends."""

    def on_multirun_end(self, config, **kwargs: Any) -> None:
        aggregate(Path(config.hydra.sweep.dir))


if __name__ == "__main__":
    aggregate(sys.argv[1])
