"""The MuJoCo sandwich kitchen: robot, objects, skills, scripted experts, success checks and the
Gymnasium environment `colada/Kitchen-v0`."""

import os

# Headless by default: without a display, render offscreen through EGL (Mesa works with no GPU).
# MuJoCo reads these when it is first imported, so this runs before anything imports mujoco.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import gymnasium as gym  # noqa: E402

ENV_ID = "colada/Kitchen-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="sim.env:KitchenEnv", disable_env_checker=True)
