"""The paper's test-time rearrangement (Algorithm 1): containers first; for each object, move
away the not-yet-moved objects its goal would collide with, then pick and place it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pybullet as p

from lvdiffusor.domains import Domain
from lvdiffusor.sim.arm import ArmController, IKError, MotionBlocked
from lvdiffusor.sim.suction import GraspError, SuctionGripper
from lvdiffusor.sim.world import World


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
    goals: np.ndarray  # (N, 2)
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
        for pos, i in enumerate(order):
            pending = list(order[pos + 1:])  # not yet moved: these may stand in i's way
            if np.linalg.norm(self.world.xy(i) - self.goals[i]) < self.cfg.success_tolerance / 4:
                continue  # already at its goal
            try:
                self.ctrl.solve(self._tip_over(self.goals[i], i))
            except IKError:
                self.records[i].reason = "unreachable_goal"
                continue
            if not self._can_set_down(i, self.goals[i]):
                # reachable in transit but not down at the goal: nothing is moved for it
                self.records[i].reason = "unreachable_goal"
                continue
            blocked = False
            for j in goal_blockers(self.world, i, self.goals[i], pending, self.cfg.planner.goal_clearance):
                place = self._away_place(i, j, pending)
                if place is None or not self._transport(j, place, failure_owner=i):
                    self.records[i].reason = self.records[i].reason or "blocked_goal"
                    blocked = True
                    break
                self.records[j].moved_away += 1
            if not blocked:
                self._transport(i, self.goals[i], failure_owner=i)

    def _away_place(self, i: int, j: int, pending: Sequence[int]) -> np.ndarray | None:
        """Returns where to move blocker j: off every goal still to be used if there is room,
        else off i's goal only (j then blocks a later goal and is moved again, like any other)."""
        step, margin = self.cfg.planner.free_place_step, self.cfg.planner.free_place_margin
        strict = [self._goal_box(k) for k in [i, *pending] if k != j]
        reach = functools.partial(self._can_set_down, j)
        place = free_place(self.world, j, strict, step, margin, reach)
        if place is None:
            place = free_place(self.world, j, [self._goal_box(i)], step, margin, reach)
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
        o = self.world.objects[k]
        gx, gy = self.goals[k]
        return (gx - o.width / 2, gy - o.height / 2, gx + o.width / 2, gy + o.height / 2)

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
            kx, ky = self.world.xy(k)
            if abs(xy[0] - kx) <= o.width / 2 and abs(xy[1] - ky) <= o.height / 2:
                return self.world.top(k)
        return self.world.table_top

    def _transport(self, k: int, target_xy, failure_owner: int) -> bool:
        """Picks object k and places it at target_xy; returns False (recording why) on failure."""
        self._active = k
        self._touching = set()
        try:
            xy = self.world.xy(k)
            self._counting = True
            self.ctrl.move_tip(self._tip_over(xy, None))
            self._counting = False
            start_top = self.world.top(k)
            self.gripper.pick(k)
            self._counting = True
            self.ctrl.move_tip(self._tip_over(self.ctrl.tip()[0][:2], k))
            if self.world.top(k) < start_top + 0.5 * self.cfg.suction.lift_clearance:
                raise GraspError(f"object {k} was not lifted")
            tip_xy = np.asarray(target_xy) - self.gripper.offset
            self.ctrl.move_tip(self._tip_over(tip_xy, k))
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

    def _set_down(self, k: int) -> None:
        """Lowers a held object straight down and lets go, so a failure does not drop it from high."""
        try:
            self.gripper.release(self._support_top(k, self.world.xy(k)))
        except (IKError, MotionBlocked):
            pass
        self.gripper.drop()


def goal_blockers(world: World, i: int, goal_xy, candidates: Sequence[int], clearance: float) -> list[int]:
    """Returns the candidates that object i, translated to its goal, would collide with.

    Uses getClosestPoints against i's own collision shape placed at the goal, so nothing moves.
    """
    o = world.objects[i]
    goal = [float(goal_xy[0]), float(goal_xy[1]), world.table_top + o.tall / 2 + 0.001]
    hits = []
    for j in candidates:
        if j == i:
            continue
        pts = p.getClosestPoints(bodyA=world.objects[j].body, bodyB=-1, distance=clearance,
                                 collisionShapeB=o.shape, collisionShapePositionB=goal,
                                 physicsClientId=world.client)
        if pts:
            hits.append(j)
    return hits


def free_place(world: World, j: int, avoid: Sequence[tuple[float, float, float, float]], step: float,
               margin: float, reachable: Callable[[np.ndarray], bool] | None = None) -> np.ndarray | None:
    """Returns the free place nearest to object j inside the workspace, or None.

    Free: j's box there keeps `margin` from the `avoid` boxes (goals still to be used), j's
    shape there touches no other object (getClosestPoints), and `reachable(xy)` holds (the arm
    can set j down there; not asked without it).
    """
    o = world.objects[j]
    half = world.domain.ws.half_extent - np.array([o.width, o.height]) / 2
    if np.any(half < 0):
        return None
    xs = np.arange(-half[0], half[0] + 1e-9, step)
    ys = np.arange(-half[1], half[1] + 1e-9, step)
    grid = np.array(np.meshgrid(xs, ys)).reshape(2, -1).T
    here = world.xy(j)
    grid = grid[np.lexsort((grid[:, 1], grid[:, 0], np.linalg.norm(grid - here, axis=1)))]
    boxes = np.array(list(avoid), dtype=float).reshape(-1, 4)
    hw, hh = o.width / 2 + margin, o.height / 2 + margin
    if len(boxes):
        clear = ~((grid[:, None, 0] - hw < boxes[None, :, 2]) & (grid[:, None, 0] + hw > boxes[None, :, 0])
                  & (grid[:, None, 1] - hh < boxes[None, :, 3]) & (grid[:, None, 1] + hh > boxes[None, :, 1])).any(axis=1)
        grid = grid[clear]
    others = [k for k in range(len(world.objects)) if k != j]
    for xy in grid:
        pos = [float(xy[0]), float(xy[1]), world.table_top + o.tall / 2 + 0.002]
        if not any(
            p.getClosestPoints(bodyA=world.objects[k].body, bodyB=-1, distance=margin, collisionShapeB=o.shape,
                               collisionShapePositionB=pos, physicsClientId=world.client)
            for k in others
        ) and (reachable is None or reachable(xy)):
            return xy
    return None
