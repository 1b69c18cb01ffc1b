"""A UR10 arm built from its published kinematics, with IK and bounded position-control motion.

pybullet_data has no UR robot, so the arm is assembled here with `createMultiBody` from the
UR10's joint offsets (Universal Robots' published kinematic parameters, in the URDF convention
of ROS ur_description) and capsule links for collision. The last, fixed link is the suction
tip: its frame origin is the tip's point and its +z axis points out of the tool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

# (parent-frame position, parent-frame rpy, axis in the child frame, mass kg) per revolute joint.
_UR10_JOINTS = (
    ((0.0, 0.0, 0.1273), (0.0, 0.0, 0.0), (0, 0, 1), 7.778),  # shoulder pan
    ((0.0, 0.220941, 0.0), (0.0, math.pi / 2, 0.0), (0, 1, 0), 12.93),  # shoulder lift
    ((0.0, -0.1719, 0.612), (0.0, 0.0, 0.0), (0, 1, 0), 3.87),  # elbow
    ((0.0, 0.0, 0.5723), (0.0, math.pi / 2, 0.0), (0, 1, 0), 1.96),  # wrist 1
    ((0.0, 0.1149, 0.0), (0.0, 0.0, 0.0), (0, 0, 1), 1.96),  # wrist 2
    ((0.0, 0.0, 0.1157), (0.0, 0.0, 0.0), (0, 1, 0), 0.202),  # wrist 3
)
_FLANGE = 0.0922  # wrist 3 to tool flange, along the wrist-3 +y axis
# Capsule (radius, length, centre offset along the link's z) per link, for collision.
_LINK_CAPSULES = (
    (0.075, 0.10, 0.0),
    (0.065, 0.612, 0.306),
    (0.055, 0.5723, 0.286),
    (0.045, 0.09, 0.0),
    (0.045, 0.09, 0.0),
    (0.040, 0.06, 0.0),
)
# Joint limits (rad). The UR10 allows +-2 pi on every joint; here the shoulder stays above the
# base's horizontal plane and the elbow up and off its fold, so every solution is one posture
# family and a joint-space move between two of them does not sweep the arm through the table.
UR10_LOWER = np.array([-2 * math.pi, -math.pi, 0.0, -2 * math.pi, -2 * math.pi, -2 * math.pi])
UR10_UPPER = np.array([2 * math.pi, 0.0, 0.95 * math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi])
# Tool pointing down, the elbow up, reaching along +y (over the table): IK's default seed.
UR10_REST = np.array([math.pi / 2, -1.9, 1.9, -1.57, -1.57, 0.0])
# The same, turned to face away from the table, so that top-down images do not see the arm.
UR10_HOME = np.array([-math.pi / 2, -1.9, 1.9, -1.57, -1.57, 0.0])
def tip_down(yaw: float = 0.0) -> tuple[float, float, float, float]:
    """Returns the tip's orientation pointing straight down, turned `yaw` rad about the world's z
    (a held object turns with it: the suction weld is rigid)."""
    return p.getQuaternionFromEuler([math.pi, 0.0, float(yaw)])


TIP_DOWN = tip_down(0.0)
_MAX_WAYPOINT_JUMP = 0.8  # rad between the IK solutions of two points of one straight tip move


@dataclass
class ArmBody:
    """The arm in one client: its body id, revolute joint indices and the tip link."""

    client: int
    body: int
    joints: list[int]
    tip_link: int


def build_arm(client: int, base_position, tip_length: float, tip_radius: float, scale: float = 1.0,
              rgba=(0.55, 0.6, 0.7, 1)) -> ArmBody:
    """Returns the UR10 (its lengths times `scale`) with its suction tip, fixed at `base_position`."""
    shapes, visuals, masses, positions, orientations, axes = [], [], [], [], [], []
    for (pos, rpy, axis, mass), (radius, length, offset) in zip(_UR10_JOINTS, _LINK_CAPSULES):
        radius, length, offset = radius * scale, length * scale, offset * scale
        shapes.append(p.createCollisionShape(p.GEOM_CAPSULE, radius=radius, height=length,
                                             collisionFramePosition=[0, 0, offset], physicsClientId=client))
        visuals.append(p.createVisualShape(p.GEOM_CAPSULE, radius=radius, length=length, rgbaColor=rgba,
                                           visualFramePosition=[0, 0, offset], physicsClientId=client))
        masses.append(mass)
        positions.append(tuple(scale * v for v in pos))
        orientations.append(p.getQuaternionFromEuler(rpy))
        axes.append(axis)
    # The tip: a thin cylinder from the flange to the suction point, its frame at the point.
    shapes.append(p.createCollisionShape(p.GEOM_CYLINDER, radius=tip_radius, height=tip_length,
                                         collisionFramePosition=[0, 0, -tip_length / 2], physicsClientId=client))
    visuals.append(p.createVisualShape(p.GEOM_CYLINDER, radius=tip_radius, length=tip_length,
                                       rgbaColor=(0.2, 0.2, 0.2, 1), visualFramePosition=[0, 0, -tip_length / 2],
                                       physicsClientId=client))
    masses.append(0.1)
    positions.append((0.0, _FLANGE * scale + tip_length, 0.0))
    orientations.append(p.getQuaternionFromEuler([-math.pi / 2, 0.0, 0.0]))  # tip +z along flange +y
    axes.append((0, 0, 1))
    n = len(masses)
    base_shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=0.08, height=0.04,
                                        collisionFramePosition=[0, 0, 0.02], physicsClientId=client)
    body = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=base_shape,
        basePosition=list(base_position),
        linkMasses=masses,
        linkCollisionShapeIndices=shapes,
        linkVisualShapeIndices=visuals,
        linkPositions=positions,
        linkOrientations=orientations,
        linkInertialFramePositions=[(0, 0, 0)] * n,
        linkInertialFrameOrientations=[(0, 0, 0, 1)] * n,
        linkParentIndices=list(range(n)),
        linkJointTypes=[p.JOINT_REVOLUTE] * (n - 1) + [p.JOINT_FIXED],
        linkJointAxis=axes,
        physicsClientId=client,
    )
    joints = list(range(n - 1))
    for j, q in zip(joints, UR10_HOME):
        p.resetJointState(body, j, q, physicsClientId=client)
    # The tip is the link that touches objects; the arm's own links never collide with each other.
    return ArmBody(client, body, joints, tip_link=n - 1)


class IKError(RuntimeError):
    """No joint configuration within the limits puts the tip at the target."""


class MotionBlocked(RuntimeError):
    """The arm did not reach its joint target within the step bound (something is in the way)."""


# How near its pedestal a link past the shoulder may come in a posture IK returns (m).
PEDESTAL_GAP = 0.01


class Kinematics:
    """Iteratively refined IK on a kinematic twin of the arm in its own DIRECT client.

    The twin is reset freely to evaluate forward kinematics, so the simulated arm is never
    disturbed. Each refinement starts from the previous answer, clipped into the joint limits.
    """

    def __init__(self, base_position, tip_length: float, tip_radius: float, scale: float = 1.0,
                 refinements: int = 8, tolerance: float = 1e-3, orientation_tolerance: float = 1e-3,
                 pedestal: tuple | None = None):
        """`pedestal`: (centre, half extents) of the box the arm's base stands on, or None. A
        posture whose links past the shoulder come within PEDESTAL_GAP of it is no solution: the
        arm would press against its own stand, short of the target."""
        self.client = p.connect(p.DIRECT)
        self.twin = build_arm(self.client, base_position, tip_length, tip_radius, scale)
        self.refinements = refinements
        self.tolerance = tolerance
        self.orientation_tolerance = orientation_tolerance
        self.pedestal = None
        if pedestal is not None:
            centre, half = pedestal
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half), physicsClientId=self.client)
            self.pedestal = p.createMultiBody(0, shape, -1, list(centre), physicsClientId=self.client)

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def forward(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Returns the tip's (position, quaternion) at joint angles q."""
        for j, qj in zip(self.twin.joints, q):
            p.resetJointState(self.twin.body, j, float(qj), physicsClientId=self.client)
        state = p.getLinkState(self.twin.body, self.twin.tip_link, computeForwardKinematics=True,
                               physicsClientId=self.client)
        return np.array(state[4]), np.array(state[5])

    def hits_pedestal(self, q) -> bool:
        """Returns whether the arm at joint angles q reaches into its pedestal (False without one)."""
        if self.pedestal is None:
            return False
        self.forward(q)
        points = p.getClosestPoints(self.twin.body, self.pedestal, PEDESTAL_GAP, physicsClientId=self.client)
        return any(c[3] not in (-1, 0) for c in points)  # the base turns on it: links -1 and 0 touch

    def solve(self, target, seed, orientation=TIP_DOWN) -> np.ndarray:
        """Returns joint angles within the limits that put the tip at `target` in `orientation`
        (pointing down by default). A posture past a joint limit is clipped to it, so it misses the
        target and is no solution: every answer keeps to the limits.

        Raises IKError with the remaining error when the refinements do not converge, or when the
        posture they converge to reaches into the pedestal.
        """
        target = [float(v) for v in target]
        q = np.clip(np.asarray(seed, dtype=float), UR10_LOWER, UR10_UPPER)
        err = ang = math.inf
        for _ in range(self.refinements):
            self.forward(q)
            sol = p.calculateInverseKinematics(
                self.twin.body, self.twin.tip_link, target, orientation,
                maxNumIterations=100, residualThreshold=1e-6, physicsClientId=self.client,
            )
            q = np.clip(np.array(sol[: len(self.twin.joints)]), UR10_LOWER, UR10_UPPER)
            pos, quat = self.forward(q)
            err = float(np.linalg.norm(pos - target))
            ang = 1.0 - abs(float(np.dot(quat, orientation)))
            if err < self.tolerance and ang < self.orientation_tolerance:
                if self.hits_pedestal(q):
                    raise IKError(f"the posture for {np.round(target, 3).tolist()} reaches into the pedestal")
                return q
        raise IKError(f"IK did not reach {np.round(target, 3).tolist()}: {err * 1000:.1f} mm off")


