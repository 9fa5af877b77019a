"""The differentiable matching layer of CAPS (Sec. 3.2): pure functions plus a thin ``nn.Module``.

For a query descriptor ``d`` and a map ``M`` of image 1, the match distribution over the map's cells is ``p(x)
= softmax_x(s(d, M(x)) / T)`` with ``s`` the correlation ``d . M(x)`` (the paper) or the negative Euclidean
distance ``-||d - M(x)||``. The predicted match is the expectation ``sum_x p(x) x`` (pixels of the image) and
the uncertainty is the total variance ``sum_x p(x) ||x - E[x]||^2`` (trace of the covariance) with ``std =
sqrt(var)`` (``std_mode="total_px"``, capslight's) or, as the authors' implementation does, ``std =
sqrt(var_x) + sqrt(var_y)`` in normalised image units (``std_mode="reference"``, see :func:`match_std`).

Two versions:

* :func:`match_full` - over every cell of the map (the coarse level; the fine level of the ``no_c2f``
  ablation);
* :func:`match_window` - over an ``n x n`` window of cells of the fine map (Sec. 3.3). The window lies on the
  map's integer grid: it is the block of cells whose centre is nearest the requested centre, shifted to lie
  inside the map (``window="grid"``). Its side ``n`` is even (:func:`window_size`), so that a window placed at a
  coarse cell centre is centred on it exactly. Two implementations of the window's scores, same values and
  gradients:

  - ``dense``: each query is correlated with the *whole* map in one batched matmul ``(B, N, C) x (B, C, h*w)``
    and the window's cells are gathered from those scores. Fast (one large matmul, bf16 under autocast), but
    the ``(B, N, h*w)`` scores and their dense gradient are ``h*w / (n*n)`` times more than the window needs
    (75x at 320x240, 300x at 640x480);
  - ``lowmem``: :class:`WindowCorrelation`, a custom autograd function that gathers only the window cells'
    descriptors, in chunks of cells, and saves only its inputs: the graph holds ``(B, N, n*n)`` scores, and the
    temporaries are one chunk. Slower per query (gathers and scatter-adds instead of one matmul);
  - ``auto`` (the default) takes ``dense`` while ``B * N * h * w <= dense_max_elems`` and ``lowmem`` above.
* :func:`match_window_reference` - the authors' window (``window="reference"``): ``int(f h) x int(f w)`` bilinear
  samples spaced evenly over ``+-f`` normalised units around the centre (``f = window_frac``), not on the cell grid
  and free to leave the map, where zero padding gives them a zero descriptor (and so probability).

Pixel convention (``align_corners``, :mod:`capslight.geometry`): capslight's cell centres ``s j + (s - 1) / 2``
or the authors' ``j (W - 1) / (w - 1)``; it also sets the normalised units of ``std_mode="reference"`` (``2 / W``
or ``2 / (W - 1)`` per pixel) and the reference window's extent and sampling.

Numerics: the scores may come out of a bf16 matmul under autocast; the softmax, expectation and variance
always run in (at least) float32 with autocast disabled, so that pixel coordinates up to thousands keep
sub-pixel precision; float64 inputs stay float64 throughout. The variance is computed on centred coordinates
(whole map) or in two passes (window) to limit cancellation. ``variance="one_pass"`` (with ``std_mode="reference"``)
is the authors' ``E[u^2] - E[u]^2`` per axis in normalised units instead: in float32 it cancels to rounding noise
(about ``1e-7``, so a std of about ``3e-4``, or the ``1e-10`` clamp) for a sharply peaked match, and the ``1/sigma``
weights of the loss follow that noise; the switch reproduces it (docs/reference-differences.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from capslight.geometry import (
    ALIGN_CORNERS,
    feature_to_image,
    image_to_feature,
    normalized_to_pixel,
    pixel_to_normalized,
)

__all__ = [
    "SIMILARITIES",
    "MatchResult",
    "similarity_scores",
    "softmax_expectation",
    "cell_centers",
    "STD_MODES",
    "VARIANCES",
    "WINDOW_MODES",
    "match_std",
    "reference_std",
    "axis_variance",
    "one_pass_axis_variance",
    "reference_cell_grid",
    "window_size",
    "window_origin",
    "window_cells",
    "match_full",
    "WINDOW_IMPLS",
    "WINDOW_DENSE_MAX_ELEMS",
    "WindowCorrelation",
    "window_correlation",
    "resolve_window_impl",
    "match_window",
    "reference_window_offsets",
    "match_window_reference",
    "Matcher",
]

SIMILARITIES = ("correlation", "neg_distance")
WINDOW_IMPLS = ("auto", "dense", "lowmem")
STD_MODES = ("total_px", "reference")
VARIANCES = ("two_pass", "one_pass")  # how std_mode=reference gets its per-axis variance (module docstring)
WINDOW_MODES = ("grid", "reference")
# ``auto``: dense window scores up to this many elements of the whole-map scores ``B * N * h * w``, the low-memory
# path above. Measured (matching + loss forward + backward, ResNet-18 maps, bf16 autocast, 1 CPU thread, batch 2 at
# 320x240, a 60x80 fine map; docs/results/performance.md): at 500 queries (4.8M) dense 49 MiB / 0.13-0.17 s, lowmem
# 40 MiB / 0.17 s; at 1000 (9.6M) dense 104 MiB, lowmem 50 MiB; at 2000 (19.2M) dense 214 MiB / 0.59-0.64 s,
# lowmem 69 MiB / 0.62-0.63 s. Dense only pays off on small steps, where its peak is within 10 MiB of lowmem's;
# 5M keeps it for the bench's 500-query batch of 2 and switches for anything larger (data=synth is 9.6M).
WINDOW_DENSE_MAX_ELEMS = 5_000_000


@dataclass
class MatchResult:
    """Output of the matching layer for ``N`` queries.

    Attributes:
        xy: ``(B, N, 2)`` expected location in image pixels (differentiable).
        var: ``(B, N)`` total variance in pixels^2.
        std: ``(B, N)`` the uncertainty of :func:`match_std` (``sqrt(var)`` in pixels by default).
        peak_xy: ``(B, N, 2)`` pixel centre of the most probable cell (detached).
        peak_prob: ``(B, N)`` probability of that cell (detached).
    """

    xy: torch.Tensor
    var: torch.Tensor
    std: torch.Tensor
    peak_xy: torch.Tensor
    peak_prob: torch.Tensor


def _check_desc_map(desc: torch.Tensor, fmap: torch.Tensor) -> None:
    if desc.ndim != 3 or fmap.ndim != 4:
        raise ValueError(f"desc must be (B, N, C) and fmap (B, C, h, w); got desc {tuple(desc.shape)}, "
                         f"fmap {tuple(fmap.shape)}")
    if desc.shape[0] != fmap.shape[0]:
        raise ValueError(f"batch sizes differ: desc has {desc.shape[0]}, fmap has {fmap.shape[0]}")
    if desc.shape[2] != fmap.shape[1]:
        raise ValueError(f"descriptor dims differ: desc has {desc.shape[2]}, fmap has {fmap.shape[1]}")


def _check_window_args(desc0: torch.Tensor, fmap1: torch.Tensor, center_xy: torch.Tensor, similarity: str) -> None:
    if center_xy.shape != (*desc0.shape[:2], 2):
        raise ValueError(f"center_xy must be (B, N, 2) = {(*desc0.shape[:2], 2)}; "
                         f"got {tuple(center_xy.shape)}")
    _check_desc_map(desc0, fmap1)
    if similarity not in SIMILARITIES:
        raise ValueError(f"similarity={similarity!r} is not one of {SIMILARITIES}")


def similarity_scores(desc: torch.Tensor, fmap: torch.Tensor,
                      similarity: str = "correlation") -> torch.Tensor:
    """Scores ``(B, N, h*w)`` of descriptors ``desc (B, N, C)`` against every cell of ``fmap (B, C, h, w)``.

    ``correlation``: ``d . M(x)``; ``neg_distance``: ``-||d - M(x)||`` (from the same matmul).
    """
    _check_desc_map(desc, fmap)
    if similarity not in SIMILARITIES:
        raise ValueError(f"similarity={similarity!r} is not one of {SIMILARITIES}")
    flat = fmap.flatten(2)  # (B, C, h*w)
    corr = torch.bmm(desc, flat)
    if similarity == "correlation":
        return corr
    corr = corr.float() if corr.dtype in (torch.float16, torch.bfloat16) else corr
    sq = desc.pow(2).sum(-1, keepdim=True).to(corr.dtype) + flat.pow(2).sum(1)[:, None, :].to(corr.dtype)
    # The clamp keeps sqrt's gradient finite where a descriptor equals a map cell exactly.
    return -torch.sqrt((sq - 2 * corr).clamp_min(1e-12))


def softmax_expectation(scores: torch.Tensor, coords: torch.Tensor, temperature: float = 1.0):
    """Softmax over the last axis, expectation and total variance of the locations.

    Args:
        scores: ``(B, N, K)`` similarity scores of ``K`` candidate locations.
        coords: ``(K, 2)`` or ``(B, N, K, 2)`` pixel coordinates of the candidates.
        temperature: scores are divided by it (> 0).

    Returns:
        ``(prob (B, N, K), mean (B, N, 2), var (B, N))`` in ``promote(scores.dtype, float32)``.
    """
    if temperature <= 0:
        raise ValueError(f"temperature={temperature} must be > 0")
    if scores.ndim != 3:
        raise ValueError(f"scores must be (B, N, K); got {tuple(scores.shape)}")
    dtype = torch.promote_types(scores.dtype, torch.float32)
    with torch.autocast(device_type=scores.device.type, enabled=False):
        s = scores.to(dtype) / temperature
        prob = torch.softmax(s, dim=-1)
        c = coords.to(dtype)
        if c.ndim == 2:
            # Shared candidates (a whole map): matmuls instead of a (B, N, K, 2) tensor. Coordinates are
            # centred on their centroid first, so E|x|^2 - |E x|^2 cancels on values <= (W/2)^2, not W^2.
            c0 = c.mean(0)
            cc = c - c0
            mean_c = prob @ cc  # (B, N, 2); autocast is off, so this matmul stays in float32
            var = (prob @ cc.pow(2).sum(-1)[:, None]).squeeze(-1) - mean_c.pow(2).sum(-1)
            var = var.clamp_min(0.0)
            mean = mean_c + c0
        else:
            # Per-query candidates (a window): two passes, (B, N, n*n, 2) is small.
            mean = (prob[..., None] * c).sum(-2)
            var = (prob * (c - mean[..., None, :]).pow(2).sum(-1)).sum(-1)
    return prob, mean, var


def cell_centers(h: int, w: int, stride: int, device=None, dtype=torch.float32,
                 align_corners: bool = ALIGN_CORNERS) -> torch.Tensor:
    """Pixel centres ``(h*w, 2)`` (x, y) of the cells of an ``h x w`` map of the given stride, row-major.

    ``align_corners=True``: the authors' grid, ``linspace(-1, 1, w)`` normalised units taken to pixels of the
    ``h*s x w*s`` extent (cell ``j`` at ``j (W - 1) / (w - 1)``).
    """
    if align_corners:
        return normalized_to_pixel(reference_cell_grid(h, w, device, dtype), (h * stride, w * stride), True)
    ys, xs = torch.meshgrid(torch.arange(h, device=device, dtype=dtype),
                            torch.arange(w, device=device, dtype=dtype), indexing="ij")
    return feature_to_image(torch.stack([xs, ys], -1).reshape(-1, 2), stride)


def reference_cell_grid(h: int, w: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """The authors' normalised cell centres ``(h*w, 2)`` (x, y; row-major): ``linspace(-1, 1, w) x linspace(-1, 1, h)``
    (``align_corners=True``)."""
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, device=device, dtype=dtype),
                            torch.linspace(-1, 1, w, device=device, dtype=dtype), indexing="ij")
    return torch.stack([xs, ys], -1).reshape(-1, 2)


def axis_variance(prob: torch.Tensor, coords: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
    """Per-axis variance ``(B, N, 2)`` of the candidates ``coords`` (``(K, 2)`` or ``(B, N, K, 2)``) under ``prob
    (B, N, K)`` around ``mean (B, N, 2)`` (two passes: ``sum_k p_k (c_k - mean)^2``), in ``prob``'s dtype."""
    with torch.autocast(device_type=prob.device.type, enabled=False):
        d = coords.to(prob.dtype) - mean[..., None, :]  # (B, N, K, 2), broadcast for shared coords
        return (prob[..., None] * d.pow(2)).sum(-2)


