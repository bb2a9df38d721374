"""Synthetic MCAP episodes for format-level tests (bad input, recovery); sim round trips live in the tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from recorders.mcap_writer import EpisodeInfo, EpisodeWriter

JOINTS = [f"joint{i}" for i in range(1, 8)] + ["gripper"]
CAMERAS = ["front", "top", "wrist"]


def write_episode(path: Path, steps: int = 30, fps: int = 20, *, cameras=CAMERAS, sizes=None, seed: int = 0,
                  success: bool | None = True, times=None, image_format="raw", skill="place_bread") -> dict:
    """Write an episode of smooth random data; returns the arrays written, per step."""
    rng = np.random.default_rng(seed)
    info = EpisodeInfo(skill=skill, task="test task", fps=fps, joint_names=JOINTS, camera_names=list(cameras),
                       seed=seed)
    sizes = sizes or {c: (96, 96) for c in cameras}
    data = {"state": [], "action": [], "env": [], "images": {c: [] for c in cameras}}
    with EpisodeWriter(path, info, image_format=image_format, scene=("scene.xml", "application/xml", b"<mujoco/>")) as w:
        for k in range(steps):
            t = int(times[k]) if times is not None else int(round(k * 1e9 / fps))
            state = rng.normal(size=8).astype(np.float32)
            env = rng.normal(size=7).astype(np.float32)
            imgs = {}
            for c in cameras:
                h, wd = sizes[c]
                base = np.linspace(0, 255, h * wd * 3).reshape(h, wd, 3)
                imgs[c] = ((base + 9 * k + 50 * CAMERAS.index(c)) % 256).astype(np.uint8)
            action = rng.normal(size=8).astype(np.float32)
            w.log_observation(t, state, imgs, env, (np.zeros(3), np.array([1.0, 0, 0, 0])))
            w.log_action(t, action, (np.ones(3), np.array([1.0, 0, 0, 0])))
            data["state"].append(state), data["action"].append(action), data["env"].append(env)
            for c in cameras:
                data["images"][c].append(imgs[c])
        w.close(success=success)
    return {k: (np.stack(v) if isinstance(v, list) else {c: np.stack(x) for c, x in v.items()}) for k, v in data.items()}
