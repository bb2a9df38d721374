"""Tiny real LeRobot v3.0 datasets and tiny ACT-LoRA configs for the policy / skill-library tests.

Same features as the kitchen robot's datasets (8-d joint state and action, three cameras,
object poses), only smaller: 32x32 images, a few ~30-frame episodes with smooth synthetic
trajectories, one task string (= skill description) per dataset.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

FPS = 20
CAMERAS = ("front", "top", "wrist")
ENV_DIM = 7
JOINTS = [f"joint_{i}" for i in range(1, 8)] + ["gripper"]


def robot_features(image_size: int = 32, env_dim: int = ENV_DIM) -> dict:
    """LeRobot feature spec of the kitchen robot (images stored as PNG, no video)."""
    feats = {
        "observation.state": {"dtype": "float32", "shape": (8,), "names": JOINTS},
        "action": {"dtype": "float32", "shape": (8,), "names": JOINTS},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (env_dim,),
            "names": [f"obj_{i}" for i in range(env_dim)],
        },
    }
    for cam in CAMERAS:
        feats[f"observation.images.{cam}"] = {
            "dtype": "image",
            "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channels"],
        }
    return feats


def make_skill_dataset(
    root: Path,
    task: str | list[str],
    *,
    seed: int,
    n_episodes: int = 2,
    n_frames: int = 30,
    image_size: int = 32,
    env_dim: int = ENV_DIM,
    repo_id: str | None = None,
) -> Path:
    """Write a real LeRobot dataset of `n_episodes` smooth joint-space trajectories for one skill.

    `task` may list one task per episode (cycled) for a multi-task dataset. Each skill (seed) moves the joints along its own sinusoid; images are colour fields that
    follow the arm, so observations and actions are related and a policy can learn something.
    """
    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(
        repo_id or f"local/{Path(root).name}",
        fps=FPS,
        features=robot_features(image_size, env_dim),
        root=root,
        robot_type="fr3",
        use_videos=False,
    )
    amp = rng.uniform(0.2, 0.6, size=8).astype(np.float32)
    freq = rng.uniform(0.5, 1.5, size=8).astype(np.float32)
    yy, xx = np.mgrid[0:image_size, 0:image_size].astype(np.float32) / image_size
    tasks = [task] if isinstance(task, str) else list(task)
    for ep in range(n_episodes):
        q0 = rng.normal(0.0, 0.1, size=8).astype(np.float32)
        obj = rng.uniform(-0.3, 0.3, size=env_dim).astype(np.float32)
        t = np.arange(n_frames + 1, dtype=np.float32) / FPS
        traj = q0 + amp * np.sin(2 * np.pi * freq * t[:, None] / 2)
        for i in range(n_frames):
            state, action = traj[i], traj[i + 1]
            frame = {
                "observation.state": state.astype(np.float32),
                "action": action.astype(np.float32),
                "observation.environment_state": obj,
                "task": tasks[ep % len(tasks)],
            }
            for c, cam in enumerate(CAMERAS):
                img = np.stack(
                    [np.sin(3 * xx + state[c]), np.cos(3 * yy + state[c + 1]), (xx + yy) / 2 + 0 * c],
                    axis=-1,
                )
                frame[f"observation.images.{cam}"] = ((img * 0.5 + 0.5).clip(0, 1) * 255).astype(np.uint8)
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return Path(root)


# Tiny model sizes: enough to exercise every module (2 encoder, 2 decoder, 2 VAE layers) in seconds.
TINY_POLICY_KWARGS = dict(
    dim_model=32,
    n_heads=2,
    dim_feedforward=64,
    n_encoder_layers=2,
    n_decoder_layers=2,
    n_vae_encoder_layers=2,
    latent_dim=8,
    chunk_size=10,
    n_action_steps=10,
    vision_backbone="resnet18",
)

# The same sizes as `lerobot-train` CLI flags.
TINY_POLICY_FLAGS = [f"--policy.{k}={v}" for k, v in TINY_POLICY_KWARGS.items()]


# Skills of the tiny test kitchen: two to pretrain on, two to learn afterwards.
PRETRAIN_SKILLS = {"pick_cup": "pick up the cup", "open_drawer": "open the drawer"}
NEW_SKILLS = {"pour_pepper": "pour the pepper", "apply_butter": "apply butter on the bread"}


@pytest.fixture(scope="session")
def skill_datasets(tmp_path_factory) -> Path:
    """datasets/<skill>/ for the four test skills (built once per test session)."""
    root = tmp_path_factory.mktemp("datasets")
    for seed, (skill, task) in enumerate({**PRETRAIN_SKILLS, **NEW_SKILLS}.items()):
        make_skill_dataset(root / skill, task, seed=seed, n_episodes=2, n_frames=24)
    return root
