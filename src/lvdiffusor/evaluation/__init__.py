"""Evaluation (paper, Experiments): metrics, baselines and ablations behind one interface,
the figures and tables, and the report.

Public faces:
- metrics: coverage_score, matching_distance, marginal_kl, KLConfig, functional_accuracy,
  collision_rate, out_of_workspace_rate, relative_positions, pair_name
- baselines: RandNoColl, DalleBot, filter_detections, match_detections; lookup: Lookup
- model_free (what stage `baselines` runs): GoalMethod, MethodResult, RandNoCollMethod,
  DalleBotMethod, make_baselines; methods: DiffusionMethod, LookupMethod (the keys, labels and
  MODEL_FREE are lvdiffusor.names');
  lineup: make_methods (the models too)
- scoring: run_methods, TestSetRun, MethodScores (one seed); aggregate: aggregate_test_set
  (the seeds together: intervals, paired tests, divergences and their sensitivity)

Each name is imported from its module when it is first used (PEP 562), not when the package is, as
in lvdiffusor.diffusion: stage `baselines` then runs the model-free baselines without the diffusion
package that make_methods needs, and its code dependencies (dvc.yaml) stay what it runs;
tests/test_declarations.py reads `_EXPORTS`.
"""

from __future__ import annotations

from lvdiffusor.lazy import lazy_exports

# Each public name and the module of this package that defines it.
_EXPORTS = {
    "BaselineError": "baselines", "DalleBot": "baselines", "RandNoColl": "baselines",
    "filter_detections": "baselines", "match_detections": "baselines",
    "DiffusionMethod": "methods", "LookupMethod": "methods",
    "DalleBotMethod": "model_free", "GoalMethod": "model_free",
    "MethodResult": "model_free", "RandNoCollMethod": "model_free", "make_baselines": "model_free",
    "make_methods": "lineup",
    "KLConfig": "metrics", "MetricError": "metrics", "collision_rate": "metrics", "coverage_score": "metrics",
    "functional_accuracy": "metrics", "marginal_kl": "metrics", "matching_distance": "metrics",
    "out_of_workspace_rate": "metrics", "pair_name": "metrics", "relative_positions": "metrics",
    "aggregate_test_set": "aggregate",
    "Lookup": "lookup",
    "MethodScores": "scoring", "TestSetRun": "scoring", "run_methods": "scoring",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
