"""The "Triplet loss" baseline (Sec. 4.3): margin triplet loss with hardest-negative mining in the style of UCN.

For each query with a ground-truth match and each level separately (coarse and fine maps, each searched at its
own resolution; the level weights of the supervision config combine them):

* anchor ``a``: the unit descriptor of image 0 at ``query0``;
* positive ``p``: the unit descriptor of image 1 at ``gt1``;
* negatives: the ``num_neg`` cells of image 1's map closest to ``a`` in descriptor space among the cells whose
  centre is farther than ``neg_radius_px`` from ``gt1`` (hardest negatives, mined over the whole map);
* loss ``mean_k max(0, margin + ||a - p|| - ||a - n_k||)``, averaged uniformly over the queries of a pair, then
  over pairs.

Per-level descriptors (rather than the concatenated test-time descriptor) because the two maps have different
resolutions: mining over each map at its own stride needs no resampling, and each level is trained the way the
pose loss trains it.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from capslight.geometry import sample_at_pixels
from capslight.losses.common import finite_rows, pair_mean, safe_norm, sanitize, uncertainty_weights
from capslight.models.backbone import covered_hw
from capslight.models.matching_layer import cell_centers

__all__ = ["triplet_level_term"]


def triplet_level_term(fmap0: torch.Tensor, fmap1: torch.Tensor, query0: torch.Tensor, gt1: torch.Tensor,
                       mask: torch.Tensor, stride: int, margin: float = 1.0, neg_radius_px: float = 16.0,
                       num_neg: int = 1) -> torch.Tensor:
    """Scalar triplet loss of one level.

    Args:
        fmap0, fmap1: ``(B, C, h, w)`` descriptor maps of the level (stride ``stride``).
        query0, gt1: ``(B, N, 2)`` pixel coordinates of anchors (image 0) and positives (image 1).
        mask: ``(B, N)`` queries with a valid ground truth.
    """
    if margin <= 0 or neg_radius_px < 0 or num_neg < 1:
        raise ValueError(f"triplet_margin={margin} must be > 0, triplet_neg_radius_px={neg_radius_px} >= 0 "
                         f"and triplet_num_neg={num_neg} >= 1")
    mask = mask & finite_rows(query0, gt1)
    q, g = sanitize(query0, mask), sanitize(gt1, mask)
    a = F.normalize(sample_at_pixels(fmap0, q, covered_hw(fmap0, stride)).float(), dim=-1)
    p = F.normalize(sample_at_pixels(fmap1, g, covered_hw(fmap1, stride)).float(), dim=-1)
    d_ap = safe_norm(a - p)  # (B, N)
    flat = F.normalize(fmap1.flatten(2).float(), dim=1)  # (B, C, K) unit cells, like a and p
    d_all = torch.sqrt((2.0 - 2.0 * torch.bmm(a, flat)).clamp_min(1e-12))  # (B, N, K): ||a - f|| of unit vectors
    centers = cell_centers(fmap1.shape[-2], fmap1.shape[-1], stride, device=fmap1.device)  # (K, 2)
    near = (centers[None, None] - g[..., None, :]).pow(2).sum(-1) <= neg_radius_px**2  # (B, N, K)
    k = min(num_neg, d_all.shape[-1])
    # Excluded cells get a distance beyond any unit-vector distance (<= 2), so they are mined last and, when a
    # radius excludes everything, their hinge is zero.
    d_neg = torch.where(near, torch.full_like(d_all, 2.0 + margin), d_all)
    d_an = d_neg.topk(k, dim=-1, largest=False).values  # (B, N, k)
    per_query = F.relu(margin + d_ap[..., None] - d_an).mean(-1)
    return pair_mean(per_query, uncertainty_weights(None, mask, reweight=False))
