"""One episode: build the world, run Algorithm 1 towards the goals, measure, disconnect."""

from __future__ import annotations

import math
import time

import numpy as np

from lvdiffusor import geometry
from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene, overlapping_pairs
from lvdiffusor.sim.arm import UR10_HOME, UR10_REST, ArmController, IKError, Kinematics, MotionBlocked
from lvdiffusor.sim.arrange import InitialPoseError, initial_arrangement
from lvdiffusor.sim.config import SimConfig
from lvdiffusor.sim.metrics import EpisodeResult, ObjectOutcome, failure_reason
from lvdiffusor.sim.planner import Rearranger, reorder_containers_first
from lvdiffusor.sim.render import draw_goals, oblique, top_down
from lvdiffusor.sim.suction import SuctionGripper
from lvdiffusor.sim.world import PhysicsExplosion, World, arm_base, build_world, pedestal_box


class GoalError(LvdError, ValueError):
    """A goal layout cannot be executed: outside the workspace, not finite, or misshapen."""


def check_goals(domain: Domain, scene: Scene, goal) -> np.ndarray:
    """Returns the goals as (N, 3) poses (x, y, yaw); raises GoalError naming the scene and object.

    A goal of (N, 2) centres keeps each object's yaw in `scene` (its start): nothing is turned."""
    goal = np.asarray(goal, dtype=float)
    if goal.ndim == 2 and goal.shape == (len(scene), 2):
        goal = np.concatenate([goal, scene.yaws()[:, None]], axis=1)
    if goal.shape != (len(scene), 3):
        raise GoalError(f"scene {scene.id}: goal has shape {goal.shape}, expected ({len(scene)}, 3) poses "
                        f"or ({len(scene)}, 2) centres")
    ws = domain.ws
    for k, (o, g) in enumerate(zip(scene.objects, goal)):
        if not np.all(np.isfinite(g)):
            raise GoalError(f"scene {scene.id}: object {k} ({o.category}): goal is not finite")
        if not ws.contains(o.moved(g[0], g[1]).turned(g[2]), tol=1e-3):
            raise GoalError(
                f"scene {scene.id}: object {k} ({o.category}): goal ({g[0]:.3f}, {g[1]:.3f}) puts it "
                f"outside the {ws.width} x {ws.height} m workspace of {domain.name}; rejected before execution"
            )
    return goal


def check_initial(domain: Domain, scene: Scene) -> None:
    """Raises InitialPoseError when the initial poses cannot be simulated as given."""
    for k, o in enumerate(scene.objects):
        if not o.has_pose:
            raise InitialPoseError(f"scene {scene.id}: object {k} ({o.category}) has no initial pose")
        if not domain.ws.contains(o, tol=1e-3):
            raise InitialPoseError(f"scene {scene.id}: object {k} ({o.category}) starts outside the workspace")
    pairs = overlapping_pairs(scene.objects)
    if pairs:
        a, b = pairs[0]
        raise InitialPoseError(
            f"scene {scene.id}: objects {a} ({scene.objects[a].category}) and {b} "
            f"({scene.objects[b].category}) overlap in the initial arrangement"
        )


