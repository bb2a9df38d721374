"""Differential inverse kinematics for the arm's TCP through mink, on a robot-only model so the
kitchen's free objects do not enter the problem."""

from __future__ import annotations

import math

import mink
import mujoco
import numpy as np

from sim import scene

# TCP orientation when the gripper points straight down with yaw 0 (columns: TCP x, y, z in world).
R_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def down(yaw: float = 0.0) -> np.ndarray:
    """TCP rotation pointing down, turned by `yaw` about the world z axis."""
    return rot_z(yaw) @ R_DOWN


class ArmIK:
    """Solves joint targets that put the TCP at a pose, warm-started from the previous solution."""

    def __init__(self, iterations: int = 3, dt: float = 0.05):
        self.model = mujoco.MjModel.from_xml_string(scene.robot_xml())
        self.configuration = mink.Configuration(self.model)
        self.task = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
        self.posture = mink.PostureTask(self.model, cost=1e-3)
        self.limits = [mink.ConfigurationLimit(self.model)]
        self.iterations = iterations
        self.dt = dt
        home = np.zeros(self.model.nq)
        home[:7] = scene.HOME_Q
        self.posture.set_target(home)

    def reset(self, q: np.ndarray) -> None:
        full = np.zeros(self.model.nq)
        full[:7] = q[:7]
        self.configuration.update(full)

    def solve(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Joint angles (7,) moving the TCP towards `position` / `rotation` (3x3, world frame)."""
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), np.asarray(position))
        self.task.set_target(target)
        for _ in range(self.iterations):
            velocity = mink.solve_ik(self.configuration, [self.task, self.posture], self.dt, solver="daqp",
                                     damping=1e-3, limits=self.limits)
            self.configuration.integrate_inplace(velocity, self.dt)
        return self.configuration.q[:7].copy()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The TCP pose of the current solution."""
        data = self.configuration.data
        site = self.model.site("tcp").id
        return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()
