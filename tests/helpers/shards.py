"""Facts about shard files that the evaluation tests count against."""

from __future__ import annotations

from pathlib import Path


def distinct_images(shard: str | Path, num_pairs: int) -> set[int]:
    """The image indices of a shard's first ``num_pairs`` pairs, each once (the shards evaluation describes each
    image once, however many of those pairs it is in)."""
    from capslight.data.shards import ShardReader

    with ShardReader(shard) as r:  # closed here, not left to the garbage collector
        return {j for i in range(num_pairs) for j in (r.pair(i)["image0"], r.pair(i)["image1"])}
