"""Gymnasium environment over the kitchen, in LeRobot's conventions: `agent_pos` (7 joints +
gripper), `pixels` (front, top, wrist), `environment_state` (object poses and skill progress),
absolute joint-position actions, and `info["is_success"]` from the skill's success check."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim import scene
from sim.kitchen import FPS, Kitchen
from sim.scene import SceneConfig
from sim.skills import get_skill

OBS_TYPES = ("pixels_agent_pos", "state")


class KitchenEnv(gym.Env):
    """One skill in the sandwich kitchen. `obs_type="state"` skips rendering (fast tests)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(self, skill: str = "place_bread", obs_type: str = "pixels_agent_pos",
                 image_size: int | tuple[int, int] = 96, render_mode: str | None = "rgb_array",
                 max_episode_steps: int | None = None, preconditions: tuple[str, ...] | None = None):
        self._set_skill(skill)
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        height, width = (image_size, image_size) if isinstance(image_size, int) else image_size
        self.obs_type = obs_type
        self.render_mode = render_mode
        self.kitchen = Kitchen(SceneConfig(image_height=height, image_width=width))
        self._preconditions = preconditions
        self._max_episode_steps = max_episode_steps or self.skill.max_steps
        self._steps = 0
        n_env = len(Kitchen.environment_state_names())
        obs = {
            "agent_pos": spaces.Box(-np.inf, np.inf, (8,), np.float32),
            "environment_state": spaces.Box(-np.inf, np.inf, (n_env,), np.float32),
        }
        if obs_type == "pixels_agent_pos":
            obs["pixels"] = spaces.Dict({c: spaces.Box(0, 255, (height, width, 3), np.uint8)
                                         for c in Kitchen.camera_names})
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(np.array([*scene.Q_MIN, 0.0], np.float32),
                                       np.array([*scene.Q_MAX, scene.GRIPPER_MAX], np.float32), dtype=np.float32)

    def _set_skill(self, skill: str) -> None:
        self.skill = get_skill(skill)
        # LeRobot's eval reads these to give language-conditioned policies their task.
        self.task = self.skill.name
        self.task_description = self.skill.description

    def _observation(self) -> dict[str, Any]:
        obs: dict[str, Any] = {
            "agent_pos": self.kitchen.joint_state(),
            "environment_state": self.kitchen.environment_state(),
        }
        if self.obs_type == "pixels_agent_pos":
            obs["pixels"] = self.kitchen.render_all()
        return obs

    def _info(self) -> dict[str, Any]:
        return {"is_success": bool(self.skill.success(self.kitchen)), "skill": self.skill.name,
                "progress": float(self.skill.progress(self.kitchen))}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New seeded scene; `options` may name another `skill` and its `preconditions` (by default
        the skill's required ones and, by the seed's coin, each of its optional ones)."""
        super().reset(seed=seed)
        options = options or {}
        if "skill" in options:
            self._set_skill(options["skill"])
            self._max_episode_steps = self.skill.max_steps
        pre = options.get("preconditions", self._preconditions)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        pre = self.skill.scene_preconditions(seed) if pre is None else tuple(pre)
        self.kitchen.reset(seed, self.skill.name, pre)
        self._steps = 0
        return self._observation(), self._info()

    def begin_skill(self, skill: str):
        """Carry on in the same scene with another skill (task episodes)."""
        self._set_skill(skill)
        self.kitchen.begin_skill(skill)
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action):
        self.kitchen.step(action)
        self._steps += 1
        info = self._info()
        terminated = info["is_success"]
        truncated = self._steps >= self._max_episode_steps
        return self._observation(), float(terminated), terminated, truncated, info

    def render(self):
        return self.kitchen.render("front")

    def close(self):
        self.kitchen.close()
