"""Speed and memory benchmarks of capslight: ``make bench`` / ``python -m capslight.perf [key=value ...]``.

Writes ``<out>/<device>-<preset>.json`` and ``.md`` (default ``out=experiments/bench``) and prints the table with
the machine it ran on. Sections (``sections=[train,precision,queries,extract,mnn,loader]``):

* ``train`` - per backbone x image size x batch: a whole training step (forward, loss, backward, Adam) and its two
  parts measured separately: the backbone (``CAPSNet.features`` of both images, forward + backward) and the
  matching layer + loss (``CAPSNet.forward_from_features`` on precomputed feature maps + the loss, forward +
  backward);
* ``precision`` - fp32 / bf16 autocast x NCHW / channels_last on the backbone (forward + backward, and the dense
  forward alone);
* ``queries`` - matching + loss at several query counts, for the real fine-window matcher with its default
  ``window_impl`` (``capslight``: ``auto``), forced onto each of its two paths (``dense_window``,
  ``lowmem_window``, see :func:`capslight.models.matching_layer.match_window`) and for a straightforward reference that
  samples every window cell's descriptor (``(B, N, n*n, C)``, see :func:`naive_match_window`); shows how memory
  scales with the number of queries;
* ``extract`` - one image at ``extract_size`` with ``num_keypoints`` SIFT keypoints: SIFT detection, the dense
  forward, descriptors at the keypoints, and ``CAPS.extract`` end to end (images/s);
* ``mnn`` - ``mutual_nn_match`` of ``mnn_size x mnn_size`` descriptors;
* ``loader`` - the training data loader's pairs/s with 0 and 2 workers.

Timing: ``warmup`` iterations are run and discarded, then the median of ``iters``; on CUDA every timed region is
bracketed by ``torch.cuda.synchronize()``. Inputs of ``train``/``precision``/``queries`` are synthetic tensors
with the shapes of a real batch (timing does not depend on the pixels); ``extract`` uses a real photograph.

Peak memory: on CUDA ``torch.cuda.max_memory_allocated`` minus what was allocated before the measured region. On
CPU, where torch has no allocation counter (and ``tracemalloc`` does not see torch's allocations), every memory
row runs in a **fresh subprocess** with glibc's mmap threshold pinned to 64 KiB (``MALLOC_MMAP_THRESHOLD_``, so
every tensor buffer is its own mapping, returned to the OS when freed, and the resident set follows the live
tensors); the peak resident set (``VmHWM``) is reset to the current one right before the measured region
(``/proc/self/clear_refs``) and read afterwards: the reported value is peak RSS minus the RSS before the
region. Where ``clear_refs`` is not writable, the ``ru_maxrss`` high-water mark is used instead (an upper bound
of the baseline, so the delta can only be under-estimated; the row says which method was used).

Presets: ``quick`` (ResNet-18, 320x240, batch 2, few iterations; the default on a CPU), ``full`` (ResNet-18 and
ResNet-50, 320x240 and 640x480, batch 2 and 6; the default on CUDA), ``minimal`` (tiny sizes, one iteration: the
smoke test). Any preset value can be overridden, e.g. ``python -m capslight.perf preset=full backbones=[resnet18]
iters=3`` (``--help`` lists the keys).

Layout (one module per job): :mod:`~capslight.perf.config` (options, presets), :mod:`~capslight.perf.measure`
(timing, peak memory, machine), :mod:`~capslight.perf.worker` (one measurement per subprocess),
:mod:`~capslight.perf.steps` (the measured training-step parts), :mod:`~capslight.perf.baselines` (baseline
window matchers), the sections :mod:`~capslight.perf.train_step`, :mod:`~capslight.perf.precision`,
:mod:`~capslight.perf.queries`, :mod:`~capslight.perf.extract`, :mod:`~capslight.perf.mnn`,
:mod:`~capslight.perf.loader`, then :mod:`~capslight.perf.report` (targets, markdown) and :mod:`~capslight.perf.cli`.
"""

from capslight.perf.baselines import NaiveWindowMatcher, lowmem_match_window, naive_match_window
from capslight.perf.cli import main, run_bench
from capslight.perf.config import PRESETS, SECTIONS, BenchConfig, resolve_config
from capslight.perf.loader import loader_throughput
from capslight.perf.measure import PeakMemory, machine_info, time_fn, time_interleaved
from capslight.perf.report import evaluate_targets, to_markdown
from capslight.perf.steps import run_worker, synthetic_batch

__all__ = [
    "BenchConfig", "PRESETS", "SECTIONS", "resolve_config", "machine_info", "synthetic_batch", "time_fn",
    "time_interleaved", "PeakMemory", "naive_match_window", "NaiveWindowMatcher", "lowmem_match_window",
    "loader_throughput", "run_worker", "run_bench", "evaluate_targets", "to_markdown", "main",
]
