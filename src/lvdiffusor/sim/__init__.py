"""Executing a goal layout in pybullet: the paper's test-time rearrangement (Algorithm 1)
with a UR10-like arm and a suction gripper, measured per object and per scene.
"""

from lvdiffusor.sim.arrange import ArrangementError, cluttered_arrangement, random_scene
from lvdiffusor.sim.config import SimConfig, SimConfigError, load_sim_config
from lvdiffusor.sim.episode import GoalError, InitialPoseError, check_goals, run_episode
from lvdiffusor.sim.metrics import EpisodeResult, ObjectOutcome, summarize
from lvdiffusor.sim.planner import free_place, goal_blockers, reorder_containers_first

__all__ = [
    "ArrangementError",
    "EpisodeResult",
    "GoalError",
    "InitialPoseError",
    "ObjectOutcome",
    "SimConfig",
    "SimConfigError",
    "check_goals",
    "cluttered_arrangement",
    "free_place",
    "goal_blockers",
    "load_sim_config",
    "random_scene",
    "reorder_containers_first",
    "run_episode",
    "summarize",
]