def one_pass_axis_variance(prob: torch.Tensor, coords_norm: torch.Tensor) -> torch.Tensor:
    """The authors' per-axis variance ``(B, N, 2)`` in normalised units: ``sum_k p_k u_k^2 - (sum_k p_k u_k)^2`` of
    the candidates' normalised coordinates ``u = coords_norm`` (``(K, 2)`` or ``(B, N, K, 2)``), in their order of
    operations. Unclamped: it can round below 0 (module docstring). In float32 the result of a sharp match depends
    on the last bits of ``u``, so the callers pass the normalised grid itself, not one converted back from pixels."""
    with torch.autocast(device_type=prob.device.type, enabled=False):
        u = coords_norm.to(prob.dtype)
        p = prob[..., None]
        mean_u = (u * p).sum(-2)
        return (u.pow(2) * p).sum(-2) - mean_u.pow(2)


def reference_std(var_xy_norm: torch.Tensor) -> torch.Tensor:
    """``sqrt(var_x) + sqrt(var_y)`` of per-axis variances ``(B, N, 2)`` in normalised units, each clamped at 1e-10."""
    return torch.sqrt(var_xy_norm.clamp_min(1e-10)).sum(-1)


def match_std(var: torch.Tensor, std_mode: str = "total_px", var_xy: torch.Tensor | None = None,
              image_hw: tuple[int, int] | None = None, align_corners: bool = ALIGN_CORNERS) -> torch.Tensor:
    """The uncertainty ``(B, N)`` of a match distribution.

    * ``total_px`` (capslight): ``sqrt(var)`` with ``var (B, N)`` the total variance in pixels^2 (clamped at
      1e-12 so that a one-hot distribution keeps a finite gradient);
    * ``reference`` (the authors' implementation): ``sqrt(var_x) + sqrt(var_y)`` of ``var_xy (B, N, 2)`` converted
      to normalised image units, in which the ``W x H`` image ``image_hw`` spans 2 (a pixel is ``2 / W`` in x and
      ``2 / H`` in y, the :func:`~capslight.geometry.pixel_to_normalized` scale; ``2 / (W - 1)`` and ``2 / (H - 1)``
      with ``align_corners``), each variance clamped at 1e-10 (:func:`reference_std`).
    """
    if std_mode == "total_px":
        return torch.sqrt(var.clamp_min(1e-12))
    if std_mode != "reference":
        raise ValueError(f"std_mode={std_mode!r} is not one of {STD_MODES}")
    if var_xy is None or image_hw is None:
        raise ValueError("std_mode='reference' needs the per-axis variance var_xy and image_hw")
    h, w = image_hw
    sw, sh = (w - 1, h - 1) if align_corners else (w, h)
    scale = var_xy.new_tensor([(2.0 / sw) ** 2, (2.0 / sh) ** 2])
    return reference_std(var_xy * scale)


