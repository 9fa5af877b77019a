"""Aggregation of a Hydra multirun (`make ablate`, `make fidelity`, `make levers`): one table (markdown + CSV)
and an MMA-vs-threshold plot.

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

# Overrides that do not make a variant: their own columns, or where a job starts (a resumed 1500-step job of a
# 500-step sweep is the same variant).
NOT_VARIANT = ("supervision", "ablation", "ckpt_path", "resume_allow_config_change")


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
                                and o.split("=")[0].lstrip("+") not in NOT_VARIANT) or "-"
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

    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in rows:  # a variant at another run length (a 1500-step rerun) is its own group
        groups.setdefault((r["supervision"], r["ablation"], r["variant"], str(r["steps"])), []).append(r)
    lines = table(groups)
    md = sweep_dir / "summary.md"
    md.write_text("\n".join(lines) + "\n")
    _plot(groups, sweep_dir / "mma_curves.png")
    print("\n".join(lines), flush=True)
    print(f"[capslight] sweep summary: {md} , {sweep_dir / 'summary.csv'} , {sweep_dir / 'mma_curves.png'}",
          flush=True)
    return md


SHOWN = ("mma@1", "mma@3", "mma@5", "auc@10")
BASELINE_VARIANTS = ("-", "fidelity=none", "lever=none")  # the row every delta is taken against


def _cell(rs: list[dict[str, Any]], key: str) -> tuple[str, float | None]:
    vals = [100 * float(r[key]) for r in rs if r.get(key) not in (None, "")]  # fractions -> %
    if not vals:
        return "-", None
    mean = statistics.mean(vals)
    return (f"{mean:.1f}" if len(vals) == 1 else f"{mean:.1f} ± {statistics.stdev(vals):.1f}"), mean


def table(groups: dict[tuple[str, str, str, str], list[dict[str, Any]]]) -> list[str]:
    """The sweep's markdown table, long form: one row per variant and descriptor (``caps``, and ``caps[coarse]`` /
    ``caps[fine]`` when the jobs evaluated each level), then SIFT once (every job scores it on the same pairs and
    keypoints; one row per distinct value otherwise). Means over seeds (± the std with several); "Δ MMA@3" is
    against the baseline variant of the same supervision/ablation/steps (``none`` of experiment=fidelity or
    experiment=levers) when the sweep has one; "s/step" is the fit's wall time per step (validation and learning
    curve included)."""
    prefixes = sorted({k.split("/", 1)[0] for rs in groups.values() for r in rs for k in r
                       if "/" in k and not k.startswith("sift/")}, key=lambda p: (p != "caps", p))
    base = {}
    for (sup, abl, var, steps), rs in groups.items():
        if var in BASELINE_VARIANTS:
            base[(sup, abl, steps)] = rs
    lines = ["| supervision | ablation | variant | steps | seeds | descriptor | "
             + " | ".join(f"{k.upper().replace('AUC', 'pose AUC')} [%]" for k in SHOWN)
             + " | Δ MMA@3 | s/step |",
             "|---|---|---|---|---|---|" + "---|" * len(SHOWN) + "---|---|"]
    def order(kv):  # supervision, ablation, run length, the baseline first, then the variants by name
        (sup, abl, var, steps), _ = kv
        return sup, abl, int(steps) if steps.isdigit() else -1, var not in BASELINE_VARIANTS, var

    for (sup, abl, var, steps), rs in sorted(groups.items(), key=order):
        secs = [float(r["train_s"]) / int(r["steps"]) for r in rs if r.get("train_s") and r.get("steps")]
        per_step = f"{statistics.mean(secs):.2f}" if secs else "-"
        ref = base.get((sup, abl, steps))
        for prefix in prefixes:
            if not any(r.get(f"{prefix}/mma@3") not in (None, "") for r in rs):
                continue
            cells = [_cell(rs, f"{prefix}/{k}")[0] for k in SHOWN]
            _, mine = _cell(rs, f"{prefix}/mma@3")
            _, theirs = _cell(ref, f"{prefix}/mma@3") if ref is not None and ref is not rs else ("-", None)
            delta = f"{mine - theirs:+.1f}" if mine is not None and theirs is not None else "-"
            lines.append(f"| {sup} | {abl} | {var} | {steps} | {len(rs)} | {prefix} | " + " | ".join(cells)
                         + f" | {delta} | {per_step} |")
    sift = {}
    for rs in groups.values():
        for r in rs:
            row = tuple(_cell([r], f"sift/{k}")[0] for k in SHOWN)
            if row != ("-",) * len(SHOWN):
                sift.setdefault(row, 0)
                sift[row] += 1
    for row, n in sift.items():
        lines.append(f"| - | - | SIFT ({n} job{'s' if n > 1 else ''}) | - | - | sift | " + " | ".join(row)
                     + " | - | - |")
    return lines


def _plot(groups: dict[tuple[str, str, str, str], list[dict[str, Any]]], path: Path) -> None:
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
    steps_differ = len({k[3] for k in groups}) > 1
    for (sup, abl, var, steps), rs in sorted(groups.items()):
        xs, ys = curve(rs, "caps")
        if xs:
            ax.plot(xs, ys, marker="o", ls="-" if sup in ("gt_l2", "triplet") else "--",
                    label=f"{sup} / {abl}" + ("" if var == "-" else f" / {var}")
                    + (f" / {steps} steps" if steps_differ else ""))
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
