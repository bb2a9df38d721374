"""LeRobot env plugin: `--env.type=colada --env.task=<skill>` runs the colada sandwich kitchen in
`lerobot-eval` (and anything else that builds envs from an `EnvConfig`).

LeRobot imports every installed distribution named `lerobot_env_*`, which registers this config.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

CAMERAS = ("front", "top", "wrist")


@EnvConfig.register_subclass("colada")
@dataclass
class ColadaKitchenEnvConfig(EnvConfig):
    """The kitchen with one skill as the task (`task` is a skill name, e.g. `apply_butter`)."""

    task: str | None = "place_bread"
    fps: int = 20
    episode_length: int | None = None
    """Steps before truncation; None uses the skill's own limit."""
    obs_type: str = "pixels_agent_pos"
    image_size: int = 96
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        from sim.kitchen import Kitchen

        n_env = len(Kitchen.environment_state_names())
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(8,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(8,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(n_env,)),
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
        if self.obs_type == "pixels_agent_pos":
            for cam in CAMERAS:
                self.features[f"pixels/{cam}"] = PolicyFeature(
                    type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3))
                self.features_map[f"pixels/{cam}"] = f"{OBS_IMAGES}.{cam}"

    @property
    def gym_kwargs(self) -> dict:
        return {"skill": self.task, "obs_type": self.obs_type, "image_size": self.image_size,
                "max_episode_steps": self.episode_length}

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        import sim  # registers colada/Kitchen-v0

        env_cls = gym.vector.AsyncVectorEnv if (use_async_envs and n_envs > 1) else gym.vector.SyncVectorEnv
        kwargs = self.gym_kwargs

        def make_one():
            return gym.make(sim.ENV_ID, disable_env_checker=True, **kwargs)

        from gymnasium.vector import AutoresetMode

        return {self.type: {0: env_cls([make_one] * n_envs, autoreset_mode=AutoresetMode.SAME_STEP)}}
