"""Cartesian teleoperation of the simulated arm: an end-effector velocity command (from a keyboard,
SpaceMouse or gamepad) is integrated into a TCP target, which IK turns into joint targets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sim import scene
from sim.ik import ArmIK
from sim.kitchen import Kitchen


@dataclass(frozen=True)
class Workspace:
    """Box the TCP target is kept inside (m, world frame)."""

    low: tuple[float, float, float] = (0.15, -0.45, 0.005)
    high: tuple[float, float, float] = (0.75, 0.45, 0.6)


class CartesianController:
    """Turns end-effector velocity commands into the kitchen's 8-d joint-position actions."""

    def __init__(self, kitchen: Kitchen, workspace: Workspace = Workspace()):
        self.kitchen = kitchen
        self.workspace = workspace
        self.ik = ArmIK()
        self.reset()

    def reset(self) -> None:
        """Start from where the arm is now."""
        self.ik.reset(self.kitchen.joint_state())
        self.position, quat = self.kitchen.ee_pose()
        self.rotation = Rotation.from_quat(quat, scalar_first=True).as_matrix()
        self.gripper = float(self.kitchen.joint_state()[7])

    def command(self, linear: np.ndarray, angular: np.ndarray, gripper: float | None = None) -> np.ndarray:
        """Integrate a TCP velocity (m/s, world frame) and angular velocity (rad/s, world frame) over
        one control step; `gripper` sets the opening (m) or keeps it when None."""
        dt = 1.0 / self.kitchen.fps
        linear, angular = np.asarray(linear, float), np.asarray(angular, float)
        if linear.shape != (3,) or angular.shape != (3,) or not (np.all(np.isfinite(linear)) and np.all(np.isfinite(angular))):
            raise ValueError(f"teleop command needs finite 3-vectors, got linear={linear} angular={angular}")
        self.position = np.clip(self.position + linear * dt, self.workspace.low, self.workspace.high)
        self.rotation = Rotation.from_rotvec(angular * dt).as_matrix() @ self.rotation
        if gripper is not None:
            self.gripper = float(np.clip(gripper, 0.0, scene.GRIPPER_MAX))
        q = self.ik.solve(self.position, self.rotation)
        return np.concatenate([q, [self.gripper]]).astype(np.float32)

    @property
    def ee_target(self) -> tuple[np.ndarray, np.ndarray]:
        return self.position.copy(), Rotation.from_matrix(self.rotation).as_quat(scalar_first=True)
