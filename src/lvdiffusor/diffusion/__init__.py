"""The score-based diffusion model: distilling layouts into goals (paper, Sec. IV-B).

Public faces:
- `load_model(path, device=None) -> GoalModel`, `save_model`, `GoalModel`;
- `sample_goals(model, scenes, num_samples, solver="heun", solver_cfg=None, seed=0)`:
  per scene an array (K, N_i, 2) of goal centres in metres, clipped into the workspace;
  `draw_goals` returns the same with the solver's NFE;
- `train_model(...) -> TrainResult`, `TrainConfig`;
- `VESDE`, `GraphScoreNet`, `DSMLoss`, `SOLVERS` / `get_solver`;
- errors: `SceneInputError`, `ModelFileError`, `TrainingDiverged` (all LvdError).
"""

from lvdiffusor.diffusion.batching import PaddedScenes, SceneInputError, pad_scenes
from lvdiffusor.diffusion.goals import GoalSamples, draw_goals, sample_goals
from lvdiffusor.diffusion.loss import DSMLoss
from lvdiffusor.diffusion.model import (
    GoalModel,
    ModelFileError,
    load_model,
    new_model,
    save_model,
)
from lvdiffusor.diffusion.samplers import SOLVERS, get_solver
from lvdiffusor.diffusion.score_net import GraphScoreNet
from lvdiffusor.diffusion.sde import VESDE
from lvdiffusor.diffusion.synthetic import synthetic_scenes
from lvdiffusor.diffusion.train import (
    TrainConfig,
    TrainingDiverged,
    TrainResult,
    train_model,
)

__all__ = [
    "SOLVERS",
    "VESDE",
    "DSMLoss",
    "GoalModel",
    "GoalSamples",
    "GraphScoreNet",
    "ModelFileError",
    "PaddedScenes",
    "SceneInputError",
    "TrainConfig",
    "TrainResult",
    "TrainingDiverged",
    "draw_goals",
    "get_solver",
    "load_model",
    "new_model",
    "pad_scenes",
    "sample_goals",
    "save_model",
    "synthetic_scenes",
    "train_model",
]
