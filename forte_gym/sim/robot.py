"""Differential-drive robot: velocity smoother (acceleration limits) and unicycle kinematics."""
from __future__ import annotations

import math

import numpy as np
import pymunk

from forte_gym.sim.world import CAT_ROBOT, COLLISION_PEDESTRIAN, COLLISION_STATIC
from forte_gym.spec import DEFAULT_ROBOT, RobotSpec


class DiffDriveRobot:
    """A TurtleBot2-like disk driven by (v, omega) commands.

    The command is first clipped to the velocity limits, then approached under the
    acceleration limits at every physics substep (as a base's velocity smoother does); the
    pose is integrated along the exact unicycle arc. The robot's pymunk shape is never added
    to the space: it is used as a query shape, so the robot can detect contacts (pymunk
    narrow phase) without pushing pedestrians.
    """

    def __init__(self, spec: RobotSpec = DEFAULT_ROBOT) -> None:
        self.config = spec
        self.pose = np.zeros(3)  # (x, y, yaw) world, m and rad
        self.velocity = np.zeros(2)  # reached (v, omega), m/s and rad/s
        self.body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.shape = pymunk.Circle(self.body, self.config.radius)
        self.shape.filter = pymunk.ShapeFilter(categories=CAT_ROBOT, mask=pymunk.ShapeFilter.ALL_MASKS())

    def reset(self, pose: np.ndarray) -> None:
        self.pose = np.asarray(pose, dtype=np.float64).copy()
        self.velocity = np.zeros(2)

    def clip_command(self, v: float, omega: float) -> tuple[float, float]:
        """Clip a command to the velocity limits (m/s, rad/s)."""
        c = self.config
        return min(max(v, c.v_min), c.v_max), min(max(omega, -c.omega_max), c.omega_max)

    def step(self, v_cmd: float, omega_cmd: float, h: float) -> None:
        """Smooth toward the (already clipped) command and integrate ``h`` seconds."""
        c = self.config
        v, w = float(self.velocity[0]), float(self.velocity[1])
        dv = c.acc_v * h
        dw = c.acc_omega * h
        v = min(max(v_cmd, v - dv), v + dv)
        w = min(max(omega_cmd, w - dw), w + dw)
        x, y, th = float(self.pose[0]), float(self.pose[1]), float(self.pose[2])
        if abs(w) < 1e-9:
            x += v * h * math.cos(th)
            y += v * h * math.sin(th)
        else:
            th2 = th + w * h
            x += v / w * (math.sin(th2) - math.sin(th))
            y -= v / w * (math.cos(th2) - math.cos(th))
            th = th2
        th = (th + math.pi) % (2.0 * math.pi) - math.pi
        self.pose = np.array([x, y, th])
        self.velocity = np.array([v, w])

    def contacts(self, space: pymunk.Space) -> tuple[bool, bool]:
        """(touches_static, touches_pedestrian) at the current pose, from pymunk's narrow phase."""
        self.body.position = (float(self.pose[0]), float(self.pose[1]))
        static = ped = False
        for info in space.shape_query(self.shape):
            ct = info.shape.collision_type
            static |= ct == COLLISION_STATIC
            ped |= ct == COLLISION_PEDESTRIAN
        return static, ped