def window_size(fine_hw: tuple[int, int], window_frac: float) -> int:
    """Side ``n`` (cells) of the square fine window: the even number nearest ``window_frac * min(h, w)`` (ties
    upwards), at least 2, at most ``min(h, w)``.

    Even, because the window is placed at a coarse cell centre (the coarse argmax): a stride-16 cell is centred
    between two stride-4 cells (fine coordinate ``4 j + 1.5``; a stride-8 cell at ``2 j + 0.5``), where an even
    block of fine cells is centred exactly, while an odd one has to round the tie and sits half a fine cell (2 px)
    down and to the right.
    """
    if not 0 < window_frac <= 1:
        raise ValueError(f"window_frac={window_frac} must be in (0, 1]")
    x = window_frac * min(fine_hw)
    return min(max(2, 2 * int(math.floor(x / 2 + 0.5))), min(fine_hw))


def window_origin(center_xy: torch.Tensor, n: int, map_hw: tuple[int, int], stride: int,
                  align_corners: bool = ALIGN_CORNERS) -> torch.Tensor:
    """Integer ``(col, row)`` ``(B, N, 2)`` of the top-left cell of the ``n x n`` window around ``center_xy``.

    The window is the block of cells whose centre is nearest ``center_xy`` (pixels), shifted inside the map.
    """
    h, w = map_hw
    if n > min(h, w):
        raise ValueError(f"window of {n} cells does not fit a {h}x{w} map")
    c = center_xy.detach()
    c = c if c.dtype == torch.float64 else c.float()
    uv = image_to_feature(c, stride, align_corners, map_hw) - (n - 1) / 2.0
    o = torch.floor(uv + 0.5).long()
    lim = torch.tensor([w - n, h - n], device=o.device)
    return torch.minimum(o.clamp_min(0), lim)


