"""The sweep table (capslight.training.aggregate) from real results.json files: long form, one row per variant and
descriptor level, SIFT once, deltas against the sweep's baseline, time per step."""

from __future__ import annotations

import json
from pathlib import Path

from capslight.training.aggregate import aggregate


def _job(sweep: Path, name: str, overrides: list[str], caps3: float, coarse3: float, steps=500, train_s=500.0,
         sift3=0.349, **extra):
    d = sweep / name
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    flat = {"caps/mma@1": caps3 / 2, "caps/mma@3": caps3, "caps/mma@5": caps3 * 1.2, "caps/auc@10": 0.05,
            "caps[coarse]/mma@3": coarse3, "sift/mma@1": 0.277, "sift/mma@3": sift3, "sift/mma@5": 0.37,
            "sift/auc@10": 0.215}
    (d / "results.json").write_text(json.dumps({
        "config": {"supervision": {"name": "pose"}, "ablation": {"name": "none"}, "seed": 0},
        "global_step": steps, "train_seconds": train_s, "evaluation": {"flat": flat}, **extra}))


def test_the_table_has_a_row_per_level_deltas_against_none_and_sift_once(tmp_path):
    sweep = tmp_path / "sweep"
    _job(sweep, "none_s0", ["fidelity=none", "trainer.max_steps=500"], 0.148, 0.045)
    _job(sweep, "window_s0", ["fidelity=window", "trainer.max_steps=500"], 0.160, 0.040, train_s=1000.0)
    # a 1500-step job resumed from the 500-step one: the checkpoint path is not part of the variant
    _job(sweep, "none_s0_1500", ["fidelity=none", "trainer.max_steps=500", "ckpt_path=/x/last.ckpt"], 0.2, 0.1,
         steps=1500, train_s=2000.0, resumed_from="/x/last.ckpt", start_step=500)
    # resumed before start_step was recorded, from a checkpoint that is gone: no time per step rather than a wrong one
    _job(sweep, "window_s0_1500", ["fidelity=window", "ckpt_path=/gone/last.ckpt"], 0.2, 0.1, steps=1500,
         resumed_from="/gone/last.ckpt")
    md = aggregate(sweep)
    lines = md.read_text().splitlines()
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    by = {(r[2], r[3], r[5]): r for r in rows}
    assert by[("fidelity=window", "500", "caps")][6:] == ["8.0", "16.0", "19.2", "5.0", "+1.2", "2.00"]
    assert by[("fidelity=window", "500", "caps[coarse]")][10] == "-0.5"
    assert by[("fidelity=none", "500", "caps")][10] == "-"  # the baseline itself
    assert by[("fidelity=none", "1500", "caps")][7] == "20.0"  # its own steps, no delta across run lengths
    assert by[("fidelity=none", "1500", "caps")][10] == "-"
    assert by[("fidelity=none", "1500", "caps")][11] == "2.00"  # 2000 s over the 1000 steps this job ran
    assert by[("fidelity=window", "1500", "caps")][11] == "-"
    sift = [r for r in rows if r[5] == "sift"]
    assert len(sift) == 1 and sift[0][2] == "SIFT (4 jobs)" and sift[0][7] == "34.9"
    assert (sweep / "summary.csv").is_file() and (sweep / "mma_curves.png").is_file()
    assert (sweep / "deltas.png").is_file()


def test_two_sweeps_into_one_table_and_a_bad_folder_is_named(tmp_path):
    import pytest

    from capslight.training.aggregate import main

    _job(tmp_path / "s500", "none_s0", ["lever=none"], 0.15, 0.05)
    _job(tmp_path / "s500", "ema_s0", ["lever=ema"], 0.17, 0.05)
    _job(tmp_path / "s500", "none_s1", ["lever=none", "seed=1"], 0.13, 0.05)  # a second seed of the baseline
    _job(tmp_path / "s1500", "ema_s0", ["lever=ema", "ckpt_path=/a/last.ckpt"], 0.25, 0.1, steps=1500)
    main([f"sweeps=[{tmp_path / 's500'},{tmp_path / 's1500'}]", f"out={tmp_path / 'out'}"])
    rows = [line for line in (tmp_path / "out" / "summary.md").read_text().splitlines() if "| caps |" in line]
    assert [r.split("|")[3].strip() + "@" + r.split("|")[4].strip() for r in rows] == \
        ["lever=none@500", "lever=ema@500", "lever=ema@1500"]
    assert "| 2 | caps | 7.0 ± 0.7 | 14.0 ± 1.4 |" in rows[0]  # the two seeds: mean ± std
    assert "| +3.0 |" in rows[1]  # against the seeds' mean
    assert not list((tmp_path / "s500").glob("summary.*"))  # the sources are left as they were
    with pytest.raises(SystemExit, match="nope: not a folder"):
        main([f"sweeps=[{tmp_path / 's500'},{tmp_path / 'nope'}]"])
    with pytest.raises(SystemExit, match="unknown key 'sweep' \\(did you mean sweeps\\?\\)"):
        main([f"sweep={tmp_path / 's500'}"])
    with pytest.raises(SystemExit, match="write out=..."):  # one command style: no flags
        main([f"sweeps={tmp_path / 's500'}", "--out", str(tmp_path / "o")])


