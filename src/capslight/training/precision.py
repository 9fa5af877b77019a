"""``trainer.precision=auto``: the Lightning precision that is fastest on the machine the run starts on.

bf16 autocast is not faster everywhere. On a CPU, PyTorch's bf16 convolutions go through oneDNN, whose fast bf16
kernels need the CPU's own bf16 instructions (AVX512-BF16 or AMX); on an AVX2-only CPU they fall back to slow
kernels, and a ResNet-18 forward + backward is several times slower instead of faster (docs/results/precision.md
has both measurements). So ``auto`` picks bf16-mixed where the hardware has native bf16 and full fp32
otherwise (a plain AVX-512 CPU without BF16 was not measured: fp32, the safe side); an explicit value
(``bf16-mixed``, ``32-true``, ``16-mixed``, ...) is passed to Lightning unchanged. The choice is a pure function
of the hardware (no timing probe), so a run repeats itself on the same machine, and ``results.json`` records it
(``precision``).

The hardware is what the process is allowed to use. ``ONEDNN_MAX_CPU_ISA`` (or its older name ``DNNL_MAX_CPU_ISA``)
caps the instruction sets of oneDNN's kernels, and ``ATEN_CPU_CAPABILITY`` those of ATen's; below AVX512-BF16 (oneDNN)
or AVX-512 (ATen) bf16 autocast loses its native kernels on any CPU. An AVX512-BF16 CPU with both capped at AVX2
measured a bf16 training step several times slower than fp32 (docs/results/precision.md), so a capped process
counts as a CPU without native bf16. The same two variables are how an AVX2-only CPU is stood in for on a newer
one.
"""

from __future__ import annotations

import os

__all__ = ["AUTO", "cpu_has_fast_bf16", "isa_cap_without_bf16", "resolve_precision"]

AUTO = "auto"

# oneDNN's ISA names (ONEDNN_MAX_CPU_ISA) below AVX512_CORE_BF16, the first with a bf16 dot product: a cap at one
# of these leaves bf16 convolutions without native kernels. AVX2_VNNI_2 (bf16 conversions at AVX2 width) is counted
# with them, the safe side, as a plain AVX-512 CPU is. The other values (AVX512_CORE_BF16, AVX512_CORE_FP16,
# AVX512_CORE_AMX, AVX10_*, ALL, DEFAULT) keep them.
_ONEDNN_ISAS_WITHOUT_BF16 = ("SSE41", "AVX", "AVX2", "AVX2_VNNI", "AVX2_VNNI_2", "AVX512_CORE", "AVX512_CORE_VNNI")
# ATen's capabilities (ATEN_CPU_CAPABILITY) below the AVX-512 ones
_ATEN_CAPS_WITHOUT_AVX512 = ("DEFAULT", "AVX2", "ZVECTOR", "VSX", "SVE256", "SVE")


def isa_cap_without_bf16(environ: dict[str, str] | None = None) -> str | None:
    """The environment variable (``"NAME=value"``) that caps this process's CPU kernels below native bf16, or None.

    Reads ``ONEDNN_MAX_CPU_ISA`` (then ``DNNL_MAX_CPU_ISA``) and ``ATEN_CPU_CAPABILITY``, case-insensitively; an
    unset or empty variable caps nothing.
    """
    env = os.environ if environ is None else environ
    for name in ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA"):
        value = env.get(name, "").strip()
        if value:
            if value.upper() in _ONEDNN_ISAS_WITHOUT_BF16:
                return f"{name}={value}"
            break  # oneDNN reads the first of the two names that is set
    value = env.get("ATEN_CPU_CAPABILITY", "").strip()
    if value and value.upper() in _ATEN_CAPS_WITHOUT_AVX512:
        return f"ATEN_CPU_CAPABILITY={value}"
    return None


def cpu_has_fast_bf16() -> bool:
    """True where this CPU has native bf16 instructions for oneDNN, AVX512-BF16 or AMX, and the process may use them
    (no :func:`isa_cap_without_bf16`).

    Uses ``torch.cpu._is_avx512_bf16_supported`` and ``torch.cpu._is_amx_tile_supported`` (private, so each is looked
    up defensively: a torch without them counts as no bf16, i.e. fp32, the safe side).
    """
    import torch

    if isa_cap_without_bf16() is not None:
        return False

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
        capped = isa_cap_without_bf16()
        if capped is not None:
            return "32-true", f"auto: {capped} caps the CPU kernels below native bf16: bf16 autocast would be slower"
        return "32-true", f"auto: this CPU has no native bf16 (capability {cap}): bf16 autocast would be slower"
    return "32-true", f"auto: accelerator {accelerator!r}: fp32"