def window_cells(origin: torch.Tensor, n: int, map_w: int, stride: int, dtype=torch.float32,
                 align_corners: bool = ALIGN_CORNERS, map_h: int | None = None):
    """Flat cell indices ``(B, N, n*n)`` and pixel centres ``(B, N, n*n, 2)`` (``dtype``) of the windows at ``origin``
    (``align_corners=True`` needs the map's height ``map_h`` too)."""
    r = torch.arange(n, device=origin.device)
    dy, dx = torch.meshgrid(r, r, indexing="ij")
    off = torch.stack([dx, dy], -1).reshape(-1, 2)  # (n*n, 2) as (col, row)
    cells = origin[..., None, :] + off  # (B, N, n*n, 2)
    idx = cells[..., 1] * map_w + cells[..., 0]
    map_hw = None if map_h is None else (map_h, map_w)
    return idx, feature_to_image(cells.to(dtype), stride, align_corners, map_hw)


def _result(prob: torch.Tensor, mean: torch.Tensor, var: torch.Tensor, coords: torch.Tensor,
            std_mode: str = "total_px", image_hw: tuple[int, int] | None = None, variance: str = "two_pass",
            align_corners: bool = ALIGN_CORNERS, coords_norm: torch.Tensor | None = None) -> MatchResult:
    with torch.no_grad():
        pmax, imax = prob.max(-1)
        if coords.ndim == 2:
            peak = coords[imax].to(mean.dtype)
        else:
            sel = imax[..., None, None].expand(*imax.shape, 1, 2)
            peak = coords.gather(-2, sel).squeeze(-2).to(mean.dtype)
    if variance == "one_pass":
        if std_mode != "reference":
            raise ValueError(f"variance='one_pass' is the authors' form of std_mode='reference' (got {std_mode!r})")
        u = pixel_to_normalized(coords, image_hw, align_corners) if coords_norm is None else coords_norm
        std = reference_std(one_pass_axis_variance(prob, u))
    elif variance != "two_pass":
        raise ValueError(f"variance={variance!r} is not one of {VARIANCES}")
    else:
        var_xy = axis_variance(prob, coords, mean) if std_mode == "reference" else None
        std = match_std(var, std_mode, var_xy, image_hw, align_corners)
    return MatchResult(xy=mean, var=var, std=std, peak_xy=peak, peak_prob=pmax)


