"""The paper's test-time rearrangement (Algorithm 1): containers first; for each object, move
away the not-yet-moved objects its goal would collide with, then pick and place it, turning it to
its goal yaw in transit (the suction weld turns the object with the tool; issue 31).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pybullet as p

from lvdiffusor import geometry
from lvdiffusor.domains import Domain
from lvdiffusor.sim.arm import ArmController, IKError, MotionBlocked
from lvdiffusor.sim.suction import GraspError, SuctionGripper
from lvdiffusor.sim.world import World, upright


def reorder_containers_first(categories: Sequence[str], domain: Domain) -> list[int]:
    """Returns the object indices in execution order: containers before everything else.

    A container is a category the domain marks as one, or one that another stands on
    (domain.stacking); the order is otherwise kept. The one home of this rule (Algorithm 1).
    """
    bases = set(domain.containers) | set(domain.stacking.values())
    first = [i for i, c in enumerate(categories) if c in bases]
    return first + [i for i in range(len(categories)) if i not in first]


@dataclass
class ObjectRecord:
    """What happened to one object during the episode."""

    reason: str | None = None  # the first failure, if any
    moved_away: int = 0  # times it was moved out of another object's way
    collisions: int = 0  # contact onsets with other objects while it was being handled


@dataclass
class Rearranger:
    """Runs Algorithm 1 on a built world with its arm and gripper."""

    world: World
    ctrl: ArmController
    gripper: SuctionGripper
    goals: np.ndarray  # (N, 3) poses: x, y, yaw
    records: list[ObjectRecord] = field(default_factory=list)
    _active: int | None = None
    _counting: bool = False
    _touching: set = field(default_factory=set)

    def __post_init__(self) -> None:
        self.records = [ObjectRecord() for _ in self.world.objects]
        self.world.on_step.append(self._count_collisions)
        self.cfg = self.world.cfg

    # -- collision bookkeeping ---------------------------------------------------------------
    def _count_collisions(self) -> None:
        if not self._counting or self._active is None or self.world.steps % 4:
            return
        bodies = self.world.body_index()
        active = self.world.objects[self._active].body
        now = set()
        for source in (self.world.arm.body, active):
            for c in p.getContactPoints(bodyA=source, physicsClientId=self.world.client):
                other = c[2]
                if other in bodies and other != active:
                    now.add((source, other))
        self.records[self._active].collisions += len(now - self._touching)
        self._touching = now

    # -- Algorithm 1 -------------------------------------------------------------------------
    def run(self, order: Sequence[int]) -> None:
        """Places the objects in `order`. An object whose goal is held by a blocker with no free
        place to go is put off once to the end of the order (when it is no container): by then the
        blocker stands at its own goal, out of the way, where the goals do not collide. A big box
        lying askew in the middle of a cluttered desk is the case: the desk has no room for it off
        the goal, but its own goal is one."""
        queue = list(order)
        put_off: set[int] = set()
        bases = set(self.world.domain.containers) | set(self.world.domain.stacking.values())
        while queue:
            i = queue.pop(0)
            pending = list(queue)  # not yet moved: these may stand in i's way
            goal_xy, goal_yaw = self.goals[i][:2], float(self.goals[i][2])
            if (np.linalg.norm(self.world.xy(i) - goal_xy) < self.cfg.success_tolerance / 4
                    and self.yaw_error(i, goal_yaw) < self.cfg.success_yaw_tolerance / 4):
                continue  # already at its goal
            try:
                self.ctrl.solve(self._tip_over(goal_xy, i))
            except IKError:
                self.records[i].reason = "unreachable_goal"
                continue
            if not self._can_set_down(i, goal_xy):
                # reachable in transit but not down at the goal: nothing is moved for it
                self.records[i].reason = "unreachable_goal"
                continue
            blocked = False
            for j in goal_blockers(self.world, i, self.goals[i], pending, self.cfg.planner.goal_clearance):
                place = self._away_place(i, j, pending)
                if place is None and i not in put_off and self.world.objects[i].category not in bases:
                    put_off.add(i)
                    queue.append(i)
                    blocked = True
                    break
                if place is None or not self._transport(j, place, failure_owner=i, yaw=float(self.goals[j][2])):
                    self.records[i].reason = self.records[i].reason or "blocked_goal"
                    blocked = True
                    break
                self.records[j].moved_away += 1
            if not blocked:
                self._transport(i, goal_xy, failure_owner=i, yaw=goal_yaw)

    def yaw_error(self, i: int, yaw: float) -> float:
        """Returns the turn (rad) between object i's yaw and `yaw`, modulo its symmetry."""
        sym = self.world.domain.symmetry(self.world.objects[i].category)
        return float(geometry.angular_distance(self.world.yaw(i), yaw, sym))

    def _away_place(self, i: int, j: int, pending: Sequence[int]) -> np.ndarray | None:
        """Returns where to move blocker j, set down turned to its own goal yaw (a long box lying
        askew in the clutter takes the least room so, and needs no turn when its turn comes):
        off every goal still to be used if there is room, else off i's goal only (j then blocks a
        later goal and is moved again, like any other)."""
        step, margin = self.cfg.planner.free_place_step, self.cfg.planner.free_place_margin
        strict = [self._goal_box(k) for k in [i, *pending] if k != j]
        reach = functools.partial(self._can_set_down, j)
        yaw = float(self.goals[j][2])
        place = free_place(self.world, j, strict, step, margin, reach, yaw)
        if place is None:
            place = free_place(self.world, j, [self._goal_box(i)], step, margin, reach, yaw)
        return place

    def _can_set_down(self, j: int, xy) -> bool:
        """Returns whether the arm has postures (clear of its pedestal) that lower object j onto
        what it will stand on at xy (the table, or its stacking base there): its approach above
        the place and the bottom of the lowering. A place near the arm's own base can be free
        and inside the workspace, yet out of the arm's way of reaching it; asked for a goal
        before any blocker is moved for it, and for every place a blocker is moved to."""
        o = self.world.objects[j]
        top = self._support_top(j, xy) + o.tall
        for z in (top + self.cfg.suction.approach_clearance, top - self.cfg.suction.lowering_depth):
            try:
                self.ctrl.solve([float(xy[0]), float(xy[1]), z])
            except IKError:
                return False
        return True

    def _goal_box(self, k: int) -> tuple[float, float, float, float]:
        """Returns the axis-aligned box around object k as its goal turns it."""
        o = self.world.objects[k]
        gx, gy, yaw = self.goals[k]
        hw, hh = geometry.aabb_half_extents([[o.width, o.height]], yaw)[0]
        return (gx - hw, gy - hh, gx + hw, gy + hh)

    def _clearance_top(self, exclude: int | None) -> float:
        tops = [self.world.top(k) for k in range(len(self.world.objects)) if k != exclude]
        return max(tops, default=self.world.table_top)

    def _tip_over(self, xy, held: int | None) -> list[float]:
        """Returns the transit point above xy: clear of every object, with `held` hanging below."""
        tall = self.world.objects[held].tall if held is not None else 0.0
        z = self._clearance_top(held) + tall + self.cfg.suction.lift_clearance
        return [float(xy[0]), float(xy[1]), z]

    def _support_top(self, i: int, xy) -> float:
        """Returns the z that object i will stand on at xy: its stacking base's top, or the table."""
        base = self.world.domain.stacking.get(self.world.objects[i].category)
        for k, o in enumerate(self.world.objects):
            if k == i or o.category != base:
                continue
            u, v = geometry.axes(self.world.yaw(k))
            d = np.asarray(xy[:2], dtype=float) - self.world.xy(k)
            if abs(float(d @ u[0])) <= o.width / 2 and abs(float(d @ v[0])) <= o.height / 2:
                return self.world.top(k)
        return self.world.table_top

    def _transport(self, k: int, target_xy, failure_owner: int, yaw: float | None = None) -> bool:
        """Picks object k and places it at target_xy, turned to `yaw` (none: as it lies); returns
        False (recording why) on failure.

        The empty tip turns back to 0 on its way to the pick (suction grips at any turn), so every
        turn in transit starts from there and the wrist stays well inside its limits."""
        self._active = k
        self._touching = set()
        try:
            xy = self.world.xy(k)
            self._counting = True
            self.ctrl.move_tip(self._tip_over(xy, None), yaw=0.0)
            self._counting = False
            start_top = self.world.top(k)
            self.gripper.pick(k)
            self._counting = True
            self.ctrl.move_tip(self._tip_over(self.ctrl.tip()[0][:2], k))
            if self.world.top(k) < start_top + 0.5 * self.cfg.suction.lift_clearance:
                raise GraspError(f"object {k} was not lifted")
            tip_xy = self._carry(k, np.asarray(target_xy, dtype=float), yaw)
            support = self._support_top(k, target_xy)
            tall = self.world.objects[k].tall
            self.ctrl.move_tip([tip_xy[0], tip_xy[1], support + tall + self.cfg.suction.approach_clearance])
            self._counting = False
            self.gripper.release(support)
            self._counting = True
            self.ctrl.move_tip(self._tip_over(tip_xy, None))
            return True
        except IKError:
            reason = "unreachable"
        except GraspError:
            reason = "grasp_failed"
        except MotionBlocked:
            reason = "arm_blocked"
        finally:
            self._counting = False
        if self.gripper.held is not None:
            self._set_down(k)
        owner = self.records[failure_owner]
        owner.reason = owner.reason or reason
        return False

    def tip_turns(self, k: int, yaw: float | None) -> list[float]:
        """Returns the tip turns that hold object k at `yaw` modulo its symmetry, the smallest
        turn from the present one first (a half-turn-symmetric fork has two within a turn either
        way); only the present turn when `yaw` is none or k is round."""
        now = self.ctrl.tip_yaw
        symmetry = self.world.domain.symmetry(self.world.objects[k].category)
        period = geometry.PERIOD[symmetry]
        if yaw is None or period == 0.0:
            return [now]
        d = float(geometry.fold_yaw(self.gripper.tip_yaw_for(yaw) - now, symmetry))  # the least turn
        turns = [d + m * period for m in range(-2, 3)]
        return [now + t for t in sorted((t for t in turns if abs(t) < 2 * np.pi), key=abs)]

    def _carry(self, k: int, target_xy: np.ndarray, yaw: float | None) -> np.ndarray:
        """Carries held object k over target_xy, turning it to `yaw` on the way, along the first of
        tip_turns whose straight path keeps to the joint limits (in joint space when none does);
        returns the tip's place over the target. Raises IKError when no posture holds it there."""
        first = None
        for turn in self.tip_turns(k, yaw):
            tip_xy = target_xy - self.gripper.offset_at(turn)
            first = first or (turn, tip_xy)
            try:
                path = self.ctrl.cartesian_path(self._tip_over(tip_xy, k), turn)
            except IKError:
                continue
            self.ctrl.move_path(path, turn)
            return tip_xy
        turn, tip_xy = first
        self.ctrl.move_path([self.ctrl.solve(self._tip_over(tip_xy, k), turn)], turn)
        return tip_xy

    def _set_down(self, k: int) -> None:
        """Lowers a held object straight down and lets go, so a failure does not drop it from high."""
        try:
            self.gripper.release(self._support_top(k, self.world.xy(k)))
        except (IKError, MotionBlocked):
            pass
        self.gripper.drop()


