"""One MCAP file per episode, in the layout Foxglove and Rerun understand.

Cameras go on ``/camera/<name>`` as ``foxglove.RawImage`` (or ``foxglove.CompressedImage``), the arm on
``/joint_states`` as ``foxglove.JointStates``; commanded actions, end-effector target/pose and object
poses on JSON channels with named schemas (``colada.*``). Episode facts are MCAP metadata
(``colada.episode`` at start, ``colada.outcome`` at stop) and the scene description is an attachment.

Crash safety: the writer flushes (closes the open chunk) whenever one second of episode time or of wall
time has passed since the last flush, so a SIGKILL loses at most about a second of data;
``pipeline.recover`` rewrites such a truncated file into a valid indexed one.
"""

from __future__ import annotations

import io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import foxglove
import numpy as np
from foxglove.channels import CompressedImageChannel, JointStatesChannel, RawImageChannel
from foxglove.messages import CompressedImage, JointState, JointStates, RawImage, Timestamp

FORMAT_VERSION = "1"
META_EPISODE = "colada.episode"
META_OUTCOME = "colada.outcome"
TOPIC_JOINT_STATES = "/joint_states"
TOPIC_ACTION = "/action"
TOPIC_EE_TARGET = "/ee_target"
TOPIC_EE_POSE = "/ee_pose"
TOPIC_ENV_STATE = "/environment_state"
SCHEMA_ACTION = "colada.JointPositionAction"
SCHEMA_EE_TARGET = "colada.EndEffectorTarget"
SCHEMA_EE_POSE = "colada.EndEffectorPose"
SCHEMA_ENV_STATE = "colada.EnvironmentState"

ImageFormat = Literal["raw", "png", "jpeg"]


def camera_topic(name: str) -> str:
    """Topic of camera ``name`` in colada recordings."""
    return f"/camera/{name}"


def _vector_schema(name: str, title: str, fields: dict[str, str]) -> foxglove.Schema:
    """A JSON schema with a stable name: each field is an array of numbers (or strings)."""
    props = {
        key: {"type": "array", "items": {"type": kind}, "description": desc}
        for key, (kind, desc) in ((k, v.split(":", 1)) for k, v in fields.items())
    }
    body = {"title": name, "description": title, "type": "object", "properties": props, "required": list(props)}
    return foxglove.Schema(name=name, encoding="jsonschema", data=json.dumps(body).encode())


_SCHEMAS = {
    TOPIC_ACTION: _vector_schema(
        SCHEMA_ACTION,
        "Commanded absolute joint position targets (rad) and gripper opening target (m)",
        {"names": "string:joint names", "position": "number:targets, one per name"},
    ),
    TOPIC_EE_TARGET: _vector_schema(
        SCHEMA_EE_TARGET,
        "Cartesian end-effector target of the demonstrator, world frame",
        {"position": "number:x y z (m)", "orientation_wxyz": "number:unit quaternion w x y z"},
    ),
    TOPIC_EE_POSE: _vector_schema(
        SCHEMA_EE_POSE,
        "Measured end-effector pose, world frame",
        {"position": "number:x y z (m)", "orientation_wxyz": "number:unit quaternion w x y z"},
    ),
    TOPIC_ENV_STATE: _vector_schema(
        SCHEMA_ENV_STATE, "Object poses flattened as the env's environment_state", {"values": "number:state vector"}
    ),
}


@dataclass
class EpisodeInfo:
    """Facts about one episode, stored as the ``colada.episode`` metadata record."""

    skill: str
    task: str
    fps: int
    joint_names: list[str]
    camera_names: list[str]
    action_names: list[str] | None = None  # names of the action entries [joint_names]
    robot: str = "colada_fr3_sim"
    device: str = "scripted"  # demonstrator: scripted, keyboard, spacemouse, gamepad, lerobot:<teleop>, ...
    seed: int | None = None
    operator: str = ""
    notes: str = ""
    clock: Literal["sim", "monotonic"] = "sim"  # sim time for simulated episodes, monotonic clock for real ones
    extra: dict[str, str] = field(default_factory=dict)

    def to_metadata(self) -> dict[str, str]:
        d = asdict(self)
        extra = d.pop("extra")
        out = {k: json.dumps(v) if isinstance(v, list) else ("" if v is None else str(v)) for k, v in d.items()}
        return {**out, **extra, "format_version": FORMAT_VERSION}


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


