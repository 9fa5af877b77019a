"""Baseline fine-window matchers for the memory comparison of the ``queries`` section: a straightforward one that
samples every window cell's descriptor (:func:`naive_match_window`, and :class:`NaiveWindowMatcher` to put it in
a network) and the real one forced onto its low-memory path (:func:`lowmem_match_window`)."""

from __future__ import annotations

from capslight.models.matching_layer import Matcher, match_window, window_size

__all__ = ["naive_match_window", "NaiveWindowMatcher", "lowmem_match_window"]


def naive_match_window(desc0, fmap1, center_xy, n: int, stride: int, temperature: float = 1.0,
                       similarity: str = "correlation"):
    """Reference "straightforward" fine-window matcher, for the memory comparison only.

    Samples the descriptor of every cell of every query's ``n x n`` window with ``grid_sample``, materialising a
    ``(B, C, N, n*n)`` tensor (and its gradient), then correlates. Same window placement and same outputs as
    :func:`capslight.models.matching_layer.match_window` (correlation only).

    Args:
        desc0: ``(B, N, C)``; fmap1: ``(B, C, h, w)``; center_xy: ``(B, N, 2)`` pixels.
    """
    import torch
    import torch.nn.functional as F

    from capslight.geometry import ALIGN_CORNERS, pixel_to_normalized
    from capslight.models.matching_layer import MatchResult, softmax_expectation, window_cells, window_origin

    if similarity != "correlation":
        raise ValueError(f"naive_match_window supports similarity='correlation' only; got {similarity!r}")
    h, w = fmap1.shape[-2:]
    origin = window_origin(center_xy, n, (h, w), stride)
    _, coords = window_cells(origin, n, w, stride)  # (B, N, n*n, 2) pixel centres
    # Cell centres are exact in float32; normalise them in the map's dtype so that float64 stays float64.
    grid = pixel_to_normalized(coords.to(fmap1.dtype), (h * stride, w * stride))
    win = F.grid_sample(fmap1, grid, mode="bilinear", align_corners=ALIGN_CORNERS)  # (B, C, N, n*n)
    scores = torch.einsum("bnc,bcnk->bnk", desc0.to(win.dtype), win)
    prob, mean, var = softmax_expectation(scores, coords, temperature)
    with torch.no_grad():
        pmax, imax = prob.max(-1)
        peak = coords.gather(-2, imax[..., None, None].expand(*imax.shape, 1, 2)).squeeze(-2).to(mean.dtype)
    return MatchResult(xy=mean, var=var, std=torch.sqrt(var.clamp_min(1e-12)), peak_xy=peak, peak_prob=pmax)


class NaiveWindowMatcher(Matcher):
    """A :class:`~capslight.models.matching_layer.Matcher` whose grid window is :func:`naive_match_window`."""

    @classmethod
    def like(cls, m: Matcher) -> NaiveWindowMatcher:
        return cls(m.similarity, m.temperature, m.window_impl, m.window_dense_max_elems, std_mode=m.std_mode,
                   window=m.window_mode, window_frac=m.window_frac)

    def window(self, desc0, fmap1, center_xy, stride: int, n: int | None = None):
        if self.window_mode != "grid" or self.std_mode != "total_px":
            raise ValueError("the naive window covers window='grid', std_mode='total_px' only")
        n = window_size(tuple(fmap1.shape[-2:]), self.window_frac) if n is None else n
        return naive_match_window(desc0, fmap1, center_xy, n, stride, self.temperature, self.similarity)


def lowmem_match_window(desc0, fmap1, center_xy, n: int, stride: int, temperature: float = 1.0,
                        similarity: str = "correlation", chunk_elems: int = 2**22):
    """:func:`capslight.models.matching_layer.match_window` forced onto its low-memory path (``impl="lowmem"``)."""
    return match_window(desc0, fmap1, center_xy, n, stride, temperature, similarity, impl="lowmem",
                        chunk_elems=chunk_elems)
