"""The loop that wires world, observer, controller and referee, throw after throw.  Lesson 06.

config        LoopConfig, the named policies and the real world's effects
interception  InterceptionLoop and run_episode
episode       Episode (a throw's record), EpisodeRecord (a campaign's row), format_episode
"""

from lesson_lib.loop.config import (
    CATCH_MATCHINGS,
    DECISIONS,
    DEFAULT_POLICY,
    EFFECT_NAMES,
    EFFECTS,
    ESTIMATORS,
    OBSERVATION_TIMES,
    POLICIES,
    Effect,
    LoopConfig,
    active_effects,
    describe_world,
    policy_name,
    real_world,
    with_effects,
    with_policy,
    without_compensation,
)
from lesson_lib.loop.episode import (
    Episode,
    EpisodeRecord,
    EstimateRecord,
    SolveRecord,
    TrueCrossing,
    format_episode,
)
from lesson_lib.loop.interception import (
    InterceptionLoop,
    run_episode,
)

__all__ = [
    "ESTIMATORS",
    "CATCH_MATCHINGS",
    "OBSERVATION_TIMES",
    "DECISIONS",
    "LoopConfig",
    "POLICIES",
    "DEFAULT_POLICY",
    "with_policy",
    "policy_name",
    "Effect",
    "EFFECTS",
    "EFFECT_NAMES",
    "with_effects",
    "active_effects",
    "without_compensation",
    "real_world",
    "describe_world",
    "SolveRecord",
    "EstimateRecord",
    "TrueCrossing",
    "EpisodeRecord",
    "Episode",
    "format_episode",
    "InterceptionLoop",
    "run_episode",
]
