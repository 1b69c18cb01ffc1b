"""The suction gripper: a tip on the end-effector that lowers until it touches an object,
welds it with a JOINT_FIXED constraint, and releases it once the held object touches something.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from lvdiffusor.sim.arm import ArmController
from lvdiffusor.sim.world import World, heading


class GraspError(RuntimeError):
    """The tip did not touch the object within the step bound, or the object was not lifted."""


class SuctionGripper:
    """Picks and releases objects of a world with the arm's suction tip."""

    def __init__(self, world: World, controller: ArmController):
        self.world = world
        self.ctrl = controller
        self.cfg = world.cfg.suction
        self.held: int | None = None
        self._weld: int | None = None
        self.offset = np.zeros(2)  # held object's centre minus the tip's, in the table plane, as welded
        self.weld_tip_yaw = 0.0  # the tip's turn about z when it welded the held object
        self.weld_yaw = 0.0  # the held object's yaw then: it turns with the tip from there

    def _tip_touches(self, body: int) -> bool:
        arm = self.world.arm
        return bool(p.getContactPoints(bodyA=arm.body, bodyB=body, linkIndexA=arm.tip_link,
                                       physicsClientId=self.world.client))

    def _held_touches_something(self) -> bool:
        o = self.world.objects[self.held]
        for c in p.getContactPoints(bodyA=o.body, physicsClientId=self.world.client):
            if c[2] != self.world.arm.body:
                return True
        return False

    def pick(self, i: int) -> None:
        """Lowers onto object i from above it, welds it, and leaves the tip where it touched.

        Raises GraspError when the tip finds no contact within lowering_depth below its top.
        """
        obj = self.world.objects[i]
        xy = self.world.xy(i)
        top = self.world.top(i)
        self.ctrl.move_tip([xy[0], xy[1], top + self.cfg.approach_clearance])
        touched = self.ctrl.lower_until([xy[0], xy[1], top - self.cfg.lowering_depth],
                                        lambda: self._tip_touches(obj.body))
        if not touched:
            raise GraspError(f"the tip found no contact with object {i} ({obj.category})")
        self._weld_to(i)

    def _weld_to(self, i: int) -> None:
        obj = self.world.objects[i]
        client = self.world.client
        arm = self.world.arm
        tip_pos, tip_quat = self.ctrl.tip()
        obj_pos, obj_quat = self.world.pose(i)
        inv_pos, inv_quat = p.invertTransform(tip_pos.tolist(), tip_quat.tolist())
        rel_pos, rel_quat = p.multiplyTransforms(inv_pos, inv_quat, obj_pos.tolist(), obj_quat.tolist())
        # The welded pair would otherwise push each other apart while the constraint holds them.
        p.setCollisionFilterPair(arm.body, obj.body, arm.tip_link, -1, 0, physicsClientId=client)
        self._weld = p.createConstraint(arm.body, arm.tip_link, obj.body, -1, p.JOINT_FIXED, [0, 0, 0],
                                        parentFramePosition=rel_pos, childFramePosition=[0, 0, 0],
                                        parentFrameOrientation=rel_quat, physicsClientId=client)
        p.changeConstraint(self._weld, maxForce=500.0 + 200.0 * self.world.cfg.body(obj.category).mass,
                           physicsClientId=client)
        self.held = i
        self.offset = obj_pos[:2] - tip_pos[:2]
        self.weld_tip_yaw = heading(tip_quat)
        self.weld_yaw = self.world.yaw(i)

    def offset_at(self, tip_yaw: float) -> np.ndarray:
        """Returns the held object's centre minus the tip's in the table plane once the tip has
        turned to `tip_yaw` (the weld turns the offset with it)."""
        a = float(tip_yaw) - self.weld_tip_yaw
        c, s = np.cos(a), np.sin(a)
        return np.array([c * self.offset[0] - s * self.offset[1], s * self.offset[0] + c * self.offset[1]])

    def tip_yaw_for(self, yaw: float) -> float:
        """Returns the tip turn that holds the held object at `yaw`."""
        return self.weld_tip_yaw + float(yaw) - self.weld_yaw

    def release(self, support_top: float) -> bool:
        """Lowers the held object onto a support whose top is at `support_top`, then unwelds.

        Returns whether the held object touched something before the weld was removed (it is
        released in any case, so that the episode goes on).
        """
        if self.held is None:
            return False
        tip, _ = self.ctrl.tip()
        bottom = [tip[0], tip[1], support_top + self.world.objects[self.held].tall - self.cfg.lowering_depth]
        touched = self.ctrl.lower_until(bottom, self._held_touches_something)
        self.drop()
        return touched

    def drop(self) -> None:
        """Removes the weld at once (also used to let go when a move fails while holding)."""
        if self.held is None:
            return
        client = self.world.client
        arm = self.world.arm
        p.removeConstraint(self._weld, physicsClientId=client)
        p.setCollisionFilterPair(arm.body, self.world.objects[self.held].body, arm.tip_link, -1, 1,
                                 physicsClientId=client)
        self.held = None
        self._weld = None
