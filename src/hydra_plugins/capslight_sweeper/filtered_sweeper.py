"""``hydra/sweeper=filtered``: Hydra's basic (cartesian-product) sweeper minus the listed combinations.

    hydra:
      sweeper:
        params: {ablation: "none,no_cycle", supervision: "pose,gt_l2"}
        exclude:
          - {supervision: gt_l2, ablation: no_cycle}   # a job matching every key=value of an entry is not run

An entry that matches no job is an error (a misspelt exclusion would otherwise run the job it meant to drop).
No `from __future__ import annotations` here: Hydra imports plugin modules outside `sys.modules`, where
dataclasses cannot resolve string annotations.
"""


from dataclasses import dataclass, field
from typing import Any

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore
from hydra.core.override_parser.types import Override
from hydra.errors import HydraException


@dataclass
class FilteredSweeperConf:
    _target_: str = "hydra_plugins.capslight_sweeper.filtered_sweeper.FilteredSweeper"
    max_batch_size: int | None = None
    params: dict[str, str] | None = None
    exclude: list[dict[str, str]] = field(default_factory=list)


ConfigStore.instance().store(group="hydra/sweeper", name="filtered", node=FilteredSweeperConf, provider="capslight")


class FilteredSweeper(BasicSweeper):
    """A :class:`BasicSweeper` that drops the jobs matching an ``exclude`` entry."""

    def __init__(self, max_batch_size: int | None, params: dict[str, str] | None = None,
                 exclude: list[dict[str, Any]] | None = None) -> None:
        super().__init__(max_batch_size=max_batch_size, params=params)
        self.exclude = [{str(k): str(v) for k, v in e.items()} for e in (exclude or [])]

    def split_arguments(self, overrides: list[Override], max_batch_size: int | None) -> list[list[list[str]]]:
        (jobs,) = BasicSweeper.split_arguments(overrides, None)
        used = [False] * len(self.exclude)

        def excluded(job: list[str]) -> bool:
            kv = dict(o.split("=", 1) for o in job)
            hit = False
            for i, e in enumerate(self.exclude):
                if all(kv.get(k) == v for k, v in e.items()):
                    used[i] = hit = True
            return hit

        kept = [j for j in jobs if not excluded(j)]
        unused = [e for e, u in zip(self.exclude, used, strict=True) if not u]
        if unused:
            raise HydraException(f"hydra.sweeper.exclude: {unused} match no job of the sweep")
        if not kept:
            raise HydraException("hydra.sweeper.exclude removes every job of the sweep")
        n = len(kept) if max_batch_size in (None, -1) else max_batch_size
        return [kept[i : i + n] for i in range(0, len(kept), n)]
