"""Any LeRobot ``Robot`` + ``Teleoperator`` pair records into the same MCAP format as the simulation.

The loop follows ``lerobot-record``: each control step reads the robot's observation, asks the
teleoperator for an action and sends it; both are logged with the step's monotonic-clock time (the
action belongs to the observation it answered), so the converter's "latest message at or before the
frame time" rule pairs them as LeRobot does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from recorders.mcap_writer import EpisodeInfo, EpisodeWriter, ImageFormat
from recorders.session import EPISODE_FILE, EpisodeResult, check_skill
from recorders.sources import Control


def split_features(features: dict[str, Any]) -> tuple[list[str], list[str]]:
    """(scalar keys, camera keys) of a LeRobot feature dict (cameras have an (H, W, 3) shape)."""
    scalars = [k for k, v in features.items() if v is float or v is int]
    cameras = [k for k, v in features.items() if isinstance(v, tuple) and len(v) == 3]
    return scalars, cameras


def record_lerobot(
    robot: Any,
    teleop: Any,
    skill: str,
    n: int = 1,
    out_dir: str | Path | None = None,
    *,
    fps: int = 30,
    episode_time_s: float = 20.0,
    task: str | None = None,
    image_format: ImageFormat = "raw",
    operator: str = "",
    notes: str = "",
    controls: Callable[[], list[Control]] | None = None,
    success: Callable[[], bool | None] | None = None,
) -> list[EpisodeResult]:
    """Record ``n`` episodes from a connected ``robot`` driven by a connected ``teleop``.

    ``controls`` is polled each step for operator controls (stop, success, failure, discard,
    re-record, quit); ``success`` is asked for the outcome at the end (None: unknown).
    """
    from lerobot.utils.robot_utils import precise_sleep

    check_skill(skill)
    out = Path(out_dir) if out_dir is not None else Path("recordings") / skill
    out.mkdir(parents=True, exist_ok=True)
    state_keys, cam_keys = split_features(robot.observation_features)
    action_keys, _ = split_features(robot.action_features)
    period = 1.0 / fps
    results: list[EpisodeResult] = []
    while sum(r.path is not None for r in results) < n:
        found = [int(m.group(1)) for p in out.iterdir() if (m := EPISODE_FILE.match(p.name))]
        index = max(found) + 1 if found else 0
        info = EpisodeInfo(skill=skill, task=task or skill, fps=fps, joint_names=state_keys, camera_names=cam_keys,
                           action_names=action_keys, robot=getattr(robot, "name", type(robot).__name__),
                           device=f"lerobot:{getattr(teleop, 'name', type(teleop).__name__)}", seed=None,
                           operator=operator, notes=notes, clock="monotonic")
        path = out / f"episode_{index:06d}.mcap"
        writer = EpisodeWriter(path, info, image_format=image_format)
        t_wall, control = time.perf_counter(), None
        for _ in range(int(round(episode_time_s * fps))):
            step_start = time.perf_counter()
            pending = controls() if controls else []
            if pending:
                control = pending[0]
                break
            t = time.monotonic_ns()
            obs = robot.get_observation()
            action = teleop.get_action()
            sent = robot.send_action(action)
            writer.log_observation(t, np.array([obs[k] for k in state_keys], dtype=np.float32),
                                   {c: obs[c] for c in cam_keys})
            writer.log_action(t, np.array([sent[k] for k in action_keys], dtype=np.float32))
            precise_sleep(max(0.0, period - (time.perf_counter() - step_start)))
        outcome = {Control.SUCCESS: True, Control.FAILURE: False}.get(control, success() if success else None)
        if control in (Control.DISCARD, Control.RERECORD):
            writer.discard()
            result = EpisodeResult(None, index, -1, None, writer.steps, time.perf_counter() - t_wall, control)
        else:
            writer.close(success=outcome, notes=notes)
            result = EpisodeResult(path, index, -1, outcome, writer.steps, time.perf_counter() - t_wall, control)
        results.append(result)
        print(result.line(), flush=True)
        if control is Control.QUIT:
            break
    return results
