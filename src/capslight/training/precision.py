"""``trainer.precision=auto``: the Lightning precision that is fastest on the machine the run starts on.

bf16 autocast is not faster everywhere. On a CPU, PyTorch's bf16 convolutions go through oneDNN, whose fast bf16
kernels need the CPU's own bf16 instructions (AVX512-BF16 or AMX); on an AVX2-only CPU they fall back to slow
kernels, and a ResNet-18 forward + backward is several times slower instead of faster (docs/results/precision.md
has both measurements). So ``auto`` picks bf16-mixed where the hardware has native bf16 and full fp32
otherwise (a plain AVX-512 CPU without BF16 was not measured: fp32, the safe side); an explicit value
(``bf16-mixed``, ``32-true``, ``16-mixed``, ...) is passed to Lightning unchanged. The choice is a pure function
of the hardware (no timing probe), so a run repeats itself on the same machine, and ``results.json`` records it
(``precision``).
"""

from __future__ import annotations

__all__ = ["AUTO", "cpu_has_fast_bf16", "resolve_precision"]

AUTO = "auto"


def cpu_has_fast_bf16() -> bool:
    """True where this CPU has native bf16 instructions for oneDNN: AVX512-BF16 or AMX.

    Uses ``torch.cpu._is_avx512_bf16_supported`` and ``torch.cpu._is_amx_tile_supported`` (private, so each is looked
    up defensively: a torch without them counts as no bf16, i.e. fp32, the safe side).
    """
    import torch

    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    for name in probes:
        fn = getattr(torch.cpu, name, None)
        if fn is not None and bool(fn()):
            return True
    return False


def _uses_cuda(accelerator: str) -> bool:
    import torch

    acc = str(accelerator).lower()
    if acc in ("gpu", "cuda"):
        return True
    return acc == "auto" and torch.cuda.is_available()


def resolve_precision(precision: str, accelerator: str = "auto") -> tuple[str, str]:
    """``(lightning_precision, why)`` for a ``trainer.precision`` value and a ``trainer.accelerator``.

    ``auto``: on CUDA ``bf16-mixed`` where ``torch.cuda.is_bf16_supported()`` (Ampere and later), else ``16-mixed``;
    on a CPU ``bf16-mixed`` where :func:`cpu_has_fast_bf16`, else ``32-true``; on any other accelerator (MPS, ...)
    ``32-true``. Any other value is returned as given (Lightning validates it).
    """
    p = str(precision)
    if p != AUTO:
        return p, "set in the config"
    import torch

    acc = str(accelerator).lower()
    if _uses_cuda(acc):
        if torch.cuda.is_bf16_supported():
            return "bf16-mixed", "auto: this CUDA GPU supports bf16"
        return "16-mixed", "auto: this CUDA GPU has no bf16 (fp16 autocast instead)"
    if acc in ("cpu", "auto"):
        if acc == "auto" and getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
            return "32-true", "auto: MPS (Lightning's auto accelerator on this machine): fp32"
        cap = torch.backends.cpu.get_cpu_capability()
        if cpu_has_fast_bf16():
            return "bf16-mixed", f"auto: this CPU has native bf16 (AVX512-BF16 or AMX; capability {cap})"
        return "32-true", f"auto: this CPU has no native bf16 (capability {cap}): bf16 autocast would be slower"
    return "32-true", f"auto: accelerator {accelerator!r}: fp32"