def aimed_seeds(base, target) -> list[np.ndarray]:
    """Returns IK seeds facing `target` from the base: elbow-up postures, stretched to folded."""
    aim = math.atan2(target[1] - base[1], target[0] - base[0])
    seeds = []
    for lift, elbow in ((-1.9, 1.9), (-1.2, 2.4), (-0.7, 2.7), (-2.4, 1.2)):
        seeds.append(np.array([aim, lift, elbow, -(lift + elbow) - math.pi / 2, -math.pi / 2, 0.0]))
    return seeds


class ArmController:
    """Moves the simulated arm by position control, in bounded numbers of simulation steps.

    Every move interpolates in joint space at sim.arm.joint_speed for the fastest joint, then
    waits for the joints to settle; no loop runs longer than sim.max_steps_per_action steps.
    The tip always points down; `tip_yaw` is its turn about the world's z (0 at the start), which
    every solve keeps unless a move is given a new one.
    """

    def __init__(self, world, kinematics: Kinematics, base):
        self.world = world
        self.kin = kinematics
        self.base = base
        self.cfg = world.cfg
        self.arm: ArmBody = world.arm
        self.tip_yaw = 0.0

    def q(self) -> np.ndarray:
        states = p.getJointStates(self.arm.body, self.arm.joints, physicsClientId=self.arm.client)
        return np.array([s[0] for s in states])

    def tip(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns the simulated tip's (position, quaternion)."""
        state = p.getLinkState(self.arm.body, self.arm.tip_link, computeForwardKinematics=True,
                               physicsClientId=self.arm.client)
        return np.array(state[4]), np.array(state[5])

    def solve(self, target, yaw: float | None = None) -> np.ndarray:
        """Returns joint angles putting the tip at `target` (pointing down, turned `yaw`, by
        default its present turn), near the current ones.

        Raises IKError when no seed converges within the joint limits.
        """
        orientation = tip_down(self.tip_yaw if yaw is None else yaw)
        last = None
        for seed in [self.q(), *aimed_seeds(self.base, target)]:
            try:
                return self.kin.solve(target, seed, orientation)
            except IKError as err:
                last = err
        raise last  # type: ignore[misc]

    def _command(self, q, qd=None) -> None:
        n = len(self.arm.joints)
        p.setJointMotorControlArray(
            self.arm.body, self.arm.joints, p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q],
            targetVelocities=[float(v) for v in (qd if qd is not None else np.zeros(n))],
            forces=[self.cfg.arm.joint_force] * n,
            positionGains=[self.cfg.arm.position_gain] * n,
            physicsClientId=self.arm.client,
        )

    def move_to(self, q_target, speed: float | None = None, until=None) -> bool:
        """Moves to joint angles q_target; returns whether `until()` held (True without one).

        A guarded move (with `until`) that stalls returns False. An unguarded one that stops
        making progress short of its target, or runs past the step bound, raises MotionBlocked.
        """
        return self.move_through([q_target], speed, until)

    def move_through(self, path, speed: float | None = None, until=None) -> bool:
        """Moves along joint-space waypoints without stopping, then settles on the last one."""
        dt = self.cfg.time_step
        budget = self.cfg.max_steps_per_action
        q0 = self.q()
        for q1 in path:
            q1 = np.asarray(q1, dtype=float)
            span = float(np.max(np.abs(q1 - q0)))
            n = min(max(1, int(math.ceil(span / ((speed or self.cfg.arm.joint_speed) * dt)))), budget)
            qd = (q1 - q0) / (n * dt)
            for k in range(1, n + 1):
                self._command(q0 + (q1 - q0) * (k / n), qd)
                self.world.step()
                if until is not None and until():
                    self._command(self.q())
                    return True
            q0 = q1
        return self._settle(q0, until)

    def _settle(self, q_target, until) -> bool:
        self._command(q_target)
        tol = self.cfg.arm.settle_tolerance
        best, since = math.inf, 0
        error = math.inf
        for _ in range(self.cfg.max_steps_per_action):
            if until is not None and until():
                self._command(self.q())
                return True
            error = float(np.max(np.abs(self.q() - q_target)))
            if error < tol:
                return until is None
            # No progress for a while: pressed against something, or held a little short by a load.
            best, since = (error, 0) if error < best - 1e-4 else (best, since + 1)
            if since > 48:
                if until is not None:
                    self._command(self.q())  # a guarded move that stalled: stop pushing
                    return False
                if error < 10 * tol:
                    return True
                break
            self.world.step()
        raise MotionBlocked(f"the arm stopped {error:.3f} rad short of its target")

    def cartesian_path(self, target, yaw: float | None = None) -> list[np.ndarray]:
        """Returns joint waypoints that keep the tip on the straight line to `target`, turning it
        evenly from its present turn to `yaw` on the way (none: it keeps its turn), by at most
        sim.arm.turn_step between two waypoints.

        Raises IKError when a point of the line cannot be reached within the joint limits.
        """
        start, _ = self.tip()
        target = np.asarray(target, dtype=float)
        yaw0 = self.tip_yaw
        turn = 0.0 if yaw is None else float(yaw) - yaw0
        n = max(1, int(math.ceil(np.linalg.norm(target - start) / self.cfg.arm.cartesian_step)),
                int(math.ceil(abs(turn) / self.cfg.arm.turn_step)))
        path, q = [], self.q()
        for k in range(1, n + 1):
            q_next = self.kin.solve(start + (target - start) * (k / n), q, tip_down(yaw0 + turn * (k / n)))
            # A jump between neighbouring waypoints is a switch of IK branch, not a straight line.
            if float(np.max(np.abs(q_next - q))) > _MAX_WAYPOINT_JUMP:
                raise IKError("the straight line needs a change of arm posture")
            q = q_next
            path.append(q)
        return path

    def move_tip(self, target, yaw: float | None = None) -> None:
        """Moves the tip in a straight line to `target` (pointing down), so that a lifted or
        lowered object goes straight up or down, turning it to `yaw` on the way (none: it keeps its
        turn); where the line leaves the reachable space it moves in joint space instead. Raises
        IKError or MotionBlocked."""
        try:
            path = self.cartesian_path(target, yaw)
        except IKError:
            path = [self.solve(target, yaw)]
        self.move_path(path, yaw)

    def move_path(self, path, yaw: float | None = None) -> None:
        """Moves along a path that cartesian_path (or solve) made for the tip turn `yaw` (none:
        the present one), and holds that turn from then on. Raises MotionBlocked."""
        if yaw is not None:
            self.tip_yaw = float(yaw)
        self.move_through(path)

    def lower_until(self, bottom, until) -> bool:
        """Lowers the tip towards `bottom` at the lowering speed; returns whether `until()` held."""
        start, _ = self.tip()
        q_bottom = self.solve(bottom)
        span = float(np.max(np.abs(q_bottom - self.q())))
        duration = max(float(np.linalg.norm(np.asarray(bottom) - start)) / self.cfg.suction.lowering_speed,
                       self.cfg.time_step)
        return self.move_to(q_bottom, speed=max(span / duration, 1e-3), until=until)
