"""The MuJoCo scene as Rerun 3D primitives: every visible geom drawn once in its body's frame, then one
rigid pose per moving body per frame (so a 300-frame episode is a few dozen pose columns, not
thousands of re-logged shapes).

Poses come from a live ``MjData`` (rollouts) or are re-created from recorded joint states and
object poses (dataset and MCAP episodes): set qpos, ``mj_kinematics``, read the body frames.

What the sim changes at run time is drawn over time too: geoms hidden in the model as built (alpha 0:
the butter patches on the bread, the cheese cut, butter on the spatula) whenever the sim shows them,
and the loose particles (pepper flakes) once released. Live runs read both from the sim; recorded
episodes re-run the kitchen's own progress trackers on the recorded poses (`ProgressReplay`).
"""

from __future__ import annotations

import re
from collections import defaultdict
from collections.abc import Sequence

import mujoco
import numpy as np
import rerun as rr

from viz import rerun_compat as rc

PARTICLE_PREFIX = "pepper_"  # loose particles: drawn together as one entity, not body by body
VISIBLE_GROUPS = 3  # MuJoCo's renderer shows geom groups 0-2 by default
HELD_TOLERANCE = 0.02  # m: a tool whose frame is this close to the TCP is the one in hand (its frame is the TCP's)
T = mujoco.mjtGeom


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.asarray(q)[..., [1, 2, 3, 0]]


def _rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(quat_wxyz, float))
    return out


def _mat_to_quat(mats: np.ndarray) -> np.ndarray:
    """wxyz quaternions of (N, 9) rotation matrices."""
    out = np.empty((len(mats), 4))
    for i, m in enumerate(mats):
        mujoco.mju_mat2Quat(out[i], m)
    return out


def primitives(gtype: int, size: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray, rgba: np.ndarray):
    """Rerun archetype for N MuJoCo geoms of one type (sizes, positions, wxyz quaternions, rgba in 0-1);
    None for meshes and height fields (the kitchen has none). N may be 0 (an empty set of shapes)."""
    colors = (np.clip(rgba, 0, 1) * 255).astype(np.uint8)
    xyzw = wxyz_to_xyzw(quat_wxyz)
    n = len(size)
    if gtype == T.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=size, centers=pos, quaternions=xyzw, colors=colors, fill_mode="solid")
    if gtype == T.mjGEOM_PLANE:  # finite extent of a plane, or 1 m where MuJoCo says infinite (0)
        half = np.stack([np.where(size[:, 0] > 0, size[:, 0], 1.0), np.where(size[:, 1] > 0, size[:, 1], 1.0),
                         np.full(n, 1e-3)], 1)
        return rr.Boxes3D(half_sizes=half, centers=pos, quaternions=xyzw, colors=colors, fill_mode="solid")
    if gtype in (T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID):
        half = np.repeat(size[:, :1], 3, 1) if gtype == T.mjGEOM_SPHERE else size
        return rr.Ellipsoids3D(half_sizes=half, centers=pos, quaternions=xyzw, colors=colors, fill_mode="solid")
    if gtype == T.mjGEOM_CYLINDER:  # MuJoCo: radius, half length; Rerun: centred, full length
        return rr.Cylinders3D(lengths=2 * size[:, 1], radii=size[:, 0], centers=pos, quaternions=xyzw,
                              colors=colors, fill_mode="solid")
    if gtype == T.mjGEOM_CAPSULE:  # Rerun's capsule runs from its origin along +z: start at one cap
        starts = np.array([p + _rotate(q, (0, 0, -h)) for p, q, h in zip(pos, quat_wxyz, size[:, 1])]).reshape(n, 3)
        return rr.Capsules3D(lengths=2 * size[:, 1], radii=size[:, 0], translations=starts, quaternions=xyzw,
                             colors=colors, fill_mode="solid")
    return None


def joint_addresses(model: mujoco.MjModel) -> dict[str, int]:
    return {model.joint(j).name: int(model.joint(j).qposadr[0]) for j in range(model.njnt)}


def set_recorded_state(model: mujoco.MjModel, data: mujoco.MjData, qadr: dict[str, int], joints: dict[str, float],
                       objects: dict[str, np.ndarray]) -> None:
    """Put `model` in a recorded state: joint positions by name ("gripper" = total finger opening) and
    object poses (x y z qw qx qy qz) by object name; then forward kinematics."""
    q = data.qpos
    for name, value in joints.items():
        if name in qadr:
            q[qadr[name]] = value
        elif name == "gripper":
            for finger in ("finger_left", "finger_right"):
                if finger in qadr:
                    q[qadr[finger]] = value / 2
    for name, pose in objects.items():
        adr = qadr.get(f"{name}_joint")
        if adr is not None:
            q[adr:adr + 7] = pose
    mujoco.mj_kinematics(model, data)