class EpisodeWriter:
    """Writes one episode to ``path``; call :meth:`close` (keep) or :meth:`discard` (delete) at the end."""

    def __init__(
        self,
        path: str | Path,
        info: EpisodeInfo,
        *,
        image_format: ImageFormat = "raw",
        scene: tuple[str, str, bytes] | None = None,
        flush_period_s: float = 1.0,
    ) -> None:
        self.path = Path(path)
        self.info = info
        self.image_format = image_format
        self.flush_period_ns = int(flush_period_s * 1e9)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # One context per episode so that channels of two open writers never cross (the SDK's default
        # context is global and would log every channel into every open file).
        self._ctx = foxglove.Context()
        self._writer = foxglove.open_mcap(self.path, allow_overwrite=False, context=self._ctx)
        self._writer.write_metadata(META_EPISODE, info.to_metadata())
        if scene is not None:
            name, media_type, data = scene
            self._writer.attach(log_time=0, create_time=0, name=name, media_type=media_type, data=data)
        image_cls = RawImageChannel if image_format == "raw" else CompressedImageChannel
        self._cams = {c: image_cls(camera_topic(c), context=self._ctx) for c in info.camera_names}
        self._joints = JointStatesChannel(TOPIC_JOINT_STATES, context=self._ctx)
        self._json = {
            t: foxglove.Channel(t, schema=s, message_encoding="json", context=self._ctx) for t, s in _SCHEMAS.items()
        }
        self._last_flush_t: int | None = None
        self._last_flush_wall = time.monotonic()
        self._last_t: int | None = None
        self.steps = 0
        self.write_seconds = 0.0  # wall time spent in log_* calls (the recording overhead)
        self._closed = False

    # -- logging -----------------------------------------------------------------------------------------
    def log_observation(
        self,
        t_ns: int,
        joint_positions: np.ndarray,
        images: dict[str, np.ndarray] | None = None,
        environment_state: np.ndarray | None = None,
        ee_pose: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Log what the robot observed at time ``t_ns`` (ns, sim or monotonic clock)."""
        start = time.perf_counter()
        joints = [
            JointState(name=n, position=float(p)) for n, p in zip(self.info.joint_names, joint_positions, strict=True)
        ]
        self._joints.log(JointStates(timestamp=_stamp(t_ns), joints=joints), log_time=t_ns)
        for cam, img in (images or {}).items():
            self._cams[cam].log(self._image_message(t_ns, cam, img), log_time=t_ns)
        if environment_state is not None:
            self._json[TOPIC_ENV_STATE].log({"values": np.asarray(environment_state).tolist()}, log_time=t_ns)
        if ee_pose is not None:
            self._json[TOPIC_EE_POSE].log(_pose_json(ee_pose), log_time=t_ns)
        self._tick(t_ns)
        self.write_seconds += time.perf_counter() - start

    def log_action(
        self, t_ns: int, action: np.ndarray, ee_target: tuple[np.ndarray, np.ndarray] | None = None
    ) -> None:
        """Log the action commanded at ``t_ns`` (it applies from this time on) and the Cartesian target."""
        start = time.perf_counter()
        msg = {"names": list(self.info.action_names or self.info.joint_names), "position": np.asarray(action, dtype=np.float64).tolist()}
        self._json[TOPIC_ACTION].log(msg, log_time=t_ns)
        if ee_target is not None:
            self._json[TOPIC_EE_TARGET].log(_pose_json(ee_target), log_time=t_ns)
        self.steps += 1
        self._tick(t_ns)
        self.write_seconds += time.perf_counter() - start

    def _image_message(self, t_ns: int, cam: str, img: np.ndarray) -> RawImage | CompressedImage:
        img = np.ascontiguousarray(img, dtype=np.uint8)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"camera {cam}: expected an (H, W, 3) uint8 image, got shape {img.shape}")
        h, w, _ = img.shape
        if self.image_format == "raw":
            return RawImage(
                timestamp=_stamp(t_ns), frame_id=cam, width=w, height=h, encoding="rgb8", step=3 * w, data=img.tobytes()
            )
        from PIL import Image  # Pillow comes with lerobot

        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format=self.image_format.upper(), **({"quality": 90} if self.image_format == "jpeg" else {}))
        return CompressedImage(timestamp=_stamp(t_ns), frame_id=cam, format=self.image_format, data=buf.getvalue())

    def _tick(self, t_ns: int) -> None:
        if self._last_t is not None and t_ns < self._last_t:
            raise ValueError(f"{self.path}: time went backwards ({t_ns} ns after {self._last_t} ns)")
        self._last_t = t_ns
        if self._last_flush_t is None:
            self._last_flush_t = t_ns
        now = time.monotonic()
        if t_ns - self._last_flush_t >= self.flush_period_ns or now - self._last_flush_wall >= self.flush_period_ns / 1e9:
            self._writer.flush()
            self._last_flush_t, self._last_flush_wall = t_ns, now

    # -- ending ------------------------------------------------------------------------------------------
    def close(self, success: bool | None, notes: str = "", **extra: str) -> Path:
        """Write the outcome (success, notes, step count) and the index; the file is then complete."""
        if self._closed:
            return self.path
        outcome = {"success": "" if success is None else str(bool(success)).lower(), "notes": notes,
                   "steps": str(self.steps), **{k: str(v) for k, v in extra.items()}}
        self._writer.write_metadata(META_OUTCOME, outcome)
        self._writer.close()
        self._closed = True
        return self.path

    def discard(self) -> None:
        """Stop writing and delete the file (an episode the operator threw away)."""
        if not self._closed:
            self._writer.close()
            self._closed = True
        self.path.unlink(missing_ok=True)

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close(success=None)
        else:  # keep what was recorded: it is valid MCAP and may be useful; outcome stays unknown
            self.close(success=None, notes=f"aborted: {exc_type.__name__}")


def _pose_json(pose: tuple[np.ndarray, np.ndarray]) -> dict:
    pos, quat = pose
    return {"position": np.asarray(pos, dtype=np.float64).tolist(), "orientation_wxyz": np.asarray(quat, dtype=np.float64).tolist()}
