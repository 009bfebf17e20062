"""Evaluation: closed-loop episodes, tracking metrics and the solved criteria."""

from torchrl_pc.evaluation.criterion import (
    SolvedCriterion,
    criterion_for,
    mimo_criterion,
    run_episodes,
    siso_criterion,
)
from torchrl_pc.evaluation.metrics import aggregate, episode_metrics, tracking_error

__all__ = [
    "SolvedCriterion",
    "criterion_for",
    "mimo_criterion",
    "run_episodes",
    "siso_criterion",
    "aggregate",
    "episode_metrics",
    "tracking_error",
]