def test_the_compact_table_has_one_row_per_variant_and_length(tmp_path):
    sweep = tmp_path / "sweep"
    _job(sweep, "none_s0", ["lever=none"], 0.15, 0.05)
    _job(sweep, "none_s1", ["lever=none", "seed=1"], 0.13, 0.07)
    _job(sweep, "stride8_s0", ["lever=stride8"], 0.20, 0.10, train_s=850.0)
    _job(sweep, "stride8_1500", ["lever=stride8", "ckpt_path=/a/last.ckpt"], 0.25, 0.12, steps=1500)
    aggregate(sweep)
    rows = [[c.strip() for c in line.strip("|").split("|")]
            for line in (sweep / "summary_compact.md").read_text().splitlines()[2:]]
    assert [r[:3] for r in rows] == [["lever=none", "500", "2"], ["lever=stride8", "500", "1"],
                                     ["lever=stride8", "1500", "1"], ["SIFT (same pairs and keypoints)", "-", "-"]]
    # MMA@1/3/5, AUC@10, delta against the two seeds' mean (14.0), coarse 10.0 against 6.0, no fine rows, s/step
    assert rows[1][3:] == ["10.0", "20.0", "24.0", "5.0", "+6.0", "10.0 (+4.0)", "- (-)", "1.70"]
    assert rows[0][4] == "14.0 ± 1.4" and rows[0][7] == "-"
    assert rows[2][7] == "-"  # no 1500-step baseline: no delta
    assert rows[3][3:7] == ["27.7", "34.9", "37.0", "21.5"]


def test_deltas_against_a_named_baseline_from_another_sweep(tmp_path):
    """The lever table takes its baseline from the fidelity sweep's `none` jobs (the same config): baseline= names
    that variant; a name that is no variant is refused, listing the variants."""
    import pytest

    from capslight.training.aggregate import main

    _job(tmp_path / "fid", "none_s0", ["fidelity=none", "experiment=fidelity"], 0.18, 0.05)
    _job(tmp_path / "lev", "ema_s0", ["lever=ema", "experiment=levers"], 0.20, 0.05)
    main([f"sweeps=[{tmp_path / 'fid'},{tmp_path / 'lev'}]", f"out={tmp_path / 'out'}",
          "baseline='fidelity=none experiment=fidelity'"])
    rows = (tmp_path / "out" / "summary_compact.md").read_text().splitlines()
    assert rows[2].startswith("| fidelity=none experiment=fidelity | 500 | 1 |")  # the baseline first
    assert rows[3].startswith("| lever=ema experiment=levers | 500 | 1 |") and "| +2.0 |" in rows[3]
    with pytest.raises(SystemExit, match="is none of the variants"):
        main([f"sweeps={tmp_path / 'lev'}", f"out={tmp_path / 'out2'}", "baseline='lever=none'"])


def test_a_research_sweeps_none_job_is_the_baseline(tmp_path):
    """A sweep run as research=levers (jobs research/lever=<name>) takes its deltas against research/lever=none, as
    the recorded sweeps (jobs lever=<name>, above) take theirs against lever=none."""
    sweep = tmp_path / "sweep"
    _job(sweep, "0_none_s0", ["research=levers", "research/lever=none"], 0.15, 0.05)
    _job(sweep, "1_ema_s0", ["research=levers", "research/lever=ema"], 0.17, 0.05)
    aggregate(sweep)
    rows = [[c.strip() for c in line.strip("|").split("|")]
            for line in (sweep / "summary_compact.md").read_text().splitlines()[2:]]
    assert [r[:3] for r in rows[:2]] == [["research/lever=none", "500", "1"], ["research/lever=ema", "500", "1"]]
    assert rows[0][7] == "-" and rows[1][7] == "+2.0"
