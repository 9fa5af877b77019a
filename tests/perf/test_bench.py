"""The benchmark suite: a smoke run of the minimal preset (every row present), its reference matcher, its memory
meter and its option parsing. No assertion on any time: only that the numbers exist."""

from __future__ import annotations

import json
import math

import pytest
import torch

from capslight import perf
from capslight.models.matching_layer import match_window


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v >= 0


@pytest.fixture(scope="module")
def minimal_result(tmp_path_factory):
    """``python -m capslight.perf preset=minimal`` on CPU, with the subprocess memory meter and a rendered shard."""
    out = tmp_path_factory.mktemp("bench")
    rc = perf.main(["preset=minimal", "device=cpu", "threads=1", f"out={out}",
                     f"data_root={out / 'no_shards_here'}"])
    return rc, out


def test_minimal_bench_has_every_row(minimal_result):
    rc, out = minimal_result
    result = json.loads((out / "cpu-minimal.json").read_text())
    assert result["errors"] == {} and rc == 0
    m = result["machine"]
    for key in ("cpu", "cpu_count", "torch_threads", "torch", "device", "device_name"):
        assert m[key] not in (None, ""), key
    assert result["memory_method"] == "VmHWM-reset"
    cfg = result["config"]
    rows = result["rows"]

    def section(name):
        return [r for r in rows if r["section"] == name]

    train = section("train")
    grid = {(r["backbone"], r["H"], r["W"], r["batch"], r["precision"]) for r in train}
    assert grid == {(b, hw[0], hw[1], n, p) for b in cfg["backbones"] for hw in cfg["sizes"] for n in cfg["batches"]
                    for p in ("fp32", "bf16")}  # both precisions side by side, on any machine
    assert sum(r["auto"] for r in train) == len(train) // 2  # one of each pair is what precision=auto trains in
    side = [t for t in result["targets"] if "fp32 and bf16 side by side" in t["target"]]
    assert len(side) == len(train) // 2 and all("fp32" in t["value"] and "bf16" in t["value"] for t in side)
    for r in train:
        for part in ("step", "backbone", "matching"):
            assert _number(r[f"{part}_s"]) and _number(r[f"{part}_cpu_s"]) and _number(r[f"{part}_mem_mb"]), part
        assert _number(r["matching_frac"]) and r["finite_params"] is True

    prec = section("precision")
    assert {(r["precision"], r["channels_last"]) for r in prec} == {(p, c) for p in ("fp32", "bf16")
                                                                   for c in (False, True)}
    assert all(_number(r["backbone_fwd_bwd_s"]) and _number(r["dense_fwd_s"]) for r in prec)

    q = section("queries")
    impls = ("capslight", "dense_window", "naive_window", "lowmem_window")
    assert {(r["impl"], r["queries"]) for r in q} == {(i, n) for i in impls for n in cfg["query_scaling"]}
    assert all(_number(r["matching_mem_mb"]) and _number(r["matching_s"]) for r in q)

    (ex,) = section("extract")
    assert ex["keypoints"] == cfg["num_keypoints"]
    for key in ("sift_s", "dense_fwd_s", "describe_s", "fwd_describe_s", "extract_over_fwd", "api_given_kp_s",
                "api_sift_s", "images_per_s"):
        assert _number(ex[key]), key

    (mnn,) = section("mnn")
    assert mnn["n0"] == mnn["n1"] == cfg["mnn_size"] and _number(mnn["mnn_s"])

    loader = section("loader")
    assert sorted(r["workers"] for r in loader) == sorted(cfg["loader_workers"]) == [0, 2]
    assert all(_number(r["pairs_per_s"]) and r["pairs_per_s"] > 0 for r in loader)

    names = {t["target"] for t in result["targets"]}
    assert any("20%" in n for n in names) and any("1.1x" in n for n in names) and any("linear" in n for n in names)
    from capslight.training.precision import cpu_has_fast_bf16

    (auto,) = [t for t in result["targets"] if t["target"].startswith("precision=auto")]
    assert auto["value"].startswith(f"auto: {'bf16' if cpu_has_fast_bf16() else 'fp32'};")
    assert {r["auto_picks"] for r in prec} == {"bf16" if cpu_has_fast_bf16() else "fp32"}
    assert all(isinstance(t["met"], bool) for t in result["targets"])

    md = (out / "cpu-minimal.md").read_text()
    for sec in perf.SECTIONS:
        assert f"## {sec}" in md
    assert m["cpu"] in md and "## targets" in md
    assert f"coarse stride {cfg['coarse_stride']}," in md


