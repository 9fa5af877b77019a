"""The performance targets and the markdown report of a benchmark result."""

from __future__ import annotations

from typing import Any

from capslight.perf.config import SECTIONS

__all__ = ["evaluate_targets", "to_markdown"]


def evaluate_targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The performance targets of the project, each ``{"target", "value", "met"}`` (``met`` None: not measured)."""
    out = []
    train = [r for r in rows if r["section"] == "train"]
    if train:
        worst = max(r["matching_frac"] for r in train)
        out.append({"target": "matching + loss <= 20% of a training step", "value": f"max {100 * worst:.1f}%",
                    "met": worst <= 0.2})
    q = [r for r in rows if r["section"] == "queries" and r["matching_mem_mb"] is not None]
    ours = sorted((r["queries"], r["matching_mem_mb"]) for r in q if r["impl"] == "capslight")
    naive = sorted((r["queries"], r["matching_mem_mb"]) for r in q if r["impl"] == "naive_window")
    if len(ours) >= 2:
        (n0, m0), (n1, m1) = ours[0], ours[-1]
        ratio = (m1 / m0) / (n1 / n0) if m0 > 0 else float("nan")
        out.append({"target": "matching + loss memory linear in the number of queries",
                    "value": f"{m0:.1f} MiB @ {n0} -> {m1:.1f} MiB @ {n1} (growth / query growth = {ratio:.2f})",
                    "met": bool(ratio <= 1.25)})
    if ours and naive:
        n_big, m_big = ours[-1]
        n_small, m_small = naive[0]
        out.append({"target": f"{n_big}-query step fits where a {n_small}-query straightforward step did",
                    "value": f"{m_big:.1f} MiB vs {m_small:.1f} MiB", "met": bool(m_big <= m_small)})
    steps: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        if r["section"] == "train":
            steps.setdefault((r["backbone"], r["H"], r["W"], r["batch"]), {})[r["precision"]] = r
    for (bb, h, w, bs), by in steps.items():
        if {"fp32", "bf16"} <= by.keys():
            f, b = by["fp32"]["step_s"], by["bf16"]["step_s"]
            picked = "bf16" if by["bf16"].get("auto") else "fp32"
            out.append({"target": f"training step {bb} {w}x{h} b{bs}: fp32 and bf16 side by side, precision=auto "
                                  "trains in the faster",
                        "value": f"fp32 {f:.3f} s, bf16 {b:.3f} s (bf16 x{f / b:.2f}); auto: {picked}",
                        "met": bool((picked == "bf16") == (b < f))})
    prec = {(r["precision"], r["channels_last"]): r for r in rows if r["section"] == "precision"}
    if ("bf16", True) in prec and ("fp32", True) in prec:
        r, f = prec[("bf16", True)], prec[("fp32", True)]
        gain = f["backbone_fwd_bwd_s"] / r["backbone_fwd_bwd_s"]  # bf16 vs fp32, both channels_last (the default)
        auto = r.get("auto_picks")
        out.append({"target": "precision=auto picks the faster of bf16 and fp32 for training (channels_last)",
                    "value": f"auto: {auto}; bf16 x{gain:.2f} fwd+bwd vs fp32 (x{r['speedup_fwd_bwd']:.2f} fwd+bwd, "
                             f"x{r['speedup_fwd']:.2f} fwd vs fp32 NCHW)",
                    "met": bool((auto == "bf16") == (gain > 1.0))})
    ex = [r for r in rows if r["section"] == "extract"]
    if ex:
        r = ex[0]
        txt = (f"x{r['describe_over_fwd']:.3f} (1 + describe / forward), x{r['extract_over_fwd']:.3f} (forward + "
               f"describe in one call), x{r['api_over_fwd']:.3f} (CAPS.extract, given keypoints)")
        out.append({"target": "extraction at keypoints <= 1.1x the dense forward", "value": txt,
                    "met": bool(r["describe_over_fwd"] <= 1.1 and r["extract_over_fwd"] <= 1.1)})
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


_COLUMNS = {
    "train": ["backbone", "W", "H", "batch", "queries", "precision", "auto", "step_s", "backbone_s", "matching_s",
              "matching_frac", "matching_frac_cpu", "step_mem_mb", "backbone_mem_mb", "matching_mem_mb"],
    "precision": ["backbone", "W", "H", "images", "precision", "channels_last", "backbone_fwd_bwd_s", "dense_fwd_s",
                  "backbone_fwd_bwd_cpu_s", "dense_fwd_cpu_s", "speedup_fwd_bwd", "speedup_fwd"],
    "queries": ["impl", "W", "H", "batch", "queries", "matching_s", "matching_mem_mb"],
    "extract": ["backbone", "W", "H", "keypoints", "precision", "sift_s", "dense_fwd_s", "describe_s",
                "fwd_describe_s", "describe_over_fwd", "extract_over_fwd", "api_given_kp_s", "api_over_fwd",
                "api_sift_s", "images_per_s"],
    "mnn": ["n0", "n1", "dim", "mnn_s"],
    "loader": ["workers", "batch", "W", "H", "queries", "pairs_per_s"],
}


def to_markdown(result: dict[str, Any]) -> str:
    """The benchmark result as markdown: machine, one table per section, targets."""
    m, c = result["machine"], result["config"]
    lines = [f"# capslight benchmark: {m['device']} / {c['preset']}", "",
             f"- machine: {m['device_name']} ({m['cpu_count']} CPUs, {m['torch_threads']} torch threads, "
             f"{m['cpu_capability']}), torch {m['torch']}, python {m['python']}",
             f"- load average at start / end: {m.get('loadavg_start')} / {m.get('loadavg_end')}",
             f"- precision {c['precision']}, channels_last {c['channels_last']}, coarse stride "
             f"{c['coarse_stride']}, layer3 blocks {c.get('layer3_blocks') or 'all'}, compile {c['compile']}; "
             f"median of {c['iters']} after {c['warmup']} warm-up; times in seconds, memory in MiB "
             f"({result.get('memory_method')})", ""]
    for sec in SECTIONS:
        rows = [r for r in result["rows"] if r["section"] == sec]
        if not rows:
            continue
        cols = [k for k in _COLUMNS[sec] if any(k in r for r in rows)]
        lines += [f"## {sec}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(_fmt(r.get(k)) for k in cols) + " |" for r in rows]
        lines.append("")
    if result.get("targets"):
        lines += ["## targets", "", "| target | measured | met |", "|---|---|---|"]
        lines += [f"| {t['target']} | {t['value']} | {'yes' if t['met'] else 'no'} |" for t in result["targets"]]
        lines.append("")
    if result.get("errors"):
        lines += ["## errors", ""] + [f"- {k}: {v}" for k, v in result["errors"].items()] + [""]
    return "\n".join(lines)
