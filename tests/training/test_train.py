"""Training end to end on a tiny embedded dataset: every experiment/ablation/supervision, resume, signals,
W&B offline, multirun aggregation, non-finite losses."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from capslight.config import register_configs
from tests.conftest import CONF_DIR, REPO_ROOT

register_configs()

# Small enough for 2 CPU cores: a handful of steps at 96x128 with 32 queries.
TINY = [
    "data.image_size=[96,128]",
    "data.num_queries=32",
    "data.batch_size=2",
    "data.num_workers=0",
    "model.channels_last=false",
    "trainer.limit_val_batches=1",
    "trainer.enable_progress_bar=false",
    "logger=csv",
    "evaluation.max_pairs=2",
    "evaluation.num_keypoints=128",
    "evaluation.curve_pairs=2",
    "evaluation.curve_num_keypoints=128",
]


def _cfg(tmp: Path, data_root: Path, overrides: list[str]):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train",
                       overrides=[f"paths.output_dir={tmp}", f"data.root={data_root}", *TINY, *overrides])


def _train(tmp, data_root, overrides):
    from capslight.training.train import train

    return train(_cfg(tmp, data_root, overrides))


def _paper_overrides(name):
    # The machine has no GPU and no ImageNet weights: run the experiment's structure on what it has.
    if name == "caps_paper":
        return ["model.backbone.weights=null", "trainer.accelerator=cpu", "trainer.precision=32-true",
                "data.num_workers=0", "data.batch_size=2", "data.max_rotation_deg=null"]
    if name == "real":  # the tiny split stands in for the corpus; the embedded data is not built here
        return ["data.extra_train_shards=[]", "evaluation.curve_shards=null"]
    return []


EXPERIMENTS = sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml"))
ABLATIONS = sorted(p.stem for p in (CONF_DIR / "ablation").glob("*.yaml"))
SUPERVISIONS = sorted(p.stem for p in (CONF_DIR / "supervision").glob("*.yaml"))


def _expected_terms(override: str) -> set[str]:
    """The loss terms a run of ``override`` must log (what the supervision yaml and the ablation say)."""
    from capslight.losses import build_loss

    cfg = _cfg(Path("/tmp/unused"), Path("/tmp/unused"), [override])
    return set(build_loss(cfg.supervision, drop_terms=cfg.ablation.drop_terms).terms)


@pytest.mark.parametrize(
    "override",
    [f"experiment={e}" for e in EXPERIMENTS] + [f"ablation={a}" for a in ABLATIONS]
    + [f"supervision={s}" for s in SUPERVISIONS],
)
def test_fast_dev_run(tmp_path, tiny_synth, override):
    extra = _paper_overrides(override.split("=")[1]) if override.startswith("experiment=") else []
    res = _train(tmp_path, tiny_synth, [override, "trainer.fast_dev_run=true", *TINY, *extra])
    assert res["global_step"] == 1
    m = res["train_metrics"]
    assert "train/total" in m and torch.isfinite(torch.tensor(m["train/total"]))
    # exactly the terms of the config reach the loss (the name selects nothing; an ablation drops its term)
    terms = _expected_terms(override) if not override.startswith("experiment=") else {"epipolar", "cycle"}
    assert {k.split("/")[-1] for k in m if k.startswith("train/fine/")} == terms
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["global_step"] == 1 and saved["partial"] is False and saved["resumed_from"] is None
    assert saved["start_step"] == 0
    # which shards the run read, split by split (the 8 pairs of each tiny split)
    train_shards = [str(p) for p in sorted((tiny_synth / "train").glob("*.h5"))]
    assert saved["data"]["train"] == {"pairs": 8, "shards": train_shards}
    assert saved["data"]["val"]["pairs"] == 8


def test_a_short_run_learns_and_saves_the_final_state(tmp_path, tiny_synth):
    """12 steps (3 passes over the 4 batches of tiny_synth) at a high learning rate: the loss of the last pass is
    below the first's, every reported metric is finite, and last.ckpt is the final step (Lightning's save_last
    with a monitor would leave it at the best validation, step 4 or 8 here)."""
    import csv

    from capslight import CAPS

    res = _train(tmp_path, tiny_synth, ["trainer.max_steps=10", "trainer.val_check_interval=4", "optim.lr=1e-3",
                                        "trainer.log_every_n_steps=1", "trainer.precision=32-true",
                                        "data.augment=false"])
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["global_step"] == 10 and saved["partial"] is False and saved["precision"] == "32-true"
    flat = saved["evaluation"]["flat"]
    assert {"caps/mma@3", "sift/mma@3"} <= set(flat)
    assert all(math.isfinite(v) for v in flat.values()) and 0 <= flat["caps/mma@3"] <= 100
    assert all(math.isfinite(v) for v in saved["train_metrics"].values())
    rows = list(csv.DictReader(open(tmp_path / "csv/metrics.csv")))
    total = {int(r["step"]): float(r["train/total"]) for r in rows if r.get("train/total")}
    assert sorted(total) == list(range(10))
    first, last = sum(total[s] for s in range(4)) / 4, sum(total[s] for s in range(6, 10)) / 4
    assert last < 0.9 * first, total
    ck = torch.load(tmp_path / "checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert ck["global_step"] == 10
    (best,) = (tmp_path / "checkpoints").glob("best-*.ckpt")
    assert res["best_checkpoint"] == str(best) and best.name in ("best-4.ckpt", "best-8.ckpt")
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == [best.name, "last.ckpt"]
    # the evaluation scored the best checkpoint (evaluation.checkpoint=best, the default) and its table says so
    assert saved["evaluated_checkpoint"] == str(best)
    assert f"scored: checkpoint {best.name} of step {best.stem.split('-')[1]})" in (tmp_path / "results.md").read_text()
    # the README's CAPS.from_checkpoint(".../last.ckpt") gets the final weights
    caps = CAPS.from_checkpoint(tmp_path / "checkpoints/last.ckpt", device="cpu")
    final = {k[len("net."):]: v for k, v in ck["state_dict"].items() if k.startswith("net.")}
    got = caps.net.state_dict()
    assert final.keys() == got.keys() and all(torch.equal(final[k], got[k].cpu()) for k in final)
    best_sd = torch.load(best, map_location="cpu", weights_only=True)["state_dict"]
    assert any(not torch.equal(best_sd[k], ck["state_dict"][k]) for k in best_sd if "weight" in k)
    # the learning curve: a point at step 0, every validation interval and the end, SIFT once, in every logger
    curve = saved["learning_curve"]
    assert [p["step"] for p in curve["points"]] == [0, 4, 8, 10]
    png = tmp_path / "learning_curve.png"
    assert png.stat().st_size > 0 and curve["png"] == str(png)
    assert curve["points"][0]["fine_window_hit"] is None and 0 <= curve["points"][-1]["fine_window_hit"] <= 1
    assert _csv_steps(tmp_path, "curve/caps_mma@3") == {p["step"]: pytest.approx(p["caps"]["mma@3"])
                                                         for p in curve["points"]}
    sift = _csv_steps(tmp_path, "curve/sift_mma@3")
    assert sorted(sift) == [0, 4, 8, 10] and set(sift.values()) == {float(curve["sift"]["mma@3"])}
    hits = _csv_steps(tmp_path, "train/fine_window_hit")
    assert sorted(hits) == list(range(10)) and all(0 <= h <= 1 for h in hits.values())
    val_hits = _csv_steps(tmp_path, "val/fine_window_hit")  # (Lightning logs the step-4 validation at step 3)
    assert len(val_hits) == 2 and all(0 <= h <= 1 for h in val_hits.values())
    # the curve's point is the evaluation protocol of the post-training evaluation on the val pairs
    from capslight.benchmarks.shard_pairs import evaluate_shards
    from capslight.features.caps_method import CapsMethod

    direct = evaluate_shards(sorted((tiny_synth / "val").glob("*.h5")), {"caps": CapsMethod(caps=caps)},
                             max_pairs=2, num_keypoints=128, thresholds=(1, 3, 5), progress=False)
    assert direct["methods"]["caps"]["mma"] == pytest.approx([curve["points"][-1]["caps"][f"mma@{t}"]
                                                              for t in (1, 3, 5)])


def test_evaluation_of_the_last_checkpoint_scores_the_final_weights(tmp_path, tiny_synth, capsys):
    """evaluation.checkpoint=last: the post-training table is the final step's network, not the best validation's
    (equal to scoring last.ckpt directly), and results.json and the table say which was scored."""
    from capslight.benchmarks.shard_pairs import evaluate_shards
    from capslight.features.caps import CAPS
    from capslight.features.caps_method import CapsMethod

    res = _train(tmp_path, tiny_synth, ["trainer.max_steps=6", "trainer.val_check_interval=2", "optim.lr=1e-3",
                                        "trainer.precision=32-true", "evaluation.checkpoint=last",
                                        "evaluation.per_level=false", "evaluation.curve_every_n_steps=0"])
    last = tmp_path / "checkpoints/last.ckpt"
    assert res["evaluated_checkpoint"] == str(last) and res["best_checkpoint"] != str(last)
    assert "scored: checkpoint last.ckpt of step 6)" in (tmp_path / "results.md").read_text()
    assert f"[capslight] scored:        {last} (evaluation.checkpoint)" in capsys.readouterr().out
    direct = evaluate_shards(sorted((tiny_synth / "test").glob("*.h5")),
                             {"caps": CapsMethod(caps=CAPS.from_checkpoint(last, device="cpu"))},
                             max_pairs=2, num_keypoints=128, thresholds=(1, 3, 5), progress=False)
    assert direct["methods"]["caps"]["mma"] == pytest.approx(
        [res["evaluation"]["flat"][f"caps/mma@{t}"] for t in (1, 3, 5)])
    with pytest.raises(ValueError, match=re.escape("evaluation.checkpoint='final' is not one of best|last")):
        _train(tmp_path / "bad", tiny_synth, ["evaluation.checkpoint=final"])


def test_a_run_without_validation_names_no_best_checkpoint_and_scores_the_last(tmp_path, tiny_synth, caplog):
    """No validation step (val_check_interval beyond max_steps): the monitor never chose a checkpoint, so there is
    no best one; results.json says so, the evaluation scores last.ckpt, and last.ckpt is the only file (no
    duplicate last-v1.ckpt passing for the best)."""
    res = _train(tmp_path, tiny_synth, ["trainer.max_steps=2", "trainer.val_check_interval=100",
                                        "evaluation.per_level=false", "evaluation.curve_every_n_steps=0"])
    last = tmp_path / "checkpoints/last.ckpt"
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["last.ckpt"]
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["best_checkpoint"] is None and saved["last_checkpoint"] == str(last)
    assert "no best checkpoint: val/epipolar_px was never logged (no validation ran)" in saved["best_checkpoint_note"]
    assert saved["best_checkpoint_note"] in caplog.text
    assert saved["evaluated_checkpoint"] == str(last) and res["global_step"] == 2
    assert "scored: checkpoint last.ckpt of step 2)" in (tmp_path / "results.md").read_text()


def test_evaluation_has_coarse_and_fine_rows_by_default(tmp_path, tiny_synth):
    res = _train(tmp_path, tiny_synth, ["trainer.max_steps=1", "trainer.val_check_interval=1"])
    table = (tmp_path / "results.md").read_text()
    for row in ("| caps |", "| caps[coarse] |", "| caps[fine] |", "| sift |"):
        assert row in table, table
    ev = json.loads((tmp_path / "evaluation.json").read_text())
    assert set(ev["methods"]) == {"caps", "caps[coarse]", "caps[fine]", "sift"}
    assert res["global_step"] == 1
    # the default trainer.precision=auto reached Lightning resolved for this machine, and results.json says which
    from capslight.training.precision import isa_cap_without_bf16, resolve_precision

    assert res["precision"] == resolve_precision("auto", "cpu")[0] in ("32-true", "bf16-mixed")
    assert res["precision_reason"] == resolve_precision("auto", "cpu")[1]
    assert res["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert res["cpu_isa_cap"] == isa_cap_without_bf16()  # None unless the test runs under ONEDNN_MAX_CPU_ISA & co.
    # the rows come from slicing one forward's descriptor: they equal extracting each level on its own; and the run
    # trained at TINY's 96x128 while the shards store 240x320, so equality with this direct evaluation of the stored
    # images is also what make train's 192x256 recipe relies on: the test split is scored at its stored size
    from capslight.benchmarks.shard_pairs import evaluate_shards
    from capslight.features.caps import CAPS
    from capslight.features.caps_method import CapsMethod

    (ckpt,) = (tmp_path / "checkpoints").glob("best-*.ckpt")
    caps = CAPS.from_checkpoint(ckpt, device="cpu")

    direct = evaluate_shards(sorted((tiny_synth / "test").glob("*.h5")),
                             {f"caps[{lv}]": CapsMethod(caps=caps, levels=[lv]) for lv in ("coarse", "fine")},
                             max_pairs=2,
                             num_keypoints=128, thresholds=ev["thresholds"], progress=False)
    for name, r in direct["methods"].items():
        assert r["mma"] == pytest.approx(ev["methods"][name]["mma"]), name
        assert r["num_matches"] == ev["methods"][name]["num_matches"], name


def _weights(ckpt):
    return torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]


def _csv_steps(run: Path, key: str = "train/total") -> dict[int, float]:
    import csv

    with open(run / "csv/metrics.csv", newline="") as f:
        return {int(r["step"]): float(r[key]) for r in csv.DictReader(f) if r.get(key)}


def test_resume_matches_uninterrupted_run(tmp_path, tiny_synth):
    common = ["trainer.precision=32-true", "trainer.val_check_interval=100", "evaluation.enabled=false",
              "callbacks.every_n_train_steps=1", "data.augment=true", "seed=7", "trainer.log_every_n_steps=1"]
    a = _train(tmp_path / "a", tiny_synth, [*common, "trainer.max_steps=6"])
    _train(tmp_path / "b", tiny_synth, [*common, "trainer.max_steps=3"])  # 3 of 4 batches of the first epoch
    b_results = (tmp_path / "b/results.json").read_bytes()
    ck = tmp_path / "b/checkpoints/last.ckpt"
    b2 = _train(tmp_path / "b2", tiny_synth, [*common, "trainer.max_steps=6", f"ckpt_path={ck}"])
    assert a["global_step"] == b2["global_step"] == 6
    wa, wb = _weights(tmp_path / "a/checkpoints/last.ckpt"), _weights(tmp_path / "b2/checkpoints/last.ckpt")
    assert wa.keys() == wb.keys()
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=1e-6, msg=k)
    # the resumed run has its own folder, says where it came from, and keeps the whole metric history
    assert (tmp_path / "b/results.json").read_bytes() == b_results
    assert json.loads((tmp_path / "b2/results.json").read_text())["resumed_from"] == str(ck)
    ha, hb = _csv_steps(tmp_path / "a"), _csv_steps(tmp_path / "b2")
    assert sorted(hb) == sorted(ha) == list(range(6))
    for step in ha:
        assert hb[step] == pytest.approx(ha[step], rel=1e-5, abs=1e-6), step
    assert sorted(_csv_steps(tmp_path / "b")) == [0, 1, 2]  # the old run's history is left as it was
    # And a different seed really gives different weights (the comparison above can fail).
    c = _train(tmp_path / "c", tiny_synth, [*common[:-2], "seed=8", "trainer.max_steps=6"])
    assert c["global_step"] == 6
    wc = _weights(tmp_path / "c/checkpoints/last.ckpt")
    assert any(not torch.equal(wa[k], wc[k]) for k in wa if wa[k].is_floating_point())


def test_levers_on_resume_bit_identically_and_the_checkpoint_holds_the_ema(tmp_path, tiny_synth):
    """EMA + warm-up/cosine + window curriculum: 6 steps equal 3 steps + a resume of 3 (the EMA, the trained
    weights and the EMA's update count travel in the checkpoint); the checkpoint's net.* are the EMA, what
    CAPS.from_checkpoint loads; the logged lr is the closed form."""
    from capslight import CAPS
    from capslight.training.levers import lr_factor

    common = ["trainer.precision=32-true", "trainer.val_check_interval=100", "callbacks.every_n_train_steps=1",
              "trainer.log_every_n_steps=1", "optim.lr=1e-3", "optim.ema_decay=0.9", "optim.schedule=cosine",
              "optim.warmup_steps=2", "curriculum.window_frac_start=0.5", "curriculum.steps=4",
              "evaluation.enabled=false", "trainer.max_steps=6"]
    _train(tmp_path / "a", tiny_synth, common)
    # stopped after the first epoch (4 batches), with the same max_steps: the cosine has the same horizon
    assert _train(tmp_path / "b", tiny_synth, [*common, "trainer.max_epochs=1"])["global_step"] == 4
    b_ckpt = tmp_path / "b/checkpoints/last.ckpt"
    _train(tmp_path / "b2", tiny_synth, [*common, f"ckpt_path={b_ckpt}"])
    a = torch.load(tmp_path / "a/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    b = torch.load(tmp_path / "b2/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert a["state_dict"].keys() == b["state_dict"].keys() and a["ema_updates"] == b["ema_updates"] == 6
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k
    sd = a["state_dict"]
    net = {k for k in sd if k.startswith("net.")}
    assert {"train_" + k for k in net} == {k for k in sd if k.startswith("train_net.")} and not any(
        k.startswith("ema_net.") for k in sd)
    assert any(not torch.equal(sd[k], sd["train_" + k]) for k in net if sd[k].is_floating_point())
    caps = CAPS.from_checkpoint(tmp_path / "a/checkpoints/last.ckpt", device="cpu")
    got = caps.net.state_dict()
    assert all(torch.equal(sd["net." + k], v) for k, v in got.items())
    o = _cfg(tmp_path / "x", tiny_synth, common).optim
    lrs = _csv_steps(tmp_path / "a", "lr-Adam")
    assert lrs == {s: pytest.approx(1e-3 * lr_factor(s, o, 6), rel=1e-6, abs=1e-12) for s in range(6)}
    assert _csv_steps(tmp_path / "b2", "lr-Adam") == pytest.approx(lrs)
    # a resume that lengthens the run follows the cosine of its own max_steps from the first resumed step
    _train(tmp_path / "b3", tiny_synth, [*common, "trainer.max_steps=8", f"ckpt_path={b_ckpt}"])
    lr8 = _csv_steps(tmp_path / "b3", "lr-Adam")
    assert {s: lr8[s] for s in (4, 5, 6, 7)} == {s: pytest.approx(1e-3 * lr_factor(s, o, 8), rel=1e-6)
                                                 for s in (4, 5, 6, 7)}
    # a run without the EMA refuses to resume the EMA checkpoint (it would silently drop the average)
    with pytest.raises(ValueError, match="optim.ema_decay=null"):
        _train(tmp_path / "c", tiny_synth, [*common, "optim.ema_decay=null", "resume_allow_config_change=[optim]",
                                            f"ckpt_path={b_ckpt}"])


def test_the_input_norm_switch_inside_a_run_is_the_resume_that_changes_the_input(tmp_path, tiny_synth):
    """curriculum.input_norm_to: 6 steps switching to the instance input at step 3 equal 3 steps on the paper's
    input + a resume of 3 with model.input_norm=instance (the fine-tune form of the switch), bit for bit, EMA
    included; the checkpoints say which input their network reads; a resume continues on the second input; the
    post-training evaluation reads a checkpoint from before the switch with its own input."""
    from capslight import CAPS
    from capslight.training.evaluate import _load_best_into
    from capslight.training.module import CAPSModule
    from capslight.training.resume import ResumeConfigError

    common = ["trainer.precision=32-true", "trainer.val_check_interval=100", "trainer.log_every_n_steps=1",
              "optim.lr=1e-3", "optim.ema_decay=0.9", "evaluation.enabled=false"]
    switch = ["curriculum.input_norm_to=instance", "curriculum.input_norm_switch_step=3"]
    a = _train(tmp_path / "a", tiny_synth, [*common, *switch, "trainer.max_steps=6"])
    assert a["input_norm_switch"] == {"step": 3, "from": "imagenet", "to": "instance"}
    _train(tmp_path / "b", tiny_synth, [*common, "trainer.max_steps=3"])
    b_ckpt = tmp_path / "b/checkpoints/last.ckpt"
    _train(tmp_path / "b2", tiny_synth, [*common, "trainer.max_steps=6", "model.input_norm=instance",
                                         f"ckpt_path={b_ckpt}", "resume_allow_config_change=[model.input_norm]"])
    ca = torch.load(tmp_path / "a/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    cb = torch.load(tmp_path / "b2/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert ca["state_dict"].keys() == cb["state_dict"].keys()
    for k in ca["state_dict"]:
        assert torch.equal(ca["state_dict"][k], cb["state_dict"][k]), k
    # the last checkpoint stores the input its network reads, and the switch for a resume
    assert ca["hyper_parameters"]["cfg"]["model"]["input_norm"] == "instance"
    assert ca["capslight_input_norm_switch"] == {"step": 3, "from": "imagenet", "to": "instance"}
    assert CAPS.from_checkpoint(tmp_path / "a/checkpoints/last.ckpt", device="cpu").net.input_norm == "instance"
    # resumed with the same config (model.input_norm=imagenet + the switch): on the instance input from its step 6
    c = _train(tmp_path / "c", tiny_synth, [*common, *switch, "trainer.max_steps=7",
                                            f"ckpt_path={tmp_path / 'a/checkpoints/last.ckpt'}"])
    assert c["global_step"] == 7 and c["input_norm_switch"]["step"] == 3
    cc = torch.load(tmp_path / "c/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert cc["hyper_parameters"]["cfg"]["model"]["input_norm"] == "instance"
    # without the switch in its config the same resume would train another input: refused, naming the keys
    with pytest.raises(ResumeConfigError, match="model.input_norm: 'instance' -> 'imagenet'"):
        _train(tmp_path / "d", tiny_synth, [*common, "trainer.max_steps=7",
                                            f"ckpt_path={tmp_path / 'a/checkpoints/last.ckpt'}"])
    # a best checkpoint from before the switch is evaluated on the input it was trained on
    m = CAPSModule(_cfg(tmp_path / "e", tiny_synth, [*common, *switch, "trainer.max_steps=6"]))
    m.set_input_norm("instance")
    _load_best_into(m, str(b_ckpt))
    assert m.net.input_norm == "imagenet" and m.hparams["cfg"]["model"]["input_norm"] == "imagenet"


def test_resume_refuses_a_changed_config_and_never_writes_into_another_run(tmp_path, tiny_synth):
    from capslight.training.resume import ResumeConfigError, RunDirError

    common = ["trainer.max_steps=2", "evaluation.enabled=false", "trainer.val_check_interval=2",
              "trainer.log_every_n_steps=1"]
    runs = tmp_path / "runs"
    _train(runs / "first", tiny_synth, common)
    before = {p.name: p.read_bytes() for p in [runs / "first/results.json", runs / "first/csv/metrics.csv",
                                                runs / "first/csv/hparams.yaml"]}
    changed = ["supervision=gt_l2", "data.num_queries=48", "ckpt_path=last", "trainer.max_steps=3"]
    with pytest.raises(ResumeConfigError) as e:
        _train(runs / "second", tiny_synth, [*common, *changed])
    msg = str(e.value)
    assert str(runs / "first/checkpoints/last.ckpt") in msg
    assert "data.num_queries: 32 -> 48" in msg and "supervision.terms.gt_l2: None -> 1.0" in msg
    assert "supervision.terms.epipolar: 1.0 -> None" in msg and "trainer.max_steps" not in msg
    assert not (runs / "second").exists()
    # resuming into the checkpoint's own folder (or any folder holding a run) is refused too
    with pytest.raises(RunDirError, match=r"already holds a run \(results\.json, checkpoints, csv"):
        _train(runs / "first", tiny_synth, [*common, "ckpt_path=last", "trainer.max_steps=3"])
    # an explicit override resumes, into its own folder, and records where it came from
    res = _train(runs / "second", tiny_synth, [*common, *changed,
                                               "resume_allow_config_change=[supervision,data.num_queries]"])
    assert res["global_step"] == 3 and res["resumed_from"] == str(runs / "first/checkpoints/last.ckpt")
    assert res["start_step"] == 2  # train_seconds covers steps 2..3 (the sweep table's time per step)
    assert json.loads((runs / "second/results.json").read_text())["config"]["supervision"]["name"] == "gt_l2"
    assert {p.name: p.read_bytes() for p in [runs / "first/results.json", runs / "first/csv/metrics.csv",
                                              runs / "first/csv/hparams.yaml"]} == before
    assert sorted(_csv_steps(runs / "second")) == [0, 1, 2]
    # A checkpoint from before a key was added to the schema (doctored: data.extra_train_shards removed from its
    # stored config) resumes when the key is at its default, and is refused at any other value, naming it.
    ck = torch.load(runs / "first/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    del ck["hyper_parameters"]["cfg"]["data"]["extra_train_shards"]
    torch.save(ck, tmp_path / "older.ckpt")
    res = _train(runs / "third", tiny_synth, [*common, f"ckpt_path={tmp_path / 'older.ckpt'}", "trainer.max_steps=3"])
    assert res["global_step"] == 3
    extra = f"data.extra_train_shards=[{tiny_synth / 'val' / '*.h5'}]"
    with pytest.raises(ResumeConfigError, match=r"1 key\(s\):\n  data\.extra_train_shards: '<absent>' -> \["):
        _train(runs / "fourth", tiny_synth, [*common, f"ckpt_path={tmp_path / 'older.ckpt'}", "trainer.max_steps=3",
                                              extra])


def test_resume_refuses_data_rebuilt_with_other_content(tmp_path, tiny_synth):
    """data.root rebuilt with another seed, same config: the checkpoint's data fingerprint (also in results.json)
    differs, so the resume is refused, naming data.root and both fingerprints, before anything is written. The same
    content moved elsewhere resumes (the fingerprint is of content, not of paths); an explicit allowance resumes on
    the other data and records its fingerprint."""
    import shutil

    from capslight.data.synth import build_synth_dataset
    from capslight.training.resume import DATA_FINGERPRINT_KEY, ResumeConfigError

    root = tmp_path / "data"
    shutil.copytree(tiny_synth, root)
    common = ["trainer.val_check_interval=100", "evaluation.enabled=false", f"data.root={root}"]
    first = _train(tmp_path / "first", tiny_synth, [*common, "trainer.max_steps=2"])
    fp = first["data_fingerprint"]
    assert set(fp) == {"train", "val"} and fp["train"] != fp["val"]
    assert json.loads((tmp_path / "first/results.json").read_text())["data_fingerprint"] == fp
    ck = tmp_path / "first/checkpoints/last.ckpt"
    assert torch.load(ck, map_location="cpu", weights_only=True)[DATA_FINGERPRINT_KEY] == fp
    shutil.rmtree(root)
    build_synth_dataset(root, seed=1, splits={"train": 4, "val": 2, "test": 2}, progress=False)
    resume = [*common, "trainer.max_steps=3", f"ckpt_path={ck}"]
    with pytest.raises(ResumeConfigError) as e:
        _train(tmp_path / "second", tiny_synth, resume)
    msg = str(e.value)
    assert f"ckpt_path={ck}: data.root={root} does not hold the data the checkpoint's run trained on" in msg
    assert f"train: {fp['train']} -> " in msg and f"val: {fp['val']} -> " in msg
    assert "resume_allow_config_change=[data.fingerprint]" in msg
    assert not (tmp_path / "second").exists()
    # the same content elsewhere (data.root and the globs under it allowed to change): the same fingerprints
    moved = _train(tmp_path / "third", tiny_synth, [*resume, f"data.root={tiny_synth}",
                                                    "resume_allow_config_change=[data.root,data.train_shards,data.val_shards,data.test_shards]"])
    assert moved["global_step"] == 3 and moved["data_fingerprint"] == fp
    allowed = _train(tmp_path / "fourth", tiny_synth, [*resume, "resume_allow_config_change=[data.fingerprint]"])
    assert allowed["global_step"] == 3 and allowed["data_fingerprint"]["train"] != fp["train"]
    assert torch.load(tmp_path / "fourth/checkpoints/last.ckpt", map_location="cpu",
                      weights_only=True)[DATA_FINGERPRINT_KEY] == allowed["data_fingerprint"]


def test_a_resumed_run_keeps_the_best_checkpoint_from_before_the_resume(tmp_path, tiny_synth):
    """Lightning's ModelCheckpoint restarts its best in a resumed run's new folder; the run's best (what its
    evaluation scores) stays the best over the whole history, also after a resume of the resume, and a best that
    is gone from disk is said, not silently replaced. The first run's score is made unbeatable in its checkpoint
    (a real run reaches this whenever its best was before the resume)."""
    from capslight.training.resume import BEST_BEFORE_RESUME_KEY

    common = ["trainer.val_check_interval=2", "trainer.log_every_n_steps=1", "evaluation.enabled=false"]
    first = _train(tmp_path / "first", tiny_synth, [*common, "trainer.max_steps=2"])
    first_best = first["best_checkpoint"]
    assert Path(first_best).name == "best-2.ckpt"
    ck_path = tmp_path / "first/checkpoints/last.ckpt"
    ck = torch.load(ck_path, map_location="cpu", weights_only=True)
    (key,) = [k for k in ck["callbacks"] if k.startswith("ModelCheckpoint")]
    ck["callbacks"][key]["best_model_score"] = torch.tensor(1e-6)  # val/epipolar_px, mode min
    torch.save(ck, ck_path)
    second = _train(tmp_path / "second", tiny_synth, [*common, "trainer.max_steps=4", f"ckpt_path={ck_path}"])
    assert second["global_step"] == 4 and (tmp_path / "second/checkpoints/best-4.ckpt").is_file()
    assert second["best_checkpoint"] == first_best and "from before the resume" in second["best_checkpoint_note"]
    second_ckpt = torch.load(tmp_path / "second/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert second_ckpt[BEST_BEFORE_RESUME_KEY] == [
        {"score": pytest.approx(1e-6), "path": first_best, "monitor": "val/epipolar_px"}]
    (key,) = [k for k in second_ckpt["callbacks"] if k.startswith("ModelCheckpoint")]
    # a resume of the resume: the best of the first run still wins, carried by the second's checkpoint
    third_args = [*common, "trainer.max_steps=6", f"ckpt_path={tmp_path / 'second/checkpoints/last.ckpt'}"]
    assert _train(tmp_path / "third", tiny_synth, third_args)["best_checkpoint"] == first_best
    # the first run's best gone from disk: the next best before the resume that is still there (the second run's,
    # made unbeatable by the segment too) is evaluated, and results.json says why
    Path(first_best).unlink()
    second_best = str(tmp_path / "second/checkpoints/best-4.ckpt")
    assert second_ckpt["callbacks"][key]["best_model_path"] == second_best
    second_ckpt["callbacks"][key]["best_model_score"] = torch.tensor(2e-6)
    torch.save(second_ckpt, tmp_path / "second/checkpoints/last.ckpt")
    fourth = _train(tmp_path / "fourth", tiny_synth, third_args)
    assert fourth["best_checkpoint"] == second_best
    note = json.loads((tmp_path / "fourth/results.json").read_text())["best_checkpoint_note"]
    assert "from before the resume" in note and second_best in note and f"no longer on disk: {first_best}" in note
    # both gone: the best since the resume, with the reason
    Path(second_best).unlink()
    fifth = _train(tmp_path / "fifth", tiny_synth, third_args)
    assert fifth["best_checkpoint"] == str(tmp_path / "fifth/checkpoints/best-6.ckpt")
    assert first_best in fifth["best_checkpoint_note"] and second_best in fifth["best_checkpoint_note"]
    # without a resume nothing changes: the run's own best, no note
    assert "best_checkpoint_note" not in first


def test_init_from_reads_a_stored_config_as_data_never_resolving_it(tmp_path, tiny_synth, monkeypatch, caplog):
    """A checkpoint's stored model config is data: an interpolation written into it (``${oc.env:VAR}``) is that
    string, refused as a value where it is no valid one, so no environment variable's value reaches the run's
    config, its results or its log (with VAR a valid input_norm the run trained on the variable's value)."""
    _train(tmp_path / "a", tiny_synth, ["trainer.max_steps=1", "trainer.val_check_interval=1",
                                        "evaluation.enabled=false"])
    ck = torch.load(tmp_path / "a/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    ck["hyper_parameters"]["cfg"]["model"]["input_norm"] = "${oc.env:CAPSLIGHT_TEST_SECRET}"
    torch.save(ck, tmp_path / "doctored.ckpt")
    for value in ("instance", "s3cr3t-token"):
        monkeypatch.setenv("CAPSLIGHT_TEST_SECRET", value)
        caplog.clear()
        with pytest.raises(ValueError, match=re.escape(
                "model.input_norm='${oc.env:CAPSLIGHT_TEST_SECRET}' is not one of imagenet|instance")) as e:
            _train(tmp_path / f"b-{value}", tiny_synth, ["trainer.max_steps=1", "evaluation.enabled=false",
                                                         f"init_from={tmp_path / 'doctored.ckpt'}"])
        assert "s3cr3t" not in str(e.value) and "s3cr3t" not in caplog.text
        assert "model.input_norm: 'imagenet' -> '${oc.env:CAPSLIGHT_TEST_SECRET}'" in caplog.text
        assert not (tmp_path / f"b-{value}" / "results.json").exists()


def test_checkpoint_errors_name_the_file_and_a_pickle_never_runs(tmp_path, tiny_synth, monkeypatch):
    import pickle

    from capslight.training.resume import CheckpointError

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    bad = tmp_path / "evil.ckpt"
    torch.save({"state_dict": {}, "x": Evil()}, bad, pickle_protocol=pickle.DEFAULT_PROTOCOL)
    monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")  # torch's default alone would run it
    with pytest.raises(CheckpointError, match=rf"ckpt_path={bad}: refused: not a weights-only checkpoint"):
        _train(tmp_path / "r1", tiny_synth, [f"ckpt_path={bad}", "evaluation.enabled=false"])
    assert not marker.exists()
    empty = tmp_path / "empty.ckpt"
    empty.write_bytes(b"")
    with pytest.raises(CheckpointError, match=rf"ckpt_path={empty}: the file is empty"):
        _train(tmp_path / "r2", tiny_synth, [f"ckpt_path={empty}"])
    cut = tmp_path / "cut.ckpt"
    torch.save({"state_dict": {"w": torch.zeros(1000)}}, cut)
    cut.write_bytes(cut.read_bytes()[:500])
    with pytest.raises(CheckpointError, match=rf"ckpt_path={cut}: cannot be read"):
        _train(tmp_path / "r3", tiny_synth, [f"ckpt_path={cut}"])


def test_a_time_budget_ends_the_run_evaluates_it_and_says_so(tmp_path, tiny_synth):
    """trainer.max_time stops a run that has far more steps than the budget allows: it is a finished run of fewer
    steps (not partial), validated at the stop, evaluated, and results.json and the summary say that the budget
    ended it; a resume with the same budget (the Timer's elapsed time is in the checkpoint) stops at once, one
    without a budget goes on."""
    run = tmp_path / "a"
    p = _cli([f"hydra.run.dir={run}", f"data.root={tiny_synth}", *TINY, "trainer.max_steps=100000",
              "trainer.max_time=00:00:00:04", "trainer.val_check_interval=1000", "trainer.precision=32-true"],
             cwd=tmp_path)
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 0, out[-3000:]  # `make train` goes on to say where the results are
    saved = json.loads((run / "results.json").read_text())
    assert saved["stopped_by"] == "max_time" and saved["partial"] is False and saved["max_time"] == "00:00:00:04"
    assert 0 < saved["global_step"] < 100000
    assert "caps/mma@3" in saved["evaluation"]["flat"]
    (best,) = (run / "checkpoints").glob("best-*.ckpt")  # the stop was validated, not only step 1000
    assert best.name == f"best-{saved['global_step']}.ckpt"
    assert f"TIME BUDGET:   trainer.max_time=00:00:00:04 reached at step {saved['global_step']} of 100000" in out
    last = run / "checkpoints" / "last.ckpt"
    again = _train(tmp_path / "b", tiny_synth, ["trainer.max_steps=100000", "trainer.max_time=00:00:00:04",
                                                "trainer.val_check_interval=1000", "trainer.precision=32-true",
                                                f"ckpt_path={last}", "evaluation.enabled=false"])
    assert again["stopped_by"] == "max_time" and again["global_step"] == saved["global_step"]
    on = _train(tmp_path / "c", tiny_synth, [f"trainer.max_steps={saved['global_step'] + 2}",
                                             "trainer.val_check_interval=1000", "trainer.precision=32-true",
                                             f"ckpt_path={last}", "evaluation.enabled=false"])
    assert on["stopped_by"] is None and on["partial"] is False and on["global_step"] == saved["global_step"] + 2


def test_checkpoint_loads_weights_only_and_rebuilds_the_net(tmp_path, tiny_synth):
    _train(tmp_path, tiny_synth, ["trainer.max_steps=2", "evaluation.enabled=false", "trainer.precision=32-true"])
    ck = torch.load(tmp_path / "checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert ck["hyper_parameters"]["cfg"]["model"]["backbone"]["name"] == "resnet18"
    assert all(k.startswith(("net.", "loss_fn.")) for k in ck["state_dict"])


def test_nonfinite_loss_never_reaches_the_weights(tmp_path, tiny_synth, monkeypatch):
    from capslight.training import module as module_mod

    real_init = module_mod.CAPSModule.__init__
    made = []

    class NanLoss(torch.nn.Module):
        def __init__(self, inner):
            super().__init__()
            self.inner = inner

        def forward(self, out, batch):
            d = self.inner(out, batch)
            d["total"] = d["total"] * float("nan")
            return d

    def patched_init(self, cfg):
        real_init(self, cfg)
        self.loss_fn = NanLoss(self.loss_fn)
        made.append((self, {k: v.detach().clone() for k, v in
                            [*self.net.named_parameters(), *self.net.named_buffers()]}))

    monkeypatch.setattr(module_mod.CAPSModule, "__init__", patched_init)
    with pytest.raises(module_mod.NonFiniteLossError, match="3 consecutive non-finite") as e:
        _train(tmp_path, tiny_synth, ["trainer.max_steps=20", "evaluation.enabled=false",
                                      "callbacks.max_consecutive_nonfinite=3", "data.augment=false"])
    assert ".h5:" in str(e.value)  # names the pairs of the offending batch
    module, before = made[0]
    assert module.nonfinite_total == 3
    after = {**dict(module.net.named_parameters()), **dict(module.net.named_buffers())}
    assert any("running_var" in k for k in before)  # BatchNorm statistics are checked too
    for k, v in before.items():
        assert torch.equal(v, after[k]), k


def _cli(args, cwd, **kw):
    env = {**os.environ, "WANDB_MODE": "offline", "WANDB_SILENT": "true", "HYDRA_FULL_ERROR": "1"}
    return subprocess.Popen([sys.executable, "-m", "capslight.training.train", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_a_refused_run_leaves_the_old_run_byte_identical(tmp_path, tiny_synth):
    """capslight-train into the folder of a finished run, with another config: refused before Hydra's job starts,
    so the old run's .hydra/ record, its log and every other file stay as they were."""
    run = tmp_path / "run"
    common = [f"hydra.run.dir={run}", f"data.root={tiny_synth}", *TINY, "trainer.val_check_interval=2",
              "evaluation.enabled=false"]
    p = _cli([*common, "trainer.max_steps=2"], cwd=tmp_path)
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 0, out[-3000:]
    before = _tree(run)
    assert {".hydra/config.yaml", ".hydra/hydra.yaml", ".hydra/overrides.yaml", "train.log", "results.json",
            "checkpoints/last.ckpt"} <= set(before)
    for again in (["supervision=gt_l2", "trainer.max_steps=3"], ["ckpt_path=last", "trainer.max_steps=3"]):
        p = _cli([*common, *again], cwd=tmp_path)
        out, _ = p.communicate(timeout=300)
        assert p.returncode == 1, out[-3000:]
        assert f"RunDirError: hydra.run.dir={run} already holds a run (results.json, checkpoints" in out, out[-3000:]
        assert _tree(run) == before


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_saves_a_checkpoint_exits_non_zero_and_marks_results_partial(tmp_path, tiny_synth, sig, code):
    run = tmp_path / "run"
    p = _cli([f"hydra.run.dir={run}", f"data.root={tiny_synth}", *TINY, "trainer.max_steps=100000",
              "trainer.val_check_interval=100000", "logger.figure_every_n_steps=1000000"], cwd=tmp_path)
    deadline = time.time() + 240
    lines = []
    for line in p.stdout:  # wait until training has begun
        lines.append(line)
        if "Trainable params" in line or time.time() > deadline:
            break
    time.sleep(4)
    p.send_signal(sig)
    out, _ = p.communicate(timeout=240)
    text = "".join(lines) + out
    assert p.returncode == code, text[-3000:]
    assert f"{sig.name}: checkpoint saved" in text and "PARTIAL run" in text
    ck = torch.load(run / "checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert ck["global_step"] >= 1
    res = json.loads((run / "results.json").read_text())
    assert res["partial"] is True and res["stopped_by"] == sig.name and res["global_step"] == ck["global_step"]
    assert "evaluation" not in res  # a pre-empted run leaves at once


def test_wandb_offline_run_has_the_logged_keys(tmp_path, tiny_synth):
    from tests.helpers.wandb_offline import read_offline_run

    res = _train(tmp_path, tiny_synth, ["logger=wandb", "trainer.max_steps=3", "trainer.val_check_interval=3",
                                        "trainer.log_every_n_steps=1", "logger.figure_every_n_steps=2",
                                        "evaluation.enabled=false"])
    assert res["global_step"] == 3
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert len(runs) == 1, list(tmp_path.rglob("*"))
    run = read_offline_run(runs[0], wait_s=60)
    assert run["finished"], "the offline run has no exit record"
    keys = {k for row in run["history"] for k in row}
    for key in ("train/total", "train/fine/epipolar", "train/coarse/epipolar", "train/coarse/cycle",
                "train/std_f", "train/mask_fraction", "train/epipolar_px_f", "val/epipolar_px", "figures/train/_type"):
        assert key in keys, sorted(keys)
    assert run["config"]["supervision"]["name"] == "pose" and run["config"]["model"]["backbone"]["name"] == "resnet18"
    assert list((tmp_path / "figures").glob("train_step*.png"))


def test_multirun_jobs_have_own_dirs_and_an_aggregated_table(tmp_path, tiny_synth):
    sweep = tmp_path / "sweep"
    p = _cli(["-m", f"hydra.sweep.dir={sweep}", f"data.root={tiny_synth}", *TINY, "trainer.max_steps=2",
              "trainer.val_check_interval=2", "supervision=pose,gt_l2"], cwd=tmp_path)
    out, _ = p.communicate(timeout=600)
    assert p.returncode == 0, out[-4000:]
    jobs = sorted(d for d in sweep.iterdir() if d.is_dir() and (d / "results.json").is_file())
    assert len(jobs) == 2 and jobs[0] != jobs[1]
    sups = {json.loads((j / "results.json").read_text())["config"]["supervision"]["name"] for j in jobs}
    assert sups == {"pose", "gt_l2"}
    table = (sweep / "summary.md").read_text()
    assert "| pose |" in table and "| gt_l2 |" in table and "| MMA@3 [%] |" in table and "| sift |" in table
    assert (sweep / "summary.csv").is_file() and (sweep / "mma_curves.png").is_file()
    # the same sweep folder again: refused before the first job, so no job's .hydra/ record or output is replaced
    before = _tree(sweep)
    p = _cli(["-m", f"hydra.sweep.dir={sweep}", f"data.root={tiny_synth}", *TINY, "trainer.max_steps=3",
              "supervision=triplet,gt_l2"], cwd=tmp_path)
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 1, out[-3000:]
    refused = f"RunDirError: hydra.sweep.dir={sweep} already holds a sweep (multirun.yaml, {jobs[0].name}, "
    assert refused in out, out[-3000:]
    assert _tree(sweep) == before


def test_a_sweep_folder_without_an_earlier_sweep_is_accepted(tmp_path):
    from capslight.training.resume import RunDirError, check_sweep_dir_is_new

    check_sweep_dir_is_new(tmp_path / "absent")
    (tmp_path / "notes").mkdir()  # a folder that holds no job record
    (tmp_path / "README.md").write_text("a sweep is planned here")
    check_sweep_dir_is_new(tmp_path)
    for i in range(8):
        (tmp_path / f"{i}_pose").mkdir()
        (tmp_path / f"{i}_pose" / ".hydra").mkdir()
    with pytest.raises(RunDirError, match=r"already holds a sweep \(0_pose, 1_pose, .*5_pose and 2 more\)"):
        check_sweep_dir_is_new(tmp_path)


@pytest.mark.slow
def test_ddp_two_cpu_processes(tmp_path, tiny_synth):
    run = tmp_path / "ddp"
    p = _cli([f"hydra.run.dir={run}", f"data.root={tiny_synth}", *TINY, "trainer=ddp", "trainer.accelerator=cpu",
              "trainer.devices=2", "trainer.precision=32-true", "trainer.max_steps=2", "evaluation.enabled=false",
              "trainer.val_check_interval=2"], cwd=tmp_path)
    out, _ = p.communicate(timeout=900)
    assert p.returncode == 0, out[-4000:]
    assert json.loads((run / "results.json").read_text())["global_step"] == 2


@pytest.mark.parametrize("override, needle", [
    ("optim.lr=-1", r"optim\.lr"),
    ("optim.lr=nan", r"optim\.lr=nan must be a finite number > 0"),
    ("callbacks.checkpoint_monitor=val/epipolar_pix",
     r"callbacks\.checkpoint_monitor='val/epipolar_pix' is not a metric this run logs \(did you mean val/epipolar_px"),
    ("trainer.val_check_interval=0", r"trainer\.val_check_interval=0"),
    ("trainer.max_time=15min", r"trainer\.max_time='15min' must be DD:HH:MM:SS"),
    ("trainer.max_time=00:00:00:00", r"trainer\.max_time='00:00:00:00' must be DD:HH:MM:SS .* positive"),
])
def test_bad_config_fails_before_reading_data(tmp_path, override, needle):
    from capslight.training.train import train

    cfg = _cfg(tmp_path, tmp_path / "does-not-exist", [override])
    with pytest.raises(ValueError, match=needle):
        train(cfg)
    assert not (tmp_path / "csv").exists()


def test_every_metric_the_module_declares_is_what_it_logs(tmp_path, tiny_synth):
    from capslight.training.module import CAPSModule

    cfg = _cfg(tmp_path, tiny_synth, ["trainer.max_steps=1", "trainer.val_check_interval=1",
                                      "evaluation.enabled=false"])
    res = _train(tmp_path, tiny_synth, ["trainer.max_steps=1", "trainer.val_check_interval=1",
                                        "evaluation.enabled=false"])
    logged = {k for k in res["train_metrics"] if k.startswith(("train/", "val/"))}
    declared = CAPSModule(cfg).logged_metrics()
    assert "val/epipolar_px" in logged and logged <= declared, logged - declared


_ = REPO_ROOT


def test_progressive_resizing_trains_small_then_at_data_image_size_and_resumes_there(tmp_path, tiny_synth,
                                                                                      monkeypatch):
    """curriculum.image_size_start: the real loader serves the first steps at the start size, data.image_size from
    the switch on (one prefetched batch late at most), validation at data.image_size; results.json and the
    checkpoint record the switch, and a resume from after it trains at data.image_size only."""
    from capslight.training.module import CAPSModule

    seen: list[tuple[str, int, tuple[int, int]]] = []
    for hook in ("training_step", "validation_step"):
        original = getattr(CAPSModule, hook)

        def spy(self, batch, batch_idx, _original=original, _hook=hook):
            seen.append((_hook, int(self.global_step), tuple(batch["image0"].shape[-2:])))
            return _original(self, batch, batch_idx)

        monkeypatch.setattr(CAPSModule, hook, spy)
    common = ["trainer.precision=32-true", "trainer.val_check_interval=6", "trainer.log_every_n_steps=1",
              "evaluation.enabled=false", "curriculum.image_size_start=[64,96]",
              "curriculum.image_size_switch_step=3"]
    res = _train(tmp_path / "a", tiny_synth, [*common, "trainer.max_steps=6"])
    train = [size for hook, _, size in seen if hook == "training_step"]
    assert len(train) == 6 and train[:3] == [(64, 96)] * 3 and train[-1] == (96, 128)
    assert train == [(64, 96)] * train.count((64, 96)) + [(96, 128)] * train.count((96, 128))
    assert train.count((64, 96)) <= 4  # the switch at step 3, at most one prefetched batch late
    assert {size for hook, _, size in seen if hook == "validation_step"} == {(96, 128)}
    record = {"step": 3, "from": [64, 96], "to": [96, 128]}
    assert res["image_size_switch"] == record
    ckpt = torch.load(tmp_path / "a/checkpoints/last.ckpt", map_location="cpu", weights_only=True)
    assert ckpt["capslight_image_size_switch"] == record
    seen.clear()
    res = _train(tmp_path / "b", tiny_synth, [*common, "trainer.max_steps=8",
                                              f"ckpt_path={tmp_path / 'a/checkpoints/last.ckpt'}"])
    assert [size for hook, _, size in seen if hook == "training_step"] == [(96, 128)] * 2
    assert res["image_size_switch"] == record