@pytest.mark.parametrize("impl", ["naive", "lowmem"])
def test_reference_windows_match_the_real_one(impl):
    """The memory comparison's "straightforward" matcher and the proposed low-memory one compute the same values
    and gradients as match_window (the low-memory one with chunks of 3 cells, so several chunks run)."""
    if impl == "naive":
        alt = perf.naive_match_window
    else:
        def alt(*a):
            return perf.lowmem_match_window(*a, chunk_elems=3 * 2 * 7 * 8)
    g = torch.Generator().manual_seed(0)
    b, n_q, c, h, w, stride, n = 2, 7, 8, 12, 10, 4, 4
    desc = torch.nn.functional.normalize(torch.randn(b, n_q, c, generator=g, dtype=torch.float64), dim=-1)
    fmap = torch.nn.functional.normalize(torch.randn(b, c, h, w, generator=g, dtype=torch.float64), dim=1)
    center = torch.rand(b, n_q, 2, generator=g, dtype=torch.float64) * torch.tensor([w * stride, h * stride])
    outs = []
    for fn in (match_window, alt):
        d, f = desc.clone().requires_grad_(), fmap.clone().requires_grad_()
        r = fn(d, f, center, n, stride, 0.1)
        (r.xy.sum() + r.std.sum()).backward()
        outs.append((r, d.grad, f.grad))
    (r0, gd0, gf0), (r1, gd1, gf1) = outs
    for key in ("xy", "var", "peak_xy", "peak_prob"):
        torch.testing.assert_close(getattr(r1, key), getattr(r0, key), atol=1e-9, rtol=1e-9)
    torch.testing.assert_close(gd1, gd0, atol=1e-9, rtol=1e-9)
    torch.testing.assert_close(gf1, gf0, atol=1e-9, rtol=1e-9)


def test_naive_window_matcher_replaces_only_the_grid_window():
    """The queries section swaps in NaiveWindowMatcher for the baseline rows: same forward as the real matcher."""
    from capslight.models import CAPSNet

    torch.manual_seed(0)
    net = CAPSNet(coarse_dim=8, fine_dim=8).eval()
    b = perf.synthetic_batch(1, (64, 96), 12)
    with torch.no_grad():
        f0, f1 = net.pair_features(b["image0"], b["image1"])
        want = net.forward_from_features(f0, f1, b["query0"])
        net.matcher = perf.NaiveWindowMatcher.like(net.matcher)
        got = net.forward_from_features(f0, f1, b["query0"])
    for k in ("xy1_f", "std1_f", "xy0_f_cycle", "xy1_c"):
        torch.testing.assert_close(got[k], want[k])
    net.matcher.std_mode = "reference"
    with pytest.raises(ValueError, match="naive window"):
        net.forward_from_features(f0, f1, b["query0"])


def test_peak_memory_meter_sees_torch_allocations():
    """A 64 MiB tensor allocated and freed inside the region is what the CPU meter reports (tracemalloc would not).

    A region in which the kernel reclaimed the process's file pages (mapped libraries, RssFile) can under-read the
    peak by that much, and the meter says so (``rss_file_drop_mb``): such a region is measured again, up to 5 times.
    """
    for _ in range(5):
        with perf.PeakMemory("cpu") as mem:
            x = torch.ones(16 * 2**20)  # 64 MiB of float32, touched
            del x
        if mem.rss_file_drop_mb < 1:
            break
    assert mem.method in ("VmHWM-reset", "ru_maxrss-delta")
    if mem.method == "VmHWM-reset":
        assert mem.rss_file_drop_mb < 1, f"file pages reclaimed in all 5 regions ({mem.rss_file_drop_mb} MiB)"
        assert 60 <= mem.peak_mb <= 80


def test_synthetic_batch_follows_the_contract():
    from capslight.geometry import epipolar_lines, fundamental_from_pose

    b = perf.synthetic_batch(3, (64, 96), 20)
    assert b["image0"].shape == (3, 3, 64, 96) and b["query0"].shape == (3, 20, 2)
    assert b["query_mask"].dtype == torch.bool and b["F"].shape == (3, 3, 3)
    torch.testing.assert_close(b["F"], fundamental_from_pose(b["K0"], b["K1"], b["T_0to1"]))
    assert torch.isfinite(epipolar_lines(b["F"], b["query0"])).all()
    assert len(b["pair_id"]) == 3


