"""Aggregation of a Hydra multirun (`make ablate`, `make fidelity`, `make levers`): one table (markdown + CSV)
and an MMA-vs-threshold plot.

Registered as a Hydra callback in ``conf/hydra/default.yaml``; also usable by hand:
``python -m capslight.training.aggregate sweeps=experiments/ablate/<time>`` (``--help`` lists the keys).
"""

from __future__ import annotations

import csv
import json
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from capslight.cli_args import REQUIRED, UsageError, option, parse_args, render_help, wants_help

# Overrides that do not make a variant: their own columns (seeds are averaged, run lengths kept apart), or where a
# job starts (a 1500-step job resumed from a 500-step one is the same variant).
NOT_VARIANT = ("supervision", "ablation", "seed", "trainer.max_steps", "ckpt_path", "resume_allow_config_change")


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
            "steps_run": _steps_run(r),
            "overrides": _job_overrides(res.parent),
            **{k: v for k, v in flat.items()},
        })
    return rows


def _steps_run(r: dict[str, Any]) -> int | None:
    """The steps ``train_seconds`` covers: a resumed job ran from its checkpoint's step (``start_step``; results
    written before it was recorded: the step stored in ``resumed_from``, when that file is still there)."""
    if r.get("global_step") is None:
        return None
    start = r.get("start_step")
    if start is None and r.get("resumed_from"):
        try:
            import torch

            start = torch.load(r["resumed_from"], map_location="cpu", weights_only=True, mmap=True)["global_step"]
        except Exception:  # gone or unreadable: no time per step rather than a wrong one
            return None
    return int(r["global_step"]) - int(start or 0) or None


def name_variants(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """variant: the job's overrides that the jobs do not all share (besides NOT_VARIANT), e.g.
    research/fidelity=window in research=fidelity; "-" when the sweep is only supervision x ablation. Over every row
    at once, so that jobs from several sweep folders (a 500-step sweep and its 1500-step reruns) are named alike."""
    common = set.intersection(*[set(r["overrides"]) for r in rows]) if rows else set()
    for r in rows:
        r["variant"] = " ".join(o.lstrip("+") for o in r.pop("overrides") if o not in common
                                and o.split("=")[0].lstrip("+") not in NOT_VARIANT) or "-"
    return rows


def _job_overrides(job_dir: Path) -> list[str]:
    p = job_dir / ".hydra" / "overrides.yaml"  # what Hydra records for each job
    return [str(o) for o in OmegaConf.to_container(OmegaConf.load(p))] if p.is_file() else []


def aggregate(sweep_dir: str | Path, more: tuple[str | Path, ...] = (), out: str | Path | None = None,
              baseline: str | None = None) -> Path | None:
    """Write ``summary.md``, ``summary_compact.md``, ``summary.csv``, ``mma_curves.png`` and (with a baseline
    variant) ``deltas.png`` into ``out`` (default ``sweep_dir``) from the jobs of ``sweep_dir`` and of the ``more``
    sweeps (e.g. the 1500-step reruns beside a 500-step sweep); returns the markdown path. ``baseline``: the variant
    every delta is taken against (default: any of BASELINE_VARIANTS), e.g. another sweep's baseline job whose
    config is the same."""
    sweep_dir = Path(sweep_dir)
    rows = name_variants([r for d in (sweep_dir, *map(Path, more)) for r in collect(d)])
    if not rows:
        print(f"[capslight] no results.json under {sweep_dir}: nothing to aggregate", flush=True)
        return None
    sweep_dir = Path(out) if out is not None else sweep_dir
    sweep_dir.mkdir(parents=True, exist_ok=True)
    metric_keys = sorted({k for r in rows for k in r if "/" in k})
    with open(sweep_dir / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["job", "supervision", "ablation", "variant", "seed", "steps", "steps_run",
                                          "train_s", *metric_keys])
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in w.fieldnames})

    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in rows:  # a variant at another run length (a 1500-step rerun) is its own group
        groups.setdefault((r["supervision"], r["ablation"], r["variant"], str(r["steps"])), []).append(r)
    baselines = (baseline,) if baseline else BASELINE_VARIANTS
    if baseline and not any(var == baseline for _, _, var, _ in groups):
        raise SystemExit(f"baseline={baseline!r} is none of the variants: {sorted({v for _, _, v, _ in groups})}")
    lines = table(groups, baselines)
    md = sweep_dir / "summary.md"
    md.write_text("\n".join(lines) + "\n")
    (sweep_dir / "summary_compact.md").write_text("\n".join(compact_table(groups, baselines)) + "\n")
    _plot(groups, sweep_dir / "mma_curves.png")
    _plot_deltas(groups, sweep_dir / "deltas.png", baselines)
    print("\n".join(lines), flush=True)
    print(f"[capslight] sweep summary: {md} , {sweep_dir / 'summary.csv'} , {sweep_dir / 'mma_curves.png'}",
          flush=True)
    return md


