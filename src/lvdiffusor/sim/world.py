"""The simulated world of one episode: a table of the domain's workspace, the objects as
primitives and the arm, rebuilt from scratch each time (pybullet's state restore is unreliable).

Table frame (DESIGN.md section 3) = world x, y; the table top is at z = sim.table_height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pybullet as p

from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.scene import Scene
from lvdiffusor.sim.arm import ArmBody, build_arm
from lvdiffusor.sim.config import SimConfig


class PhysicsExplosion(RuntimeError):
    """An object's pose became NaN or it moved faster than sim.max_speed."""


@dataclass
class SimObject:
    """One object of the scene as a body: its primitive's collision shape and size."""

    index: int
    category: str
    body: int
    shape: int
    width: float
    height: float
    tall: float  # its height along z (m)


@dataclass
class World:
    """A built episode world in one pybullet client, counting its simulation steps."""

    client: int
    cfg: SimConfig
    domain: Domain
    table_top: float
    table: int
    arm: ArmBody
    objects: list[SimObject]
    steps: int = 0
    on_step: list[Callable[[], None]] = field(default_factory=list)

    def step(self, n: int = 1) -> None:
        """Advances n fixed time steps; raises PhysicsExplosion when an object blows up."""
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
            self.steps += 1
            if self.steps % 8 == 0:
                self.check_physics()
            for hook in self.on_step:
                hook()

    def check_physics(self) -> None:
        for o in self.objects:
            pos, _ = p.getBasePositionAndOrientation(o.body, physicsClientId=self.client)
            lin, _ = p.getBaseVelocity(o.body, physicsClientId=self.client)
            speed = math.sqrt(sum(v * v for v in lin))
            if not all(math.isfinite(v) for v in pos) or not speed <= self.cfg.max_speed:
                raise PhysicsExplosion(f"object {o.index} ({o.category}) at speed {speed:.3g} m/s")

    @property
    def sim_time(self) -> float:
        return self.steps * self.cfg.time_step

    def pose(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Returns (position, quaternion) of object i."""
        pos, quat = p.getBasePositionAndOrientation(self.objects[i].body, physicsClientId=self.client)
        return np.array(pos), np.array(quat)

    def xy(self, i: int) -> np.ndarray:
        return self.pose(i)[0][:2]

    def yaw(self, i: int) -> float:
        """Returns object i's turn about the world's z (rad, in [-pi, pi]): its heading as it stands."""
        return heading(self.pose(i)[1])

    def top(self, i: int) -> float:
        """Returns the z of object i's top face (it stands upright)."""
        return float(self.pose(i)[0][2]) + self.objects[i].tall / 2.0

    def tilt(self, i: int) -> float:
        """Returns the angle (rad) between object i's up axis and the world's."""
        m = np.array(p.getMatrixFromQuaternion(self.pose(i)[1])).reshape(3, 3)
        return float(math.acos(np.clip(m[2, 2], -1.0, 1.0)))

    def body_index(self) -> dict[int, int]:
        return {o.body: o.index for o in self.objects}

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)


def _object_body(client: int, cfg: SimConfig, index: int, category: str, width: float, height: float,
                 x: float, y: float, yaw: float, z0: float) -> SimObject:
    spec = cfg.body(category)
    if spec.shape == "box":
        half = [width / 2.0, height / 2.0, spec.height / 2.0]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=spec.rgba, physicsClientId=client)
    else:
        radius = min(width, height) / 2.0
        shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=spec.height, physicsClientId=client)
        visual = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=spec.height, rgbaColor=spec.rgba,
                                     physicsClientId=client)
    body = p.createMultiBody(spec.mass, shape, visual, [x, y, z0 + spec.height / 2.0], upright(yaw),
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=spec.friction, spinningFriction=0.001, rollingFriction=0.0005,
                     physicsClientId=client)
    return SimObject(index, category, body, shape, width, height, spec.height)


def build_world(domain: Domain, initial: Scene, cfg: SimConfig, gui: bool = False) -> World:
    """Returns a fresh world holding the scene's objects at their initial poses (x, y, yaw), upright."""
    try:
        client = p.connect(p.GUI if gui else p.DIRECT)
    except p.error as err:
        raise LvdError(f"pybullet could not open {'its GUI' if gui else 'a DIRECT client'}: {err}") from None
    if client < 0:
        raise LvdError(f"pybullet could not open {'its GUI (is a display there?)' if gui else 'a DIRECT client'}")
    try:
        p.resetSimulation(physicsClientId=client)
        p.setPhysicsEngineParameter(
            fixedTimeStep=cfg.time_step,
            numSolverIterations=cfg.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=client,
        )
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        top = cfg.table_height
        ws = domain.ws
        floor = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
        p.createMultiBody(0, floor, -1, [0, 0, 0], physicsClientId=client)
        half = [ws.width / 2 + cfg.table_margin, ws.height / 2 + cfg.table_margin, 0.025]
        table_shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
        table_visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=(0.72, 0.6, 0.45, 1),
                                           physicsClientId=client)
        table = p.createMultiBody(0, table_shape, table_visual, [0, 0, top - 0.025], physicsClientId=client)
        p.changeDynamics(table, -1, lateralFriction=0.6, physicsClientId=client)
        objects = [
            _object_body(client, cfg, i, o.category, o.width, o.height, o.x, o.y, o.yaw, top)
            for i, o in enumerate(initial.objects)
        ]
        base = arm_base(domain, cfg)
        centre, pedestal_half = pedestal_box(base)
        pedestal = p.createCollisionShape(p.GEOM_BOX, halfExtents=pedestal_half, physicsClientId=client)
        stand = p.createMultiBody(0, pedestal, -1, centre, physicsClientId=client)
        arm = build_arm(client, base, cfg.suction.tip_length, cfg.suction.tip_radius, cfg.arm.scale)
        for link in (-1, 0):  # the arm's base turns on its pedestal
            p.setCollisionFilterPair(stand, arm.body, -1, link, 0, physicsClientId=client)
        return World(client, cfg, domain, top, table, arm, objects)
    except Exception:
        p.disconnect(client)
        raise


def heading(quat) -> float:
    """Returns the turn about the world's z (rad, in [-pi, pi]) of the x axis of an orientation
    `quat`: an upright body's yaw, and a downward tip's (arm.tip_down's yaw)."""
    m = np.array(p.getMatrixFromQuaternion(list(quat))).reshape(3, 3)
    return float(math.atan2(m[1, 0], m[0, 0]))


def upright(yaw: float) -> list[float]:
    """Returns the quaternion of a body standing upright, turned `yaw` rad about the world's z."""
    return list(p.getQuaternionFromEuler([0.0, 0.0, float(yaw)]))


def pedestal_box(base) -> tuple[list[float], list[float]]:
    """Returns (centre, half extents) of the pedestal under the arm's base: a column no wider
    than the base, from the floor to the base."""
    return [base[0], base[1], base[2] / 2.0], [0.07, 0.07, base[2] / 2.0]


def arm_base(domain: Domain, cfg: SimConfig) -> tuple[float, float, float]:
    """Returns the arm's base position: behind the near edge's centre, on a pedestal."""
    return (0.0, -domain.ws.height / 2.0 - cfg.arm.base_offset, cfg.table_height + cfg.arm.base_height)
