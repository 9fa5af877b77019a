"""The training levers against hand-computed values: the lr schedule, the EMA of the weights, the
fine-window curriculum, the fine-window hit test (capslight.training.levers, CAPSModule)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch
from hydra import compose, initialize_config_dir

from capslight.config import register_configs, validate
from capslight.models.matching_layer import window_size
from capslight.training.levers import (
    curriculum_switch_due,
    ema_decay_at,
    ema_update,
    fine_window_hits,
    lr_factor,
    window_frac_at,
)
from tests.conftest import CONF_DIR, flat_config

register_configs()


def _cfg(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train",
                       overrides=["logger=csv", "data.num_queries=32", "paths.output_dir=/tmp/unused", *overrides])


def _lrs(overrides, n):
    """The lr of optimizer steps 0..n of a CAPSModule built from the config (the scheduler stepped as Lightning
    does, once per optimizer step)."""
    from capslight.training.module import CAPSModule

    cfg = _cfg(overrides)
    validate(cfg)
    conf = CAPSModule(cfg).configure_optimizers()
    opt, sched = conf["optimizer"], conf["lr_scheduler"]["scheduler"]
    out = []
    for _ in range(n + 1):
        out.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    return out, sched


def test_default_schedule_is_the_step_decay():
    lrs, sched = _lrs(["optim.lr_step=3"], 7)
    assert type(sched).__name__ == "StepLR"
    assert lrs == pytest.approx([1e-4] * 3 + [5e-5] * 3 + [2.5e-5] * 2, rel=1e-12)


def test_warmup_and_cosine_match_the_closed_form():
    lrs, _ = _lrs(["optim.lr=1e-3", "optim.schedule=cosine", "optim.warmup_steps=4", "trainer.max_steps=12"], 12)
    # warm-up (s + 1) / 4, then (1 + cos(pi (s - 4) / 8)) / 2
    hand = {0: 2.5e-4, 1: 5e-4, 2: 7.5e-4, 3: 1e-3, 4: 1e-3, 6: 1e-3 * (1 + math.sqrt(0.5)) / 2, 8: 5e-4,
            10: 1e-3 * (1 - math.sqrt(0.5)) / 2, 12: 0.0}
    for s, v in hand.items():
        assert lrs[s] == pytest.approx(v, rel=1e-9, abs=1e-15), s
    lrs, _ = _lrs(["optim.lr=1e-3", "optim.schedule=cosine", "optim.min_lr_frac=0.1", "trainer.max_steps=8"], 8)
    assert [lrs[s] for s in (0, 4, 8)] == pytest.approx([1e-3, 5.5e-4, 1e-4], rel=1e-9)


def test_warmup_with_the_step_decay():
    lrs, _ = _lrs(["optim.lr=1e-3", "optim.warmup_steps=2", "optim.lr_step=5"], 10)
    assert [lrs[s] for s in (0, 1, 4, 5, 9, 10)] == pytest.approx([5e-4, 1e-3, 1e-3, 5e-4, 5e-4, 2.5e-4], rel=1e-9)
    o = SimpleNamespace(warmup_steps=0, schedule="step", lr_gamma=0.5, lr_step=5)
    assert lr_factor(0, o, 10) == 1.0 and lr_factor(5, o, 10) == 0.5


def test_ema_after_k_steps_is_the_hand_computed_average():
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(1, 1, bias=False), torch.nn.BatchNorm1d(1))
    ema = torch.nn.Sequential(torch.nn.Linear(1, 1, bias=False), torch.nn.BatchNorm1d(1))
    lin, bn = net[0].weight, net[1]
    with torch.no_grad():
        lin.fill_(1.0)
    ema.load_state_dict(net.state_dict())  # e_0 = w_0
    for k, w in enumerate((2.0, 4.0, 8.0), start=1):
        with torch.no_grad():
            lin.fill_(w)
            bn.running_mean.fill_(10.0 * w)
            bn.num_batches_tracked.fill_(k)
        ema_update(ema, net, ema_decay_at(k, 0.5))
    # d_1 = 2/11, d_2 = 3/12, d_3 = 4/13 (all below 0.5): e_1 = 2 - 2/11, e_2 = e_1/4 + 3, e_3 = 4/13 e_2 + 9/13 8
    e1 = 2 - 2 / 11
    e2 = e1 / 4 + 3
    e3 = 4 / 13 * e2 + 9 / 13 * 8
    assert ema[0].weight.item() == pytest.approx(e3, rel=1e-6)
    # BatchNorm's running mean (running_mean = 10 w, from e_0 = 0) is averaged, num_batches_tracked copied
    m1 = 2 / 11 * 0 + 9 / 11 * 20
    m2 = m1 / 4 + 0.75 * 40
    assert ema[1].running_mean.item() == pytest.approx(4 / 13 * m2 + 9 / 13 * 80, rel=1e-6)
    assert ema[1].num_batches_tracked.item() == 3
    assert ema_decay_at(10_000, 0.999) == 0.999 and ema_decay_at(1000, 0.999) == pytest.approx(1001 / 1010)
    assert ema_decay_at(1, 0.999) == pytest.approx(2 / 11)


def test_curriculum_window_at_given_steps():
    # 240x320 input: a 60x80 fine map; from 1/2 to the paper's 1/8 over 100 steps
    sizes = {s: window_size((60, 80), window_frac_at(s, 0.5, 0.125, 100)) for s in (0, 50, 100, 200)}
    assert sizes == {0: 30, 50: 18, 100: 8, 200: 8}  # 30, 18.75 -> 18, 7.5 -> 8 (even sizes)
    assert window_frac_at(7, None, 0.125, 100) == 0.125


def test_the_module_sets_the_curriculum_window_and_validates_at_the_models():
    from capslight.training.module import CAPSModule

    cfg = _cfg(["curriculum.window_frac_start=0.5", "curriculum.steps=100"])
    validate(cfg)
    m = CAPSModule(cfg)
    for step, frac in ((0, 0.5), (50, 0.3125), (100, 0.125), (150, 0.125)):
        m._trainer = SimpleNamespace(global_step=step, fit_loop=SimpleNamespace(
            epoch_loop=SimpleNamespace(_batches_that_stepped=step)))
        m.on_train_batch_start(None, 0)
        assert m.net.matcher.window_frac == pytest.approx(frac), step
    m._trainer = SimpleNamespace(global_step=10, fit_loop=SimpleNamespace(
        epoch_loop=SimpleNamespace(_batches_that_stepped=10)))
    m.on_train_batch_start(None, 0)
    m.on_validation_start()
    assert m.net.matcher.window_frac == 0.125


def test_input_norm_switch_at_its_step_or_its_share_of_the_time_budget():
    # 4400 steps, switch at 3600: step-wise at 3600; within a 75 min budget at 3600/4400 of it = 3681.8 s
    assert [curriculum_switch_due(s, 3600, 4400) for s in (0, 3599, 3600, 4399)] == [False, False, True, True]
    budget = 4500.0
    assert not curriculum_switch_due(2000, 3600, 4400, elapsed_s=3681.0, budget_s=budget)
    assert curriculum_switch_due(2000, 3600, 4400, elapsed_s=3682.0, budget_s=budget)
    assert curriculum_switch_due(3600, 3600, 4400, elapsed_s=1.0, budget_s=budget)  # the steps came first


def _at_step(m, step, callbacks=()):
    m._trainer = SimpleNamespace(global_step=step, callbacks=list(callbacks), world_size=1, fit_loop=SimpleNamespace(
        epoch_loop=SimpleNamespace(_batches_that_stepped=step)))
    m.on_train_batch_start(None, 0)


def test_the_module_switches_its_input_once_and_records_where():
    from lightning.pytorch.callbacks import Timer

    from capslight.training.module import CAPSModule

    cfg = _cfg(["curriculum.input_norm_to=instance", "curriculum.input_norm_switch_step=5", "trainer.max_steps=10",
                "optim.ema_decay=0.9"])
    validate(cfg)
    m = CAPSModule(cfg)
    _at_step(m, 4)
    assert m.net.input_norm == m.ema_net.input_norm == "imagenet" and m.input_norm_switch is None
    _at_step(m, 5)
    assert m.net.input_norm == m.ema_net.input_norm == "instance"
    assert m.hparams["cfg"]["model"]["input_norm"] == "instance"
    assert m.input_norm_switch == {"step": 5, "from": "imagenet", "to": "instance"}
    _at_step(m, 7)
    assert m.input_norm_switch["step"] == 5
    ckpt = {"state_dict": {}}
    m.on_save_checkpoint(ckpt)
    assert ckpt["capslight_input_norm_switch"] == {"step": 5, "from": "imagenet", "to": "instance"}
    # a time budget (trainer.max_time, Lightning's Timer) half spent at step 2 switches there (5/10 of it)
    m = CAPSModule(cfg)
    timer = Timer(duration={"seconds": 100})
    timer.load_state_dict({"time_elapsed": {"train": 49.0}})
    _at_step(m, 2, [timer])
    assert m.input_norm_switch is None
    timer.load_state_dict({"time_elapsed": {"train": 50.0}})
    _at_step(m, 2, [timer])
    assert m.input_norm_switch == {"step": 2, "from": "imagenet", "to": "instance"}
    assert m.net(torch.rand(1, 3, 64, 64), torch.rand(1, 3, 64, 64), torch.rand(1, 4, 2) * 60)["xy1_f"].shape == (
        1, 4, 2)


def test_cooldown_follows_the_time_budget_when_it_binds_first():
    """With trainer.max_time (Lightning's Timer) the cooldown starts at 1 - cooldown_frac of the budget even if
    the steps are far behind: the module reads the Timer at each batch start and the scheduler's next lr uses it."""
    from lightning.pytorch.callbacks import Timer

    from capslight.training.module import CAPSModule

    cfg = _cfg(["optim.lr=1e-3", "optim.schedule=cooldown", "optim.cooldown_frac=0.2", "trainer.max_steps=1000"])
    validate(cfg)
    m = CAPSModule(cfg)
    conf = m.configure_optimizers()
    opt, sched = conf["optimizer"], conf["lr_scheduler"]["scheduler"]
    timer = Timer(duration={"seconds": 100})
    for elapsed, want in [(50.0, 1e-3), (80.0, 1e-3), (90.0, 5e-4), (95.0, 2.5e-4), (100.0, 0.0)]:
        timer.load_state_dict({"time_elapsed": {"train": elapsed}})
        _at_step(m, 10, [timer])  # step 10 of 1000: by steps alone the lr would stay 1e-3
        opt.step()
        sched.step()
        assert opt.param_groups[0]["lr"] == pytest.approx(want, rel=1e-9, abs=1e-15), elapsed
    # by hand: progress 0.9 of the budget at step 10 of 1000 -> (1 - 0.9) / 0.2
    assert lr_factor(10, cfg.optim, 1000, time_progress=0.9) == pytest.approx(0.5)
    assert lr_factor(900, cfg.optim, 1000, time_progress=0.0) == pytest.approx(0.5)  # the steps came first


@pytest.mark.parametrize("override, needle", [
    ("optim.schedule=linear", "optim.schedule='linear'"),
    ("optim.cooldown_frac=0.0", "optim.cooldown_frac=0.0 must be in (0, 1]"),
    ("optim.ema_decay=1.0", "optim.ema_decay=1.0"),
    ("curriculum.window_frac_start=0.5", "curriculum.steps=0"),
    ("curriculum.input_norm_to=instance", "curriculum.input_norm_switch_step=0 must be in (0, trainer.max_steps"),
    ("curriculum.input_norm_to=imagenet", "is model.input_norm already"),
    ("curriculum.input_norm_to=imagenet_norm", "curriculum.input_norm_to='imagenet_norm' is not one of"),
    ("evaluation.curve_every_n_steps=-1", "evaluation.curve_every_n_steps=-1"),
    ("curriculum.image_size_start=[144,192]", "curriculum.image_size_switch_step=0 must be in (0, trainer.max_steps"),
    ("curriculum.image_size_start=[144,190]", "multiples of 16, at least 32"),
    ("curriculum.image_size_start=[240,320]", "is data.image_size already"),
    ("model.backbone.layer3_blocks=3", "model.backbone.layer3_blocks=3 must be null or an integer from 1 to 2"),
])
def test_bad_lever_settings_are_named(override, needle):
    with pytest.raises(ValueError, match=needle.replace(".", r"\.").replace("(", r"\(")):
        validate(_cfg([override]))


def test_fine_window_hits_by_hand():
    fine = torch.zeros(1, 1, 60, 80)
    # centre (166, 118): cells (166 - 1.5) / 4 - 3.5 = 37.625 -> col 38, (118 - 1.5) / 4 - 3.5 = 25.625 -> row 26;
    # the 8x8 window covers pixels x in [151.5, 183.5), y in [103.5, 135.5)
    out = {"center1_f": torch.tensor([[[166.0, 118.0]] * 4 + [[2.0, 2.0]] * 2]), "feats1": {"fine": fine}}
    gt = torch.tensor([[[151.5, 110.0], [183.5, 110.0], [183.4, 135.4], [170.0, 103.4],
                        # at the corner the window is shifted inside the map: pixels [-0.5, 31.5)
                        [31.4, 31.4], [31.6, 0.0]]])
    mask = torch.ones(1, 6, dtype=torch.bool)
    grid = SimpleNamespace(window_mode="grid", window_frac=0.125)
    assert fine_window_hits(out, gt, mask, grid).tolist() == [True, False, True, False, True, False]
    mask[0, 0] = False
    assert fine_window_hits(out, gt, mask, grid).tolist() == [False, True, False, True, False]
    # reference windows: +-0.125 * 80 * 4 / 2 = 20 px in x, +-15 px in y around the centre, not shifted
    ref = SimpleNamespace(window_mode="reference", window_frac=0.125)
    gt = torch.tensor([[[186.0, 133.0], [186.1, 118.0], [146.0, 103.0], [166.0, 102.9], [22.0, 17.0],
                        [-18.0, -13.0]]])
    assert fine_window_hits(out, gt, torch.ones(1, 6, dtype=torch.bool), ref).tolist() == [
        True, False, True, False, True, True]
    assert fine_window_hits({"feats1": {"fine": fine}}, gt, mask, grid) is None  # no coarse level


# The lever group (conf/research/lever/) behind research=levers: each file changes exactly the keys its name says, and
# the sweep lists every file once, so the lever table's rows are what they claim to be.
LEVER_KEYS = {
    "none": {},
    "lr_3e-4": {"optim.lr": 3e-4},
    "cosine": {"optim.schedule": "cosine", "optim.warmup_steps": 50},
    "cooldown": {"optim.schedule": "cooldown"},  # its cooldown_frac 0.2 is the schema's
    "ema": {"optim.ema_decay": 0.99},
    "curriculum": {"curriculum.window_frac_start": 0.5, "curriculum.steps": 250},
    "stride8": {"model.coarse_stride": 8},
    "stride8_decoder": {"model.coarse_stride": 8, "model.coarse_source": "decoder"},
    "jitter_mild": {"data.augment": True, "data.color_jitter.brightness": 0.3, "data.color_jitter.contrast": 0.3,
                    "data.color_jitter.saturation": 0.3, "data.color_jitter.hue": 0.05, "data.color_jitter.p": 0.8},
    "queries_1000": {"data.num_queries": 1000},
    "synth_geometric": {"data.train_shards": "data/synth_geometric/train/*.h5"},
    "synth_textures": {"data.train_shards": "data/synth_textures/train/*.h5"},
    "synth_large": {"data.train_shards": "data/synth_large/train/*.h5"},
    "synth_mix": {"data.extra_train_shards": ["data/synth_rotzoom/train/*.h5"]},
    "synth_exposure": {"data.train_shards": "data/synth_exposure/train/*.h5"},
    "input_instance": {"model.input_norm": "instance"},
    "layer3_one": {"model.backbone.layer3_blocks": 1},
    "progressive": {"curriculum.image_size_start": [144, 192], "curriculum.image_size_switch_step": 315},
}



def _plain(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=["paths.output_dir=/tmp/unused", *overrides])


@pytest.mark.parametrize("lever", sorted(LEVER_KEYS))
def test_each_lever_changes_exactly_its_keys(lever):
    base = flat_config(_plain(["data.root=data/synth"]))
    cfg = _plain(["data.root=data/synth", f"+research/lever={lever}"])
    validate(cfg)
    got = flat_config(cfg)
    changed = {k: got[k] for k in got if got[k] != base.get(k)}
    assert set(changed) == set(LEVER_KEYS[lever]), lever
    for k, want in LEVER_KEYS[lever].items():  # approx for the numbers, equality for the globs
        assert changed[k] == (want if isinstance(want, str | list) else pytest.approx(want)), (lever, k)
    # the synth_* levers train elsewhere but are validated and tested on the same pairs as every other row
    assert got["data.val_shards"] == "data/synth/val/*.h5" and got["data.test_shards"] == "data/synth/test/*.h5"


def test_the_lever_sweep_lists_each_lever_once_and_its_baseline_is_the_fidelity_baseline():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        sweep = compose(config_name="train", overrides=["research=levers"], return_hydra_config=True)
    jobs = sweep.hydra.sweeper.params["research/lever"].split(",")
    files = sorted(p.stem for p in (CONF_DIR / "research" / "lever").glob("*.yaml"))
    assert sorted(jobs) == files == sorted(LEVER_KEYS)
    assert len(set(jobs)) == len(jobs)
    levers, fidelity = (flat_config(_plain([f"research={e}"])) for e in ("levers", "fidelity"))
    assert {k for k in levers if levers[k] != fidelity.get(k)} == {"experiment_name"}


def test_the_learning_curve_marks_the_input_switch(tmp_path):
    """draw_learning_curve's marks: a vertical line at the switch step (the PNG changes where it is drawn)."""
    import cv2

    from capslight.training.curve import draw_learning_curve

    pts = [{"step": s, "caps": {"mma@1": 0.1, "mma@3": 0.2 + s / 1e4, "mma@5": 0.3}, "fine_window_hit": 0.4}
           for s in (0, 400, 800, 1200)]
    sift = {"mma@1": 0.25, "mma@3": 0.3, "mma@5": 0.35}
    draw_learning_curve(tmp_path / "plain.png", pts, sift)
    draw_learning_curve(tmp_path / "marked.png", pts, sift, marks=[(800, "input: imagenet -> instance")])
    plain, marked = (cv2.imread(str(tmp_path / n)) for n in ("plain.png", "marked.png"))
    assert plain.shape == marked.shape and (plain != marked).any()


def test_cooldown_is_constant_then_linear_to_the_floor():
    lrs, sched = _lrs(["optim.lr=1e-3", "optim.schedule=cooldown", "optim.cooldown_frac=0.25", "trainer.max_steps=8"],
                      9)
    assert type(sched).__name__ == "LambdaLR"
    # 1 up to p = s / 8 = 0.75 (step 6), then (1 - p) / 0.25: step 7 at 0.5, step 8 at 0; past max_steps it stays 0
    hand = {0: 1e-3, 5: 1e-3, 6: 1e-3, 7: 5e-4, 8: 0.0, 9: 0.0}
    for s, v in hand.items():
        assert lrs[s] == pytest.approx(v, rel=1e-9, abs=1e-15), s