SHOWN = ("mma@1", "mma@3", "mma@5", "auc@10")
# the row every delta is taken against: a research sweep's `none` job (research/<group>=none; <group>=none in the
# recorded sweeps of experiments/, whose stored overrides name the groups without research/)
BASELINE_VARIANTS = ("-", "research/fidelity=none", "research/lever=none", "fidelity=none", "lever=none")


def _cell(rs: list[dict[str, Any]], key: str) -> tuple[str, float | None]:
    vals = [100 * float(r[key]) for r in rs if r.get(key) not in (None, "")]  # fractions -> %
    if not vals:
        return "-", None
    mean = statistics.mean(vals)
    return (f"{mean:.1f}" if len(vals) == 1 else f"{mean:.1f} ± {statistics.stdev(vals):.1f}"), mean


def _baselines_by_run(groups: dict[tuple[str, str, str, str], list[dict[str, Any]]],
                      baselines: tuple[str, ...]) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    """(supervision, ablation, steps) -> the jobs of the baseline variant there: what each delta is taken against."""
    return {(sup, abl, steps): rs for (sup, abl, var, steps), rs in groups.items() if var in baselines}


def _delta(rs: list[dict[str, Any]], ref: list[dict[str, Any]] | None, key: str) -> float | None:
    """Mean of ``key`` over ``rs`` minus the baseline's, in points; None without a baseline (or for the baseline)."""
    if ref is None or ref is rs:
        return None
    _, mine = _cell(rs, key)
    _, theirs = _cell(ref, key)
    return mine - theirs if mine is not None and theirs is not None else None


def _fmt_delta(d: float | None) -> str:
    return "-" if d is None else f"{d:+.1f}"


def _per_step(rs: list[dict[str, Any]]) -> str:
    """The jobs' mean wall time per step they ran (validation and learning curve included)."""
    secs = [float(r["train_s"]) / int(r["steps_run"]) for r in rs if r.get("train_s") and r.get("steps_run")]
    return f"{statistics.mean(secs):.2f}" if secs else "-"


def table(groups: dict[tuple[str, str, str, str], list[dict[str, Any]]],
          baselines: tuple[str, ...] = BASELINE_VARIANTS) -> list[str]:
    """The sweep's markdown table, long form: one row per variant and descriptor (``caps``, and ``caps[coarse]`` /
    ``caps[fine]`` when the jobs evaluated each level), then SIFT once (every job scores it on the same pairs and
    keypoints; one row per distinct value otherwise). Means over seeds (± the std with several); "Δ MMA@3" is
    against the baseline variant of the same supervision/ablation/steps (``none`` of research=fidelity or
    research=levers) when the sweep has one; "s/step" is the fit's wall time per step (validation and learning
    curve included)."""
    prefixes = sorted({k.split("/", 1)[0] for rs in groups.values() for r in rs for k in r
                       if "/" in k and not k.startswith("sift/")}, key=lambda p: (p != "caps", p))
    base = _baselines_by_run(groups, baselines)
    lines = ["| supervision | ablation | variant | steps | seeds | descriptor | "
             + " | ".join(f"{k.upper().replace('AUC', 'pose AUC')} [%]" for k in SHOWN)
             + " | Δ MMA@3 | s/step |",
             "|---|---|---|---|---|---|" + "---|" * len(SHOWN) + "---|---|"]
    def order(kv):  # supervision, ablation, run length, the baseline first, then the variants by name
        (sup, abl, var, steps), _ = kv
        return sup, abl, int(steps) if steps.isdigit() else -1, var not in baselines, var

    for (sup, abl, var, steps), rs in sorted(groups.items(), key=order):
        per_step = _per_step(rs)
        ref = base.get((sup, abl, steps))
        for prefix in prefixes:
            if not any(r.get(f"{prefix}/mma@3") not in (None, "") for r in rs):
                continue
            cells = [_cell(rs, f"{prefix}/{k}")[0] for k in SHOWN]
            delta = _fmt_delta(_delta(rs, ref, f"{prefix}/mma@3"))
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


