"""Evaluation (paper, Experiments): metrics, baselines and ablations behind one interface,
the figures and tables, and the report.

Public faces:
- metrics: coverage_score, matching_distance, marginal_kl, KLConfig, functional_accuracy,
  collision_rate, out_of_workspace_rate, relative_positions, pair_name
- baselines: RandNoColl, DalleBot, filter_detections, match_detections
- methods: GoalMethod, MethodResult, DiffusionMethod, RandNoCollMethod, DalleBotMethod,
  make_methods, LABELS
- scoring: evaluate_methods, Evaluation
"""

from lvdiffusor.evaluation.baselines import BaselineError, DalleBot, RandNoColl, filter_detections, match_detections
from lvdiffusor.evaluation.methods import (
    LABELS,
    DalleBotMethod,
    DiffusionMethod,
    GoalMethod,
    MethodResult,
    RandNoCollMethod,
    make_methods,
)
from lvdiffusor.evaluation.metrics import (
    KLConfig,
    MetricError,
    collision_rate,
    coverage_score,
    functional_accuracy,
    marginal_kl,
    matching_distance,
    out_of_workspace_rate,
    pair_name,
    relative_positions,
)
from lvdiffusor.evaluation.scoring import Evaluation, evaluate_methods

__all__ = [
    "BaselineError", "DalleBot", "RandNoColl", "filter_detections", "match_detections",
    "LABELS", "DalleBotMethod", "DiffusionMethod", "GoalMethod", "MethodResult", "RandNoCollMethod",
    "make_methods", "KLConfig", "MetricError", "collision_rate", "coverage_score",
    "functional_accuracy", "marginal_kl", "matching_distance", "out_of_workspace_rate",
    "pair_name", "relative_positions", "Evaluation", "evaluate_methods",
]