class SceneLogger:
    """Draws a MuJoCo model's bodies and moves them; one instance per model and recording root."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)
        m = model
        names = [m.body(b).name or f"body{b}" for b in range(m.nbody)]
        self.bodies = [b for b in range(1, m.nbody) if not names[b].startswith(PARTICLE_PREFIX)]
        self.particles = [b for b in range(1, m.nbody) if names[b].startswith(PARTICLE_PREFIX)]
        self.body_names = {b: names[b] for b in range(m.nbody)}
        self.moving = [b for b in self.bodies if m.body_weldid[b] != 0]  # welded to the world: never moves
        self._qadr = joint_addresses(m)
        self._tcp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self._keep = set(self.bodies) | {0}  # bodies drawn body by body (0: the world)
        particles = set(self.particles)
        self._particle_geoms = np.array([g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in particles
                                         and m.geom_group[g] < VISIBLE_GROUPS], dtype=int)
        self.reveals = self._reveal_groups()
        self._shown: dict[str, tuple] = {}  # last look logged per revealed group
        self._source: tuple[mujoco.MjModel | None, dict[str, np.ndarray | None]] = (None, {})  # another model's ids
        self._particles_shown = 0
        mujoco.mj_kinematics(m, self.data)

    def body_path(self, root: str, body: int) -> str:
        return f"{root}/bodies/{self.body_names[body]}"

    def _drawn(self, g: int) -> bool:
        m = self.model
        return m.geom_group[g] < VISIBLE_GROUPS and int(m.geom_bodyid[g]) in self._keep

    def _reveal_groups(self) -> dict[str, tuple[int, np.ndarray]]:
        """Geoms hidden in the model as built, by "bodies/<body>/<name stem>": the sim reveals them at run time."""
        m, keep = self.model, self._keep
        groups: dict[tuple[str, int], list[int]] = defaultdict(list)
        for g in range(m.ngeom):
            body = int(m.geom_bodyid[g])
            if m.geom_rgba[g, 3] > 0 or m.geom_group[g] >= VISIBLE_GROUPS or body not in keep:
                continue
            stem = re.sub(r"(_\d+)+$", "", m.geom(g).name) or f"hidden_{T(int(m.geom_type[g])).name.lower()}"
            where = "world" if body == 0 else f"bodies/{self.body_names[body]}"
            groups[(f"{where}/{stem}", int(m.geom_type[g]))].append(g)
        return {key: (gtype, np.array(geoms)) for (key, gtype), geoms in groups.items()}

    # -- geometry ------------------------------------------------------------------------------------------
    def log_static(self, rec: rr.RecordingStream, root: str) -> int:
        """Log every visible geom (in its body frame) and the poses of bodies that never move.
        Returns the number of geoms drawn."""
        m = self.model
        rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        groups: dict[tuple[int, int], list[int]] = defaultdict(list)
        for g in range(m.ngeom):
            if m.geom_rgba[g, 3] > 0 and self._drawn(g):
                groups[(int(m.geom_bodyid[g]), int(m.geom_type[g]))].append(g)
        for (body, gtype), geoms in groups.items():
            path = f"{root}/world" if body == 0 else self.body_path(root, body)
            archetype = primitives(gtype, m.geom_size[geoms], m.geom_pos[geoms], m.geom_quat[geoms], m.geom_rgba[geoms])
            if archetype is not None:
                rec.log(f"{path}/{T(gtype).name.removeprefix('mjGEOM_').lower()}", archetype, static=True)
        for b in self.bodies:
            if b not in self.moving:
                rec.log(self.body_path(root, b), rr.Transform3D(
                    translation=self.data.xpos[b], quaternion=wxyz_to_xyzw(self.data.xquat[b])), static=True)
        return sum(len(g) for g in groups.values())

    def log_dynamic(self, rec: rr.RecordingStream, root: str, data: mujoco.MjData | None = None,
                    source: mujoco.MjModel | None = None) -> None:
        """At the current time, log what the sim changed: each revealed group whose look (shown geoms,
        their sizes and positions) differs from the last one logged, read from `source` (the model
        the sim changes, matched by geom name; default: this model), and the released particles at
        their poses in `data` (a live run; a particle is released once the sim gives it weight)."""
        src = source or self.model
        for key, (gtype, own) in self.reveals.items():
            ids = own if src is self.model else self._ids_in(src, key, own)
            if ids is None:
                continue
            shown = src.geom_rgba[ids, 3] > 0
            look = (shown.tobytes(), src.geom_size[ids][shown].tobytes(), src.geom_pos[ids][shown].tobytes())
            if self._shown.get(key, (np.zeros(len(ids), bool).tobytes(), b"", b"")) == look:
                continue
            self._shown[key] = look
            sel = ids[shown]
            rec.log(f"{root}/{key}", primitives(gtype, src.geom_size[sel], src.geom_pos[sel], src.geom_quat[sel],
                                                src.geom_rgba[sel]))
        if data is not None and len(self._particle_geoms):
            m = self.model
            geoms = self._particle_geoms[m.body_gravcomp[m.geom_bodyid[self._particle_geoms]] == 0]
            if len(geoms) or self._particles_shown:
                self._particles_shown = len(geoms)
                rec.log(f"{root}/{PARTICLE_PREFIX.rstrip('_')}", primitives(
                    T.mjGEOM_BOX, m.geom_size[geoms], data.geom_xpos[geoms], _mat_to_quat(data.geom_xmat[geoms]),
                    m.geom_rgba[geoms]))

    def _ids_in(self, src: mujoco.MjModel, key: str, own: np.ndarray) -> np.ndarray | None:
        """The geoms of group `key` in another model (same names), or None when it lacks one."""
        if self._source[0] is not src:
            self._source = (src, {})
        cache = self._source[1]
        if key not in cache:
            ids = [mujoco.mj_name2id(src, mujoco.mjtObj.mjOBJ_GEOM, self.model.geom(g).name) for g in own]
            cache[key] = np.array(ids) if all(i >= 0 for i in ids) else None
        return cache[key]

    # -- poses ---------------------------------------------------------------------------------------------
    def set_state(self, joints: dict[str, float], objects: dict[str, np.ndarray]) -> None:
        """Put the model in a recorded state (see `set_recorded_state`)."""
        set_recorded_state(self.model, self.data, self._qadr, joints, objects)

    def poses(self, data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(translations, xyzw quaternions) of the moving bodies, from `data` (default: own state)."""
        d = data or self.data
        return d.xpos[self.moving].copy(), wxyz_to_xyzw(d.xquat[self.moving])

    def send_poses(self, rec: rr.RecordingStream, root: str, indexes: list, translations: np.ndarray,
                   quats_xyzw: np.ndarray) -> None:
        """Poses over time: translations (T, bodies, 3), quaternions (T, bodies, 4)."""
        for i, b in enumerate(self.moving):
            rc.send_poses(rec, self.body_path(root, b), indexes, translations[:, i], quats_xyzw[:, i])

    def replay(self, rec: rr.RecordingStream, root: str, frames: np.ndarray, fps: float, offset_s: float,
               joint_names: Sequence[str], joint_values: np.ndarray, env_names: Sequence[str] | None,
               env_values: np.ndarray | None, progress: ProgressReplay | None = None) -> None:
        """Log a recorded episode's body poses (joint states + object poses per frame) and, with
        `progress`, what the kitchen's trackers reveal frame by frame."""
        objects = _object_columns(env_names or [])
        trans, quats = [], []
        for t, frame in enumerate(frames):
            joints = dict(zip(joint_names, joint_values[t]))
            obj = {o: env_values[t, cols] for o, cols in objects.items()} if env_values is not None else {}
            self.set_state(joints, obj)
            p, q = self.poses()
            trans.append(p)
            quats.append(q)
            if progress is not None:
                progress.step(joints, obj)
                rc.set_frame(rec, int(frame), fps, offset_s)
                self.log_dynamic(rec, root, source=progress.model)
        self.send_poses(rec, root, rc.frame_indexes(frames, fps, offset_s), np.stack(trans), np.stack(quats))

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