def run_episode(domain: Domain, initial: Scene, goal, sim_cfg: SimConfig, seed: int = 0, *,
                images: bool = False, gif: bool = False, gui: bool = False) -> EpisodeResult:
    """Returns the measured result of rearranging `initial` into `goal` (N x 3 poses, or N x 2
    centres that keep the start yaws) with the arm.

    Objects without x, y start from a cluttered arrangement drawn from `seed`; everything after
    that is deterministic (one seed, one result); containers are placed first. Raises
    GoalError or InitialPoseError before anything is simulated.
    """
    initial = initial_arrangement(initial, domain, sim_cfg.arrangement, seed)
    goals = check_goals(domain, initial, goal)
    check_initial(domain, initial)
    exec_order = reorder_containers_first(initial.categories, domain)
    start = time.perf_counter()
    world = build_world(domain, initial, sim_cfg, gui=gui)
    base = arm_base(domain, sim_cfg)
    kin = Kinematics(base, sim_cfg.suction.tip_length, sim_cfg.suction.tip_radius, sim_cfg.arm.scale,
                     sim_cfg.ik.refinements, sim_cfg.ik.tolerance, pedestal=pedestal_box(base))
    frames: list = []
    exploded = False
    try:
        ctrl = ArmController(world, kin, base)
        gripper = SuctionGripper(world, ctrl)
        rearranger = Rearranger(world, ctrl, gripper, goals)
        before = None
        if images:
            img, frame = top_down(world, sim_cfg.render.width)
            boxes = _boxes(initial, goals)
            before = draw_goals(img, frame, boxes, arrows_from=initial.positions(), goals=goals[:, :2])
        if gif:
            world.on_step.append(lambda: _grab(world, frames, sim_cfg))
        try:
            world.step(24)  # let the objects settle on the table
            try:
                ctrl.move_to(UR10_REST)  # turn to face the table, high above it
            except MotionBlocked:
                for rec in rearranger.records:
                    rec.reason = "arm_blocked"
            else:
                rearranger.run(exec_order)
                _go_home(ctrl, kin)
            world.step(48)
        except PhysicsExplosion:
            exploded = True
        outcomes = _measure(world, initial, goals, rearranger, exploded)
        after = None
        if images:
            img, frame = top_down(world, sim_cfg.render.width)
            after = draw_goals(img, frame, _boxes(initial, goals), ok=[o.success for o in outcomes])
        overlaps = len(overlapping_pairs(initial.with_poses(goals).objects, domain.stacking))
        return EpisodeResult(initial.id, outcomes, exec_order, world.steps, world.sim_time,
                             time.perf_counter() - start, exploded, overlaps, frames, before, after)
    finally:
        kin.close()
        world.close()


def _go_home(ctrl: ArmController, kin: Kinematics) -> None:
    """Lifts the tip straight to the ready pose, then turns the arm away from the table."""
    try:
        ctrl.move_tip(kin.forward(UR10_REST)[0])
        ctrl.move_to(UR10_REST)
        ctrl.move_to(UR10_HOME)
    except (IKError, MotionBlocked):
        pass  # the objects are measured where they are; only the after image may show the arm


def _boxes(scene: Scene, goals: np.ndarray) -> np.ndarray:
    """Returns the (N, 4, 2) corners of the objects' boxes at their goal poses."""
    return geometry.corners(goals[:, :2], scene.sizes(), goals[:, 2])


def _grab(world: World, frames: list, cfg: SimConfig) -> None:
    if world.steps % cfg.render.gif_frame_steps == 0:
        frames.append(oblique(world, cfg.render.gif_width))


def _measure(world: World, initial: Scene, goals: np.ndarray, rearranger: Rearranger, exploded: bool) -> list[ObjectOutcome]:
    cfg = world.cfg
    ws = world.domain.ws
    out = []
    for k, o in enumerate(initial.objects):
        pos, _ = world.pose(k)
        rec = rearranger.records[k]
        finite = bool(np.all(np.isfinite(pos)))
        symmetry = world.domain.symmetry(o.category)
        err = float(np.linalg.norm(pos[:2] - goals[k, :2])) if finite else math.inf
        yaw = world.yaw(k) if finite else math.nan
        yaw_err = float(geometry.angular_distance(yaw, goals[k, 2], symmetry)) if finite else math.inf
        tilt = world.tilt(k) if finite else math.pi
        left = (not finite or pos[2] < world.table_top - 0.02
                or abs(pos[0]) > ws.width / 2 + cfg.table_margin or abs(pos[1]) > ws.height / 2 + cfg.table_margin)
        left = bool(left)
        knocked = bool(tilt > cfg.knocked_over_tilt)
        turned = yaw_err <= cfg.success_yaw_tolerance
        success = bool((not exploded) and err <= cfg.success_tolerance and turned and not knocked and not left)
        reason = "physics_explosion" if exploded else failure_reason(rec.reason, success, knocked, left, turned)
        out.append(ObjectOutcome(
            o.category, float(goals[k][0]), float(goals[k][1]),
            float(pos[0]) if finite else math.nan, float(pos[1]) if finite else math.nan,
            float(pos[2] - world.table_top) if finite else math.nan, err, math.degrees(tilt), success, knocked, left,
            rec.collisions, rec.moved_away, reason,
            symmetry, float(goals[k][2]), yaw, math.degrees(yaw_err),
        ))
    return out