def goal_blockers(world: World, i: int, goal, candidates: Sequence[int], clearance: float) -> list[int]:
    """Returns the candidates that object i, at its goal (x, y, and yaw; without one, as it lies
    now), would collide with.

    Uses getClosestPoints against i's own collision shape placed at the goal, so nothing moves.
    """
    o = world.objects[i]
    goal = [float(v) for v in goal]
    centre = [goal[0], goal[1], world.table_top + o.tall / 2 + 0.001]
    turn = upright(goal[2] if len(goal) > 2 else world.yaw(i))
    hits = []
    for j in candidates:
        if j == i:
            continue
        pts = p.getClosestPoints(bodyA=world.objects[j].body, bodyB=-1, distance=clearance,
                                 collisionShapeB=o.shape, collisionShapePositionB=centre,
                                 collisionShapeOrientationB=turn, physicsClientId=world.client)
        if pts:
            hits.append(j)
    return hits


def free_place(world: World, j: int, avoid: Sequence[tuple[float, float, float, float]], step: float,
               margin: float, reachable: Callable[[np.ndarray], bool] | None = None,
               yaw: float | None = None) -> np.ndarray | None:
    """Returns the free place nearest to object j inside the workspace, or None.

    Free: j's box there, turned to `yaw` (none: as it lies now), keeps `margin` from the `avoid`
    boxes (goals still to be used), j's shape there touches no other object (getClosestPoints),
    and `reachable(xy)` holds (the arm can set j down there; not asked without it).
    """
    o = world.objects[j]
    yaw = world.yaw(j) if yaw is None else float(yaw)
    turn = upright(yaw)
    box_half = geometry.aabb_half_extents([[o.width, o.height]], yaw)[0]
    half = world.domain.ws.half_extent - box_half
    if np.any(half < 0):
        return None
    xs = np.arange(-half[0], half[0] + 1e-9, step)
    ys = np.arange(-half[1], half[1] + 1e-9, step)
    grid = np.array(np.meshgrid(xs, ys)).reshape(2, -1).T
    here = world.xy(j)
    grid = grid[np.lexsort((grid[:, 1], grid[:, 0], np.linalg.norm(grid - here, axis=1)))]
    boxes = np.array(list(avoid), dtype=float).reshape(-1, 4)
    hw, hh = box_half[0] + margin, box_half[1] + margin
    if len(boxes):
        clear = ~((grid[:, None, 0] - hw < boxes[None, :, 2]) & (grid[:, None, 0] + hw > boxes[None, :, 0])
                  & (grid[:, None, 1] - hh < boxes[None, :, 3]) & (grid[:, None, 1] + hh > boxes[None, :, 1])).any(axis=1)
        grid = grid[clear]
    others = [k for k in range(len(world.objects)) if k != j]
    for xy in grid:
        pos = [float(xy[0]), float(xy[1]), world.table_top + o.tall / 2 + 0.002]
        if not any(
            p.getClosestPoints(bodyA=world.objects[k].body, bodyB=-1, distance=margin, collisionShapeB=o.shape,
                               collisionShapePositionB=pos, collisionShapeOrientationB=turn,
                               physicsClientId=world.client)
            for k in others
        ) and (reachable is None or reachable(xy)):
            return xy
    return None