def test_options():
    c = perf.resolve_config(["preset=quick", "device=cpu"])
    assert c.preset == "quick" and c.backbones == ["resnet18"] and c.batches == [2]
    assert c.sizes == [[192, 256], [144, 192]]
    from capslight.training.precision import cpu_has_fast_bf16

    assert c.num_queries == 500 and c.precision == ("bf16" if cpu_has_fast_bf16() else "fp32")  # auto, on a CPU
    f = perf.resolve_config(["preset=full", "device=cpu", "backbones=[resnet50]"])
    assert f.backbones == ["resnet50"] and f.batches == [2, 6] and [480, 640] in f.sizes
    with pytest.raises(ValueError, match="no_such_key"):
        perf.resolve_config(["no_such_key=1"])
    with pytest.raises(ValueError, match="not flags"):  # one command style: preset=quick, not --quick
        perf.resolve_config(["--quick"])
    with pytest.raises(ValueError, match="bad value for iters"):
        perf.resolve_config(["iters=many", "device=cpu"])
    with pytest.raises(ValueError, match="sections"):
        perf.resolve_config(["sections=[train,bogus]", "device=cpu"])
    with pytest.raises(ValueError, match="preset"):
        perf.resolve_config(["preset=huge", "device=cpu"])
    assert c.train_precisions == ["fp32", "bf16"]
    assert perf.resolve_config(["train_precisions=[fp32]", "device=cpu"]).train_precisions == ["fp32"]
    with pytest.raises(ValueError, match="train_precisions"):
        perf.resolve_config(["train_precisions=[fp16]", "device=cpu"])
    with pytest.raises(ValueError, match="multiples of 16"):
        perf.resolve_config(["sizes=[[100,100]]", "device=cpu"])


def test_networks_are_make_trains_unless_told():
    """The network rows measure `make train`'s network (experiment=cpu_default: a stride-8 coarse map) by default,
    the paper's stride 16 on request, and nothing else."""
    from pathlib import Path

    from omegaconf import OmegaConf

    from capslight.perf.steps import build_net
    from capslight.perf.worker import make_spec

    recipe = OmegaConf.load(Path(__file__).parents[2] / "conf/experiment/cpu_default.yaml")
    for argv, stride in (([], recipe.model.coarse_stride), (["coarse_stride=16"], 16)):
        c = perf.resolve_config(["preset=minimal", "device=cpu", *argv])
        assert c.coarse_stride == stride
        net = build_net(make_spec(c, backbone="resnet18", device="cpu")).eval()
        with torch.no_grad():
            coarse = net.features(torch.zeros(1, 3, 64, 96))["coarse"]
        assert coarse.shape[-2:] == (64 // stride, 96 // stride)
    with pytest.raises(ValueError, match="coarse_stride=12"):
        perf.resolve_config(["coarse_stride=12", "device=cpu"])


def test_layer3_and_sizes_are_make_trains_unless_told():
    """The network rows cut layer3 as `make train` does (model.backbone.layer3_blocks) unless told, the CPU preset
    times its two training sizes (data.image_size and curriculum.image_size_start), and a layer3 cut that the
    backbone cannot take is refused by name."""
    from pathlib import Path

    from omegaconf import OmegaConf

    from capslight.perf.steps import build_net
    from capslight.perf.worker import make_spec

    recipe = OmegaConf.load(Path(__file__).parents[2] / "conf/experiment/cpu_default.yaml")
    quick = perf.resolve_config(["preset=quick", "device=cpu"])
    assert quick.sizes == [list(recipe.data.image_size), list(recipe.curriculum.image_size_start)]
    for argv, blocks in (([], recipe.model.backbone.layer3_blocks), (["layer3_blocks=null"], 2)):
        c = perf.resolve_config(["preset=minimal", "device=cpu", *argv])
        net = build_net(make_spec(c, backbone="resnet18", device="cpu"))
        assert len(net.net.layer3) == blocks, argv
    with pytest.raises(ValueError, match=r"layer3_blocks=3 must be null or an integer from 1 to 2"):
        perf.resolve_config(["preset=minimal", "device=cpu", "layer3_blocks=3"])
    with pytest.raises(ValueError, match="backbones: unknown 'vgg16'"):
        perf.resolve_config(["preset=minimal", "device=cpu", "backbones=[vgg16]"])