def match_full(desc0: torch.Tensor, fmap1: torch.Tensor, stride: int, temperature: float = 1.0,
               similarity: str = "correlation", std_mode: str = "total_px", variance: str = "two_pass",
               align_corners: bool = ALIGN_CORNERS) -> MatchResult:
    """Match ``desc0 (B, N, C)`` against every cell of ``fmap1 (B, C, h, w)`` (a map of the given stride).

    Memory ``O(B * N * h * w)``. ``std_mode``, ``variance``: see :func:`match_std` and the module docstring (the
    image is the map's extent ``h*s x w*s``); ``align_corners``: the pixel convention of the cell centres.
    """
    scores = similarity_scores(desc0, fmap1, similarity)
    h, w = fmap1.shape[-2:]
    dt = torch.promote_types(scores.dtype, torch.float32)
    coords = cell_centers(h, w, stride, device=fmap1.device, dtype=dt, align_corners=align_corners)
    prob, mean, var = softmax_expectation(scores, coords, temperature)
    grid = reference_cell_grid(h, w, fmap1.device, dt) if align_corners and variance == "one_pass" else None
    return _result(prob, mean, var, coords, std_mode, (h * stride, w * stride), variance, align_corners, grid)


class WindowCorrelation(torch.autograd.Function):
    """``scores[b, q, k] = desc[b, q] . fmap[b, :, idx[b, q, k]]`` without a ``(B, N, K, C)`` tensor in the graph.

    Inputs: ``desc (B, N, C)``, ``fmap (B, C, h, w)``, ``idx (B, N, K)`` flat cell indices (long), ``chunk_elems``
    (elements of one chunk's gathered descriptors ``(B, N, k, C)``). Forward and backward loop over chunks of the
    ``K`` window *cells* (never over queries); the backward recomputes what it needs from the saved inputs (the
    descriptors' gradient as an ``embedding_bag`` weighted by the scores' gradient). Memory: ``O(B N K)`` for
    the scores plus one chunk of temporaries, and one ``(B*h*w, C)`` copy of the map.
    """

    @staticmethod
    def forward(ctx, desc, fmap, idx, chunk_elems: int):
        b, n, c = desc.shape
        hw = fmap.shape[-2] * fmap.shape[-1]
        table = fmap.flatten(2).transpose(1, 2).reshape(b * hw, c)  # (B*h*w, C): one copy of the map
        gidx = idx + torch.arange(b, device=idx.device)[:, None, None] * hw  # (B, N, K) rows of the table
        k_total = idx.shape[-1]
        kc = max(1, min(k_total, chunk_elems // max(1, b * n * c)))
        out = desc.new_empty(b, n, k_total)
        d_row = desc[..., None, :]  # (B, N, 1, C): (1, C) x (C, k) per query is the faster batched product
        for s in range(0, k_total, kc):
            rows = table.index_select(0, gidx[..., s:s + kc].reshape(-1)).view(b, n, -1, c)
            out[..., s:s + kc] = torch.matmul(d_row, rows.transpose(-1, -2)).squeeze(-2)
        ctx.save_for_backward(desc, table, gidx)
        ctx.map_shape, ctx.kc = fmap.shape, kc
        return out

    @staticmethod
    def backward(ctx, grad):
        desc, table, gidx = ctx.saved_tensors
        b, n, c = desc.shape
        bb, cc, h, w = ctx.map_shape
        grad = grad.to(desc.dtype).contiguous()
        k_total = gidx.shape[-1]
        grad_desc = grad_fmap = None
        if ctx.needs_input_grad[0]:
            # grad_desc[q] = sum_k grad[q, k] * table[gidx[q, k]]: a weighted bag of rows, which embedding_bag
            # computes fused (no gathered rows in memory; ~15x faster than gather + batched product).
            grad_desc = F.embedding_bag(gidx.reshape(-1, k_total), table, mode="sum",
                                        per_sample_weights=grad.reshape(-1, k_total)).view(b, n, c)
        if ctx.needs_input_grad[1]:
            grad_table = torch.zeros_like(table)
            for s in range(0, k_total, ctx.kc):
                g = grad[..., s:s + ctx.kc]  # (B, N, k)
                grad_table.index_add_(0, gidx[..., s:s + ctx.kc].reshape(-1),
                                      (g[..., None] * desc[:, :, None, :]).reshape(-1, c))
            grad_fmap = grad_table.view(bb, h * w, cc).transpose(1, 2).reshape(bb, cc, h, w)
        return grad_desc, grad_fmap, None, None


def window_correlation(desc: torch.Tensor, fmap: torch.Tensor, idx: torch.Tensor,
                       chunk_elems: int = 2**22) -> torch.Tensor:
    """Correlations ``(B, N, K)`` of ``desc (B, N, C)`` with the cells ``idx (B, N, K)`` of ``fmap (B, C, h, w)``.

    Low-memory (:class:`WindowCorrelation`); runs in ``promote(desc, fmap)`` with autocast off (a gather and a
    small dot product per cell: bf16 would save no matmul time and lose precision).
    """
    _check_desc_map(desc, fmap)
    if idx.shape[:2] != desc.shape[:2] or idx.ndim != 3:
        raise ValueError(f"idx must be (B, N, K) with (B, N) = {tuple(desc.shape[:2])}; got {tuple(idx.shape)}")
    if chunk_elems < 1:
        raise ValueError(f"chunk_elems={chunk_elems} must be >= 1")
    dt = torch.promote_types(desc.dtype, fmap.dtype)
    with torch.autocast(device_type=desc.device.type, enabled=False):
        return WindowCorrelation.apply(desc.to(dt), fmap.to(dt), idx, int(chunk_elems))


def _window_scores_lowmem(desc: torch.Tensor, fmap: torch.Tensor, idx: torch.Tensor, similarity: str,
                          chunk_elems: int) -> torch.Tensor:
    corr = window_correlation(desc, fmap, idx, chunk_elems)
    if similarity == "correlation":
        return corr
    # -||d - m|| = -sqrt(|d|^2 + |m|^2 - 2 d.m) as in similarity_scores; |m|^2 is gathered from a (B, h*w) map.
    b, n, k = idx.shape
    with torch.autocast(device_type=desc.device.type, enabled=False):
        sq_map = fmap.to(corr.dtype).pow(2).sum(1).flatten(1).gather(1, idx.reshape(b, n * k)).view(b, n, k)
        sq = desc.to(corr.dtype).pow(2).sum(-1, keepdim=True) + sq_map
        return -torch.sqrt((sq - 2 * corr).clamp_min(1e-12))


def resolve_window_impl(impl: str, batch: int, num_queries: int, map_hw: tuple[int, int],
                        dense_max_elems: int = WINDOW_DENSE_MAX_ELEMS) -> str:
    """``dense`` or ``lowmem``: ``auto`` is ``dense`` while ``batch * num_queries * h * w <= dense_max_elems``."""
    if impl not in WINDOW_IMPLS:
        raise ValueError(f"window_impl={impl!r} is not one of {WINDOW_IMPLS}")
    if impl != "auto":
        return impl
    return "dense" if batch * num_queries * map_hw[0] * map_hw[1] <= dense_max_elems else "lowmem"


def match_window(desc0: torch.Tensor, fmap1: torch.Tensor, center_xy: torch.Tensor, n: int, stride: int,
                 temperature: float = 1.0, similarity: str = "correlation", impl: str = "auto",
                 dense_max_elems: int = WINDOW_DENSE_MAX_ELEMS, chunk_elems: int = 2**22,
                 std_mode: str = "total_px", variance: str = "two_pass",
                 align_corners: bool = ALIGN_CORNERS) -> MatchResult:
    """Match ``desc0 (B, N, C)`` in the ``n x n`` window of ``fmap1 (B, C, h, w)`` around ``center_xy``.

    ``center_xy`` (pixels) only places the window; no gradient flows through it. ``impl``: ``dense`` (whole-map
    scores, then gather; memory ``O(B N h w)``), ``lowmem`` (window scores only, :class:`WindowCorrelation`;
    memory ``O(B N n^2)`` plus ``chunk_elems`` of temporaries) or ``auto`` (``dense`` while ``B * N * h * w <=
    dense_max_elems``). Both give the same values and gradients (up to rounding; the dense matmul runs in bf16
    under autocast, the low-memory correlation in float32). ``std_mode``, ``variance``, ``align_corners``: see
    :func:`match_full`.
    """
    _check_window_args(desc0, fmap1, center_xy, similarity)
    h, w = fmap1.shape[-2:]
    path = resolve_window_impl(impl, desc0.shape[0], desc0.shape[1], (h, w), dense_max_elems)
    origin = window_origin(center_xy, n, (h, w), stride, align_corners)
    dt = torch.promote_types(torch.promote_types(desc0.dtype, fmap1.dtype), torch.float32)
    idx, coords = window_cells(origin, n, w, stride, dt, align_corners, h)
    if path == "dense":
        scores = similarity_scores(desc0, fmap1, similarity).gather(-1, idx)  # (B, N, n*n)
    else:
        scores = _window_scores_lowmem(desc0, fmap1, idx, similarity, chunk_elems)
    prob, mean, var = softmax_expectation(scores, coords, temperature)
    return _result(prob, mean, var, coords, std_mode, (h * stride, w * stride), variance, align_corners)


def reference_window_offsets(map_hw: tuple[int, int], window_frac: float, stride: int,
                             dtype=torch.float32, device=None, normalized: bool = False,
                             align_corners: bool = ALIGN_CORNERS) -> torch.Tensor:
    """Pixel offsets ``(n_h * n_w, 2)`` (x, y; row-major, y outer) of the authors' fine window.

    ``n_h = int(f h)``, ``n_w = int(f w)`` (``f = window_frac``, ``h x w`` the map) samples spaced evenly from
    ``-f`` to ``+f`` normalised units, i.e. ``+-f W / 2`` pixels in x and ``+-f H / 2`` in y for the map's extent
    ``H x W = h*s x w*s`` (``+-f (W - 1) / 2`` and ``+-f (H - 1) / 2`` with ``align_corners``); both ends included, so
    the window is symmetric about its centre. ``normalized``: the offsets in normalised units instead (``+-f``, the
    authors' ``gen_grid``).
    """
    h, w = map_hw
    if not 0 < window_frac <= 1:
        raise ValueError(f"window_frac={window_frac} must be in (0, 1]")
    n_h, n_w = int(window_frac * h), int(window_frac * w)
    if min(n_h, n_w) < 2:
        raise ValueError(f"window='reference' needs at least 2 samples per side; window_frac={window_frac} on a "
                         f"{h}x{w} map gives {n_h}x{n_w}")
    if normalized:
        ex = ey = window_frac
    else:
        sw, sh = (w * stride - 1, h * stride - 1) if align_corners else (w * stride, h * stride)
        ex, ey = window_frac * sw / 2, window_frac * sh / 2
    ox = torch.linspace(-ex, ex, n_w, dtype=dtype, device=device)
    oy = torch.linspace(-ey, ey, n_h, dtype=dtype, device=device)
    gy, gx = torch.meshgrid(oy, ox, indexing="ij")
    return torch.stack([gx, gy], -1).reshape(-1, 2)


def match_window_reference(desc0: torch.Tensor, fmap1: torch.Tensor, center_xy: torch.Tensor, window_frac: float,
                           stride: int, temperature: float = 1.0, similarity: str = "correlation",
                           std_mode: str = "total_px", variance: str = "two_pass",
                           align_corners: bool = ALIGN_CORNERS) -> MatchResult:
    """Match ``desc0 (B, N, C)`` in the authors' window of ``fmap1 (B, C, h, w)`` around ``center_xy (B, N, 2)``.

    The candidates are the points ``center_xy + reference_window_offsets(...)`` (pixels, not cell centres, possibly
    outside the image); ``fmap1`` is sampled there bilinearly (zero padding: a point outside the map gets a zero
    descriptor, score 0 for ``correlation``; ``align_corners`` the pixel convention). The expectation and variance
    are over those points. ``center_xy`` only places the window (detached). Memory ``O(B C N n_h n_w)`` (the sampled
    descriptors). ``peak_xy`` is the most probable sample point.
    """
    _check_window_args(desc0, fmap1, center_xy, similarity)
    h, w = fmap1.shape[-2:]
    hw_px = (h * stride, w * stride)
    dt = torch.promote_types(desc0.dtype, fmap1.dtype)
    ct = torch.promote_types(dt, torch.float32)
    if align_corners:
        # the authors' order: the window in normalised units around the normalised centre, then to pixels
        off_n = reference_window_offsets((h, w), window_frac, stride, dtype=ct, device=fmap1.device, normalized=True)
        grid = pixel_to_normalized(center_xy.detach().to(ct), hw_px, True)[..., None, :] + off_n  # (B, N, K, 2)
        coords = normalized_to_pixel(grid, hw_px, True)
    else:
        off = reference_window_offsets((h, w), window_frac, stride, dtype=ct, device=fmap1.device)
        coords = center_xy.detach().to(ct)[..., None, :] + off  # (B, N, K, 2)
        grid = pixel_to_normalized(coords, hw_px)
    with torch.autocast(device_type=desc0.device.type, enabled=False):
        win = F.grid_sample(fmap1.to(dt), grid.to(dt), mode="bilinear", padding_mode="zeros",
                            align_corners=align_corners)  # (B, C, N, K)
        d = desc0.to(dt)
        corr = torch.einsum("bnc,bcnk->bnk", d, win)
        if similarity == "correlation":
            scores = corr
        else:
            sq = d.pow(2).sum(-1, keepdim=True) + win.pow(2).sum(1)
            scores = -torch.sqrt((sq - 2 * corr).clamp_min(1e-12))
    prob, mean, var = softmax_expectation(scores, coords, temperature)
    return _result(prob, mean, var, coords, std_mode, hw_px, variance, align_corners, grid if align_corners else None)


class Matcher(nn.Module):
    """Thin module holding the matching hyper-parameters (no learnable parameters).

    ``window_impl`` / ``window_dense_max_elems``: how :meth:`window` computes the grid window's scores (see
    :func:`match_window`). ``std_mode``: :func:`match_std`. ``window``: ``grid`` (:func:`match_window`, an ``n x n``
    block of cells, ``n`` from :func:`window_size`) | ``reference`` (:func:`match_window_reference`); both sized by
    ``window_frac``. ``variance``: ``two_pass`` | ``one_pass`` (the authors', needs ``std_mode=reference``).
    ``align_corners``: the pixel convention (:mod:`capslight.geometry`).
    """

    def __init__(self, similarity: str = "correlation", temperature: float = 1.0, window_impl: str = "auto",
                 window_dense_max_elems: int = WINDOW_DENSE_MAX_ELEMS, std_mode: str = "total_px",
                 window: str = "grid", window_frac: float = 0.125, variance: str = "two_pass",
                 align_corners: bool = ALIGN_CORNERS):
        super().__init__()
        if std_mode not in STD_MODES:
            raise ValueError(f"model.matching.std_mode={std_mode!r} is not one of {STD_MODES}")
        if variance not in VARIANCES:
            raise ValueError(f"model.matching.variance={variance!r} is not one of {VARIANCES}")
        if variance == "one_pass" and std_mode != "reference":
            raise ValueError("model.matching.variance=one_pass is the authors' form of std_mode=reference; "
                             f"std_mode={std_mode!r}")
        if window not in WINDOW_MODES:
            raise ValueError(f"model.matching.window={window!r} is not one of {WINDOW_MODES}")
        if not 0 < window_frac <= 1:
            raise ValueError(f"model.matching.window_frac={window_frac} must be in (0, 1]")
        if similarity not in SIMILARITIES:
            raise ValueError(f"model.matching.similarity={similarity!r} is not one of {SIMILARITIES}")
        if temperature <= 0:
            raise ValueError(f"model.matching.temperature={temperature} must be > 0")
        if window_impl not in WINDOW_IMPLS:
            raise ValueError(f"model.matching.window_impl={window_impl!r} is not one of {WINDOW_IMPLS}")
        if window_dense_max_elems < 0:
            raise ValueError(f"model.matching.window_dense_max_elems={window_dense_max_elems} must be >= 0")
        self.similarity = similarity
        self.temperature = float(temperature)
        self.window_impl = window_impl
        self.window_dense_max_elems = int(window_dense_max_elems)
        self.std_mode = std_mode
        self.window_mode = window
        self.window_frac = float(window_frac)
        self.variance = variance
        self.align_corners = bool(align_corners)

    def full(self, desc0: torch.Tensor, fmap1: torch.Tensor, stride: int) -> MatchResult:
        """:func:`match_full` with this matcher's settings."""
        return match_full(desc0, fmap1, stride, self.temperature, self.similarity, self.std_mode, self.variance,
                          self.align_corners)

    def window(self, desc0: torch.Tensor, fmap1: torch.Tensor, center_xy: torch.Tensor, stride: int,
               n: int | None = None) -> MatchResult:
        """The fine window around ``center_xy``: ``grid`` (side ``n``, default :func:`window_size` of the map) or
        ``reference`` (``n`` must be None)."""
        if self.window_mode == "reference":
            if n is not None:
                raise ValueError("window='reference' is sized by window_frac, not by a cell count n")
            return match_window_reference(desc0, fmap1, center_xy, self.window_frac, stride, self.temperature,
                                          self.similarity, self.std_mode, self.variance, self.align_corners)
        n = window_size(tuple(fmap1.shape[-2:]), self.window_frac) if n is None else n
        return match_window(desc0, fmap1, center_xy, n, stride, self.temperature, self.similarity,
                            self.window_impl, self.window_dense_max_elems, std_mode=self.std_mode,
                            variance=self.variance, align_corners=self.align_corners)

    def extra_repr(self) -> str:
        return (f"similarity={self.similarity}, temperature={self.temperature}, window={self.window_mode}, "
                f"window_frac={self.window_frac}, std_mode={self.std_mode}, variance={self.variance}, "
                f"align_corners={self.align_corners}, window_impl={self.window_impl}, "
                f"window_dense_max_elems={self.window_dense_max_elems}")