class ProgressReplay:
    """The kitchen's own progress trackers re-run on a recorded episode, so its 3D scene shows the butter
    patches and the cheese cut as the sim showed them. The trackers read only poses (tool, bread,
    butter dish, cheese block) and their change between frames, all recorded; the tool in hand is the
    one whose frame sits at the TCP. Not replayable: pepper flakes (simulated particles whose poses
    are not recorded) and patches or cuts made before the recording started (a task's later steps)."""

    def __init__(self):
        from sim.kitchen import Kitchen
        from sim.scene import TOOLS

        self.kitchen = Kitchen()
        self._tools = [t for t in TOOLS if t in self.kitchen.object_names]
        self.model = self.kitchen.model
        self._qadr = joint_addresses(self.model)

    def step(self, joints: dict[str, float], objects: dict[str, np.ndarray]) -> None:
        k = self.kitchen
        set_recorded_state(k.model, k.data, self._qadr, joints, objects)
        tcp = k.ee_pose()[0]
        held = [t for t in self._tools if t in objects and np.linalg.norm(k.object_pose(t)[0] - tcp) < HELD_TOLERANCE]
        k.tool = held[0] if held else None
        # The same per-step update Kitchen.step runs after physics (sim exposes no public name for it).
        k._track_progress()

    @property
    def butter_cells(self) -> int:
        return int(self.kitchen.progress.butter.sum())

    @property
    def cut_depth(self) -> float:
        return float(self.kitchen.progress.cut_depth)


def _object_columns(env_names: Sequence[str]) -> dict[str, list[int]]:
    """environment_state columns holding each object's pose: {object: [x, y, z, qw, qx, qy, qz] indices}."""
    index = {n: i for i, n in enumerate(env_names)}
    objects = {n.split(".")[0] for n in env_names if n.endswith(".qw")}
    parts = ("x", "y", "z", "qw", "qx", "qy", "qz")
    return {o: [index[f"{o}.{p}"] for p in parts] for o in sorted(objects) if all(f"{o}.{p}" in index for p in parts)}