def compact_table(groups: dict[tuple[str, str, str, str], list[dict[str, Any]]],
                  baselines: tuple[str, ...] = BASELINE_VARIANTS) -> list[str]:
    """The docs/results/ records' form of the sweep table: one row per variant and run length (``table`` has one per
    level), MMA@1/3/5 and pose AUC@10 of the coarse ‖ fine descriptor, Δ MMA@3 against the baseline of the same run
    length, each level's MMA@3 with its Δ, and s/step; SIFT last (its first value: every job scores the same pairs)."""
    base = _baselines_by_run(groups, baselines)
    several = len({(sup, abl) for sup, abl, _, _ in groups}) > 1  # name supervision/ablation only when they vary
    lines = ["| variant | steps | seeds | MMA@1 | MMA@3 | MMA@5 | pose AUC@10 | Δ MMA@3 | coarse MMA@3 (Δ) "
             "| fine MMA@3 (Δ) | s/step |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    key = lambda kv: (int(kv[0][3]) if kv[0][3].isdigit() else -1, kv[0][0], kv[0][1],  # noqa: E731
                      kv[0][2] not in baselines, kv[0][2])
    for (sup, abl, var, steps), rs in sorted(groups.items(), key=key):
        ref = base.get((sup, abl, steps))
        name = (f"{sup}/{abl} " if several else "") + var
        levels = [f"{_cell(rs, f'{lvl}/mma@3')[0]} ({_fmt_delta(_delta(rs, ref, f'{lvl}/mma@3'))})"
                  for lvl in ("caps[coarse]", "caps[fine]")]
        lines.append(f"| {name} | {steps} | {len(rs)} | " + " | ".join(_cell(rs, f"caps/{k}")[0] for k in SHOWN)
                     + f" | {_fmt_delta(_delta(rs, ref, 'caps/mma@3'))} | " + " | ".join(levels)
                     + f" | {_per_step(rs)} |")
    first = next((r for rs in groups.values() for r in rs if r.get("sift/mma@3") not in (None, "")), None)
    if first is not None:
        lines.append("| SIFT (same pairs and keypoints) | - | - | " + " | ".join(_cell([first], f"sift/{k}")[0]
                                                                         for k in SHOWN) + " | - | - | - | - |")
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


def _plot_deltas(groups: dict[tuple[str, str, str, str], list[dict[str, Any]]], path: Path,
                 baselines: tuple[str, ...] = BASELINE_VARIANTS) -> None:
    """MMA@3 of each variant minus its baseline's (same supervision/ablation/steps), one bar per descriptor level:
    which switch or lever moves what. Nothing is drawn for a sweep without a baseline variant."""
    base = _baselines_by_run(groups, baselines)
    bars = []
    for (sup, abl, var, steps), rs in sorted(groups.items(), key=lambda kv: (int(kv[0][3]) if kv[0][3].isdigit()
                                                                            else -1, kv[0][2])):
        ref = base.get((sup, abl, steps))
        if ref is None or var in baselines:
            continue
        label = var.split("=", 1)[-1] + ("" if len({k[3] for k in groups}) == 1 else f" ({steps})")
        deltas = {prefix: d for prefix in ("caps", "caps[coarse]", "caps[fine]")
                  if (d := _delta(rs, ref, f"{prefix}/mma@3")) is not None}
        bars.append((label, deltas))
    if not bars:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 0.35 * len(bars) + 1.2))
    prefixes = [p for p in ("caps", "caps[coarse]", "caps[fine]") if any(p in d for _, d in bars)]
    h = 0.8 / len(prefixes)
    for j, prefix in enumerate(prefixes):
        ys = [i + (j - (len(prefixes) - 1) / 2) * h for i in range(len(bars))]
        ax.barh(ys, [d.get(prefix, 0.0) for _, d in bars], height=h, label=prefix)
    ax.set_yticks(range(len(bars)), [b[0] for b in bars], fontsize=7)
    ax.invert_yaxis()
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("MMA@3 minus the baseline's [points]")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


class AggregateResults(Callback):
    """Hydra callback: aggregate the sweep when a multirun ends."""

    def on_multirun_end(self, config, **kwargs: Any) -> None:
        aggregate(Path(config.hydra.sweep.dir))


@dataclass
class AggregateArgs:
    """One table (summary.md, summary_compact.md, summary.csv) and the MMA plots of one or more Hydra sweeps, e.g.
    a 500-step sweep and its 1500-step reruns."""

    sweeps: list[str] = option(REQUIRED, help="sweep folders, each with <job>/results.json (one, or [a,b])")
    out: str | None = option(None, help="folder of the tables and plots (null: the first sweep's)")
    baseline: str | None = option(None, help="the variant every delta is taken against, as the table names it "
                                             "(quoted: 'baseline=\"lever=none\"')")


def main(argv: list[str] | None = None) -> None:
    """``python -m capslight.training.aggregate sweeps=SWEEP_DIR|[DIR,...] [out=DIR] [baseline=VARIANT]``"""
    argv = sys.argv[1:] if argv is None else argv
    if wants_help(argv):
        print(render_help(AggregateArgs, "python -m capslight.training.aggregate"))
        return
    try:
        a = parse_args(AggregateArgs, argv)
    except UsageError as e:
        raise SystemExit(f"capslight.training.aggregate: {e}") from None
    if not a.sweeps:
        raise SystemExit("capslight.training.aggregate: sweeps=[] names no sweep folder")
    for d in a.sweeps:
        if not Path(d).is_dir():
            raise SystemExit(f"{d}: not a folder (a sweep folder with <job>/results.json)")
    aggregate(a.sweeps[0], tuple(a.sweeps[1:]), a.out, a.baseline)


if __name__ == "__main__":
    main()
