"""The MuJoCo scene as Rerun 3D primitives: every visible geom drawn once in its body's frame, then one
rigid pose per moving body per frame (so a 300-frame episode is a few dozen pose columns, not
thousands of re-logged shapes).

Poses come from a live ``MjData`` (rollouts) or are re-created from recorded joint states and
object poses (dataset and MCAP episodes): set qpos, ``mj_kinematics``, read the body frames.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import mujoco
import numpy as np
import rerun as rr

from viz import rerun_compat as rc

SKIP_BODY_PREFIXES = ("pepper_",)  # particles parked under the table until released; no recorded pose
VISIBLE_GROUPS = 3  # MuJoCo's renderer shows geom groups 0-2 by default
T = mujoco.mjtGeom


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.asarray(q)[..., [1, 2, 3, 0]]


def _rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(quat_wxyz, float))
    return out


class SceneLogger:
    """Draws a MuJoCo model's bodies and moves them; one instance per model."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)
        m = model
        names = [m.body(b).name or f"body{b}" for b in range(m.nbody)]
        self.bodies = [b for b in range(1, m.nbody) if not names[b].startswith(SKIP_BODY_PREFIXES)]
        self.body_names = {b: names[b] for b in range(m.nbody)}
        self.moving = [b for b in self.bodies if m.body_weldid[b] != 0]  # welded to the world: never moves
        self._qadr = {m.joint(j).name: int(m.joint(j).qposadr[0]) for j in range(m.njnt)}
        self._tcp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        mujoco.mj_kinematics(m, self.data)

    def body_path(self, root: str, body: int) -> str:
        return f"{root}/bodies/{self.body_names[body]}"

    # -- geometry ------------------------------------------------------------------------------------------
    def log_static(self, rec: rr.RecordingStream, root: str) -> int:
        """Log every visible geom (in its body frame) and the poses of bodies that never move.
        Returns the number of geoms drawn."""
        m = self.model
        rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        groups: dict[tuple[int, int], list[int]] = defaultdict(list)
        keep = set(self.bodies) | {0}
        for g in range(m.ngeom):
            if m.geom_rgba[g, 3] <= 0 or m.geom_group[g] >= VISIBLE_GROUPS or int(m.geom_bodyid[g]) not in keep:
                continue
            groups[(int(m.geom_bodyid[g]), int(m.geom_type[g]))].append(g)
        for (body, gtype), geoms in groups.items():
            path = f"{root}/world" if body == 0 else self.body_path(root, body)
            archetype = self._primitives(gtype, geoms)
            if archetype is not None:
                rec.log(f"{path}/{T(gtype).name.removeprefix('mjGEOM_').lower()}", archetype, static=True)
        for b in self.bodies:
            if b not in self.moving:
                rec.log(self.body_path(root, b), rr.Transform3D(
                    translation=self.data.xpos[b], quaternion=wxyz_to_xyzw(self.data.xquat[b])), static=True)
        return sum(len(g) for g in groups.values())

    def _primitives(self, gtype: int, geoms: list[int]):
        m = self.model
        size, pos, quat = m.geom_size[geoms], m.geom_pos[geoms], m.geom_quat[geoms]
        colors = (np.clip(m.geom_rgba[geoms], 0, 1) * 255).astype(np.uint8)
        xyzw = wxyz_to_xyzw(quat)
        if gtype == T.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=size, centers=pos, quaternions=xyzw, colors=colors, fill_mode="solid")
        if gtype == T.mjGEOM_PLANE:  # finite extent of a plane, or 1 m where MuJoCo says infinite (0)
            half = np.stack([np.where(size[:, 0] > 0, size[:, 0], 1.0), np.where(size[:, 1] > 0, size[:, 1], 1.0),
                             np.full(len(geoms), 1e-3)], 1)
            return rr.Boxes3D(half_sizes=half, centers=pos, quaternions=xyzw, colors=colors, fill_mode="solid")
        if gtype in (T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID):
            half = np.repeat(size[:, :1], 3, 1) if gtype == T.mjGEOM_SPHERE else size
            return rr.Ellipsoids3D(half_sizes=half, centers=pos, quaternions=xyzw, colors=colors, fill_mode="solid")
        if gtype == T.mjGEOM_CYLINDER:  # MuJoCo: radius, half length; Rerun: centred, full length
            return rr.Cylinders3D(lengths=2 * size[:, 1], radii=size[:, 0], centers=pos, quaternions=xyzw,
                                  colors=colors, fill_mode="solid")
        if gtype == T.mjGEOM_CAPSULE:  # Rerun's capsule runs from its origin along +z: start at one cap
            starts = np.stack([p + _rotate(q, (0, 0, -h)) for p, q, h in zip(pos, quat, size[:, 1])])
            return rr.Capsules3D(lengths=2 * size[:, 1], radii=size[:, 0], translations=starts, quaternions=xyzw,
                                 colors=colors, fill_mode="solid")
        return None  # meshes and height fields: the kitchen has none

    # -- poses ---------------------------------------------------------------------------------------------
    def set_state(self, joints: dict[str, float], objects: dict[str, np.ndarray]) -> None:
        """Put the model in a recorded state: joint positions by name ("gripper" = total finger opening)
        and object poses (x y z qw qx qy qz) by object name; then forward kinematics."""
        q = self.data.qpos
        for name, value in joints.items():
            if name in self._qadr:
                q[self._qadr[name]] = value
            elif name == "gripper":
                for finger in ("finger_left", "finger_right"):
                    if finger in self._qadr:
                        q[self._qadr[finger]] = value / 2
        for name, pose in objects.items():
            adr = self._qadr.get(f"{name}_joint")
            if adr is not None:
                q[adr:adr + 7] = pose
        mujoco.mj_kinematics(self.model, self.data)

    def poses(self, data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(translations, xyzw quaternions) of the moving bodies, from `data` (default: own state)."""
        d = data or self.data
        return d.xpos[self.moving].copy(), wxyz_to_xyzw(d.xquat[self.moving])

    def send_poses(self, rec: rr.RecordingStream, root: str, indexes: list, translations: np.ndarray,
                   quats_xyzw: np.ndarray) -> None:
        """Poses over time: translations (T, bodies, 3), quaternions (T, bodies, 4)."""
        for i, b in enumerate(self.moving):
            rc.send_poses(rec, self.body_path(root, b), indexes, translations[:, i], quats_xyzw[:, i])

    def replay(self, joint_names: Sequence[str], joint_values: np.ndarray, env_names: Sequence[str] | None,
               env_values: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Poses of the moving bodies for each recorded frame (joint states + environment state)."""
        objects = _object_columns(env_names or [])
        trans, quats = [], []
        for t in range(len(joint_values)):
            obj = {o: env_values[t, cols] for o, cols in objects.items()} if env_values is not None else {}
            self.set_state(dict(zip(joint_names, joint_values[t])), obj)
            p, q = self.poses()
            trans.append(p)
            quats.append(q)
        return np.stack(trans), np.stack(quats)

    def tcp_path(self, arm_q: np.ndarray, arm_joints: Sequence[str]) -> np.ndarray:
        """Forward kinematics of a sequence of arm joint targets: the TCP positions (T, 3)."""
        if self._tcp < 0:
            raise ValueError("the model has no 'tcp' site")
        d = mujoco.MjData(self.model)
        d.qpos[:] = self.data.qpos
        out = np.empty((len(arm_q), 3))
        for t, q in enumerate(arm_q):
            for name, value in zip(arm_joints, q):
                d.qpos[self._qadr[name]] = value
            mujoco.mj_kinematics(self.model, d)
            out[t] = d.site_xpos[self._tcp]
        return out


def _object_columns(env_names: Sequence[str]) -> dict[str, list[int]]:
    """environment_state columns holding each object's pose: {object: [x, y, z, qw, qx, qy, qz] indices}."""
    index = {n: i for i, n in enumerate(env_names)}
    objects = {n.split(".")[0] for n in env_names if n.endswith(".qw")}
    parts = ("x", "y", "z", "qw", "qx", "qy", "qz")
    return {o: [index[f"{o}.{p}"] for p in parts] for o in sorted(objects) if all(f"{o}.{p}" in index for p in parts)}
