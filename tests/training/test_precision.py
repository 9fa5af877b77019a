"""bf16 autocast + channels_last (the CPU default) gives the same predictions as fp32 NCHW, within stated tolerances.

A tiny setting (ResNet-18, 160x128 real photographs, 128 queries, fixed seed) run once in fp32 with the NCHW
backbone and once under ``torch.autocast(bfloat16)`` with the channels-last backbone, same weights.

Tolerances, chosen from measurement (seeds 0-3, train and eval mode, this file's setting; worst case in brackets):

* unit descriptors (dense maps and ``describe`` at the queries): ``1 - cos <= 3e-3`` [7e-4] and every component
  within 0.03 [0.010]. bf16 keeps 8 mantissa bits (relative rounding 2^-9 = 0.2% per operation); the maps are
  normalised in float32, so the error is what ~20 bf16 layers accumulate, not a rounding of the norm.
* coarse expectation ``xy1_c`` and its cycle ``xy0_c_cycle``: within 2 px [0.77 px], 1/8 of a coarse cell; its std
  within 2% [0.5%]. The expectation over the whole map is continuous in the scores, so it moves little.
* fine window: the window is placed at the coarse *argmax*, which is discontinuous; a random network's coarse
  distribution is flat (std ~ 55 px), so near-ties flip for some queries [agreement 88%-98%]: at least 80% of the
  window centres must agree, and where they do the fine expectation ``xy1_f`` must agree within 0.5 px [0.14 px],
  1/8 of a fine cell. A query whose window moved is not a precision error but a different (equally valid) argmax.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
import torch
from skimage import data as skdata

from capslight.data.transforms import IMAGENET_MEAN, IMAGENET_STD
from capslight.models import CAPSNet

H, W, N = 128, 160, 128
TOL_DESC_COS = 3e-3
TOL_DESC_ABS = 0.03
TOL_COARSE_PX = 2.0
TOL_STD_REL = 0.02
MIN_CENTER_AGREEMENT = 0.8
TOL_FINE_PX = 0.5


def _prep(u8: np.ndarray) -> torch.Tensor:
    x = torch.from_numpy(u8).permute(2, 0, 1).float() / 255
    return (x - torch.tensor(IMAGENET_MEAN)[:, None, None]) / torch.tensor(IMAGENET_STD)[:, None, None]


@pytest.fixture(scope="module")
def pair():
    """Two overlapping crops of a real photograph (a shift of 30 x 20 px before resizing) and uniform queries."""
    img = skdata.astronaut()
    a = cv2.resize(img[0:400, 0:500], (W, H), interpolation=cv2.INTER_AREA)
    b = cv2.resize(img[20:420, 30:530], (W, H), interpolation=cv2.INTER_AREA)
    g = torch.Generator().manual_seed(0)
    q = torch.rand(1, N, 2, generator=g) * torch.tensor([W - 1.0, H - 1.0])
    return _prep(a)[None], _prep(b)[None], q


def _run(mode: str, seed: int, pair):
    x0, x1, q = pair
    torch.manual_seed(seed)
    ref = CAPSNet("resnet18", channels_last=False)
    low = CAPSNet("resnet18", channels_last=True)
    low.load_state_dict(ref.state_dict())
    getattr(ref, mode)()
    getattr(low, mode)()
    with torch.no_grad():
        o32 = ref(x0, x1, q)
        d32 = ref.describe(o32["feats0"], q, (H, W))
        with torch.autocast("cpu", dtype=torch.bfloat16):
            o16 = low(x0, x1, q)
            d16 = low.describe(o16["feats0"], q, (H, W))
    return o32, o16, d32, d16


@pytest.mark.parametrize("mode", ["train", "eval"])
def test_bf16_matches_fp32(mode, pair):
    o32, o16, d32, d16 = _run(mode, seed=0, pair=pair)
    # The bf16 run really ran in bf16: the backbone's raw output dtype under autocast.
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        assert CAPSNet("resnet18", channels_last=True).net(pair[0])["fine"].dtype == torch.bfloat16

    for view in ("feats0", "feats1"):
        for level in ("coarse", "fine"):
            a, b = o32[view][level], o16[view][level]
            assert a.dtype == b.dtype == torch.float32  # normalised in float32 in both runs
            cos = (a * b).sum(1)
            assert float((1 - cos).max()) <= TOL_DESC_COS, (view, level)
            assert float((a - b).abs().max()) <= TOL_DESC_ABS, (view, level)
    assert float((1 - (d32 * d16).sum(-1)).max()) <= TOL_DESC_COS
    assert torch.allclose(d16.norm(dim=-1), torch.ones(1, N), atol=1e-4)

    err = (o32["xy1_c"] - o16["xy1_c"]).norm(dim=-1)
    assert float(err.max()) <= TOL_COARSE_PX, ("xy1_c", float(err.max()))
    rel = (o32["std1_c"] - o16["std1_c"]).abs() / o32["std1_c"]
    assert float(rel.max()) <= TOL_STD_REL

    agree = (o32["center1_f"] == o16["center1_f"]).all(-1)
    assert float(agree.float().mean()) >= MIN_CENTER_AGREEMENT
    # The default cycle (model.matching.cycle=reference) starts at the coarse peak, a discrete choice: where bf16
    # moves the peak by a cell the cycle moves with it, so it is compared where the two peaks agree.
    err = (o32["xy0_c_cycle"] - o16["xy0_c_cycle"]).norm(dim=-1)[agree]
    assert float(err.max()) <= TOL_COARSE_PX, ("xy0_c_cycle", float(err.max()))
    fine_err = (o32["xy1_f"] - o16["xy1_f"]).norm(dim=-1)[agree]
    assert float(fine_err.max()) <= TOL_FINE_PX, float(fine_err.max())
    std_rel = ((o32["std1_f"] - o16["std1_f"]).abs() / o32["std1_f"])[agree]
    assert float(std_rel.max()) <= 5 * TOL_STD_REL  # a 4x4-cell window: fewer cells, larger relative changes
    for out in (o32, o16):
        for key in ("xy1_c", "xy1_f", "std1_c", "std1_f", "xy0_f_cycle"):
            assert torch.isfinite(out[key]).all(), key


def test_precision_is_auto_and_channels_last_on_by_default():
    """The trainer configs ask for precision=auto (resolved per machine, below) and the model for channels_last."""
    from pathlib import Path

    from omegaconf import OmegaConf

    from capslight.config import ModelConfig, TrainerConfig

    conf = Path(__file__).resolve().parents[2] / "conf"

    assert ModelConfig().channels_last is True
    assert TrainerConfig().precision == "auto"
    for name in ("cpu", "gpu", "ddp"):
        assert OmegaConf.load(conf / "trainer" / f"{name}.yaml").precision == "auto", name
    assert OmegaConf.load(conf / "model" / "caps.yaml").channels_last is True


ISA_CAP_VARIABLES = ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA", "ATEN_CPU_CAPABILITY")


@pytest.mark.parametrize(("bf16", "amx", "want"), [(False, False, "32-true"), (True, False, "bf16-mixed"),
                                                   (False, True, "bf16-mixed"), (True, True, "bf16-mixed")])
def test_auto_precision_on_a_cpu_follows_its_native_bf16(monkeypatch, bf16, amx, want):
    """precision=auto on a CPU: bf16-mixed only with AVX512-BF16 or AMX (an AVX2-only CPU measured bf16 slower)."""
    from capslight.training import precision as P

    for name in ISA_CAP_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: bf16, raising=False)
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx, raising=False)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    got, why = P.resolve_precision("auto", "cpu")
    assert got == want and why.startswith("auto")
    assert P.resolve_precision("auto", "auto")[0] == want  # no GPU: Lightning's auto accelerator is the CPU
    assert P.cpu_has_fast_bf16() is (bf16 or amx)


def test_auto_precision_without_the_private_probes_is_fp32(monkeypatch):
    from capslight.training import precision as P

    for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported"):
        monkeypatch.delattr(torch.cpu, name, raising=False)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert P.cpu_has_fast_bf16() is False
    assert P.resolve_precision("auto", "cpu")[0] == "32-true"


@pytest.mark.parametrize(("bf16_gpu", "want"), [(True, "bf16-mixed"), (False, "16-mixed")])
def test_auto_precision_on_cuda(monkeypatch, bf16_gpu, want):
    from capslight.training import precision as P

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda *a, **k: bf16_gpu)
    assert P.resolve_precision("auto", "gpu")[0] == want
    assert P.resolve_precision("auto", "auto")[0] == want


@pytest.mark.parametrize("value", ["32-true", "bf16-mixed", "16-mixed", "64-true"])
def test_an_explicit_precision_passes_through(value):
    from capslight.training.precision import resolve_precision

    assert resolve_precision(value, "cpu") == (value, "set in the config")


@pytest.mark.parametrize(("environ", "want"), [
    ({}, None),
    ({"ONEDNN_MAX_CPU_ISA": ""}, None),
    ({"ONEDNN_MAX_CPU_ISA": "AVX2"}, "ONEDNN_MAX_CPU_ISA=AVX2"),
    ({"ONEDNN_MAX_CPU_ISA": "avx512_core"}, "ONEDNN_MAX_CPU_ISA=avx512_core"),  # AVX-512 without its BF16
    ({"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_BF16"}, None),
    ({"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_AMX"}, None),
    ({"ONEDNN_MAX_CPU_ISA": "ALL"}, None),
    ({"DNNL_MAX_CPU_ISA": "AVX2"}, "DNNL_MAX_CPU_ISA=AVX2"),  # oneDNN's older name
    ({"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_BF16", "DNNL_MAX_CPU_ISA": "AVX2"}, None),  # the newer name wins
    ({"ATEN_CPU_CAPABILITY": "avx2"}, "ATEN_CPU_CAPABILITY=avx2"),
    ({"ATEN_CPU_CAPABILITY": "default"}, "ATEN_CPU_CAPABILITY=default"),
    ({"ATEN_CPU_CAPABILITY": "avx512"}, None),
    ({"ONEDNN_MAX_CPU_ISA": "AVX512_CORE_BF16", "ATEN_CPU_CAPABILITY": "avx2"}, "ATEN_CPU_CAPABILITY=avx2"),
])
def test_isa_caps_below_native_bf16_are_named(environ, want):
    """The environment variables that cap the CPU kernels below native bf16 (each value as oneDNN / ATen spell it)."""
    from capslight.training.precision import isa_cap_without_bf16

    assert isa_cap_without_bf16(environ) == want


def test_auto_precision_is_fp32_where_the_isa_is_capped_below_bf16(monkeypatch):
    """A CPU with native bf16 whose kernels are capped at AVX2 (how an AVX2-only CPU is stood in for) trains in
    fp32 under auto, and says which variable decided it; the cap lifted, auto is bf16 again."""
    from capslight.training import precision as P

    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: True, raising=False)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    for name in ISA_CAP_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    assert P.resolve_precision("auto", "cpu")[0] == "bf16-mixed"
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX2")
    assert P.cpu_has_fast_bf16() is False
    got, why = P.resolve_precision("auto", "cpu")
    assert got == "32-true" and "ONEDNN_MAX_CPU_ISA=AVX2" in why
    assert P.resolve_precision("bf16-mixed", "cpu")[0] == "bf16-mixed"  # an explicit value is still obeyed


def test_aten_cpu_capability_is_the_variable_torch_reads():
    """The ATen variable that isa_cap_without_bf16 reads is the one torch obeys: a fresh interpreter with it set to
    avx2 reports that capability (a real torch, not a mock)."""
    import subprocess
    import sys

    cap = torch.backends.cpu.get_cpu_capability()
    if cap not in ("AVX2", "AVX512"):
        pytest.skip(f"this CPU's ATen capability is {cap}, not AVX2 or AVX-512")
    code = "import torch; print(torch.backends.cpu.get_cpu_capability())"
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "avx2"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "AVX2"


def test_make_cpu_isa_avx2_caps_the_kernels_and_auto_trains_in_fp32():
    """`make <target> CPU_ISA=avx2` exports both caps to every command it runs (the real make, the repository's own
    Makefile), a process under them resolves precision=auto to fp32, and any other CPU_ISA is refused by name."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    make = shutil.which("make")
    if make is None:
        pytest.skip("no make on PATH")
    repo = Path(__file__).resolve().parents[2]
    env = {k: v for k, v in os.environ.items() if k not in ISA_CAP_VARIABLES}
    show = ["--eval", 'show-isa: ; @echo "$$ATEN_CPU_CAPABILITY|$$ONEDNN_MAX_CPU_ISA"', "show-isa"]

    def run(*args):
        return subprocess.run([make, "-s", "-C", str(repo), *show, *args], env=env, capture_output=True, text=True)

    assert run("CPU_ISA=avx2").stdout.strip() == "avx2|AVX2"
    assert run().stdout.strip() == "|"
    bad = run("CPU_ISA=avx512")
    assert bad.returncode != 0 and "CPU_ISA=avx512 is not supported" in bad.stderr
    code = "from capslight.training.precision import resolve_precision; print(resolve_precision('auto', 'cpu')[0])"
    capped = {**env, "ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2"}
    out = subprocess.run([sys.executable, "-c", code], env=capped, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "32-true"
