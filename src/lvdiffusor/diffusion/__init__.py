"""The score-based diffusion model: distilling layouts into goals (paper, Sec. IV-B).

Public faces:
- `load_model(path, device=None) -> GoalModel`, `save_model`, `GoalModel`;
- `sample_goals(model, scenes, num_samples, solver, solver_cfg, seed)` (the sampler block of params.yaml):
  per scene an array (K, N_i, 2) of goal centres in metres, clipped into the workspace;
  `draw_goals` returns the same with the solver's NFE;
- `train_model(...) -> TrainResult`, `TrainConfig`;
- `VESDE`, `GraphScoreNet`, `DSMLoss`, `SOLVERS` / `get_solver`;
- errors: `SceneInputError`, `ModelFileError`, `TrainingDiverged` (all LvdError).

Each name is imported from its module when it is first used (PEP 562), not when the package is:
`import lvdiffusor.diffusion.train` then runs the training modules only, not the solvers and the
guidance. That keeps the `train` stage's code dependencies (dvc.yaml) to what training runs, so an
edit to sampling does not retrain every model; tests/test_declarations.py reads `_EXPORTS`.
"""

from __future__ import annotations

from lvdiffusor.lazy import lazy_exports

# Each public name and the module of this package that defines it.
_EXPORTS = {
    "PaddedScenes": "batching", "SceneInputError": "batching", "pad_scenes": "batching",
    "GoalSamples": "goals", "draw_goals": "goals", "sample_goals": "goals",
    "DSMLoss": "loss",
    "GoalModel": "model", "ModelFileError": "model", "load_model": "model", "new_model": "model", "save_model": "model",
    "SOLVERS": "samplers", "get_solver": "samplers",
    "GraphScoreNet": "score_net",
    "VESDE": "sde",
    "synthetic_scenes": "synthetic",
    "TrainConfig": "train", "TrainingDiverged": "train", "TrainResult": "train", "train_model": "train",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
