"""The training config: its typed sections (:mod:`.sections`, the one source of the defaults; their choices in
:mod:`.choices`), their schema in Hydra's ConfigStore (:mod:`.store`) and the one parse of a composed config into
them (:mod:`.parse`)."""

from .choices import Choice, DescriptorDistance, MassForm, NonfiniteTeacher, StudentInit, Trainable
from .parse import check_target_kwargs, instantiate_config, parse_section, parse_train_config
from .sections import (
    AugmentConfig,
    LossConfig,
    MatchingCheckConfig,
    MetricsConfig,
    OptimConfig,
    PathsConfig,
    StudentConfig,
    SummaryConfig,
    TrainConfig,
    plain,
)

__all__ = [
    "check_target_kwargs",
    "instantiate_config",
    "parse_section",
    "parse_train_config",
    "AugmentConfig",
    "Choice",
    "DescriptorDistance",
    "LossConfig",
    "MassForm",
    "MatchingCheckConfig",
    "MetricsConfig",
    "NonfiniteTeacher",
    "OptimConfig",
    "PathsConfig",
    "StudentConfig",
    "StudentInit",
    "SummaryConfig",
    "Trainable",
    "TrainConfig",
    "plain",
]
