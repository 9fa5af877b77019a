"""capslight's training config, one module per concept:

- :mod:`~capslight.config.schema`: the dataclasses every ``conf/`` group is merged into (:class:`TrainConfig` and
  its sections), what the models and losses take;
- :mod:`~capslight.config.validation`: :func:`validate`, the checks a type cannot express, each error naming its key;
- :mod:`~capslight.config.reference`: the switches toward the authors' implementation and capslight's values of
  them (docs/reference-differences.md);
- :mod:`~capslight.config.store`: where ``conf/`` is and the schema's registration with Hydra's ConfigStore.

Only ``store`` imports Hydra or OmegaConf, and it is loaded when one of its names is first asked for (PEP 562
``__getattr__`` below): ``import capslight.config`` (and every model and loss, which import the schema) loads
neither.
"""

from __future__ import annotations

from typing import Any

from capslight.config.reference import CAPSLIGHT_VALUES, DEFAULT_IS_REFERENCE, PAPER_SWITCHES, REFERENCE_SWITCHES
from capslight.config.schema import (
    BACKBONES,
    LOGGER_SETS,
    TERM_NAMES,
    AblationConfig,
    BackboneConfig,
    CallbacksConfig,
    ColorJitterConfig,
    CurriculumConfig,
    DataConfig,
    EvalAfterTrainConfig,
    LoggerConfig,
    MatchingConfig,
    ModelConfig,
    OptimConfig,
    PathsConfig,
    SupervisionConfig,
    TermsConfig,
    TrainConfig,
    TrainerConfig,
    cfg_get,
)
from capslight.config.validation import max_time_seconds, validate

_STORE_NAMES = ("register_configs", "conf_search_path", "MISSING")  # capslight.config.store's, loaded on first use


def __getattr__(name: str) -> Any:
    if name in _STORE_NAMES:
        from capslight.config import store

        return getattr(store, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BackboneConfig", "MatchingConfig", "ModelConfig", "TermsConfig", "SupervisionConfig", "AblationConfig",
    "DataConfig", "ColorJitterConfig", "OptimConfig", "CurriculumConfig", "TrainerConfig", "LoggerConfig",
    "CallbacksConfig", "PathsConfig", "EvalAfterTrainConfig", "TrainConfig",
    "cfg_get", "TERM_NAMES", "LOGGER_SETS", "BACKBONES",
    "validate", "max_time_seconds",
    "REFERENCE_SWITCHES", "DEFAULT_IS_REFERENCE", "CAPSLIGHT_VALUES", "PAPER_SWITCHES",
    "register_configs", "conf_search_path", "MISSING",
]
