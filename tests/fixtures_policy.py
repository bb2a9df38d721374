"""Tiny real LeRobot v3.0 datasets and tiny ACT-LoRA configs for the policy / skill-library tests.

Same features as the kitchen robot's datasets (8-d joint state and action, three cameras, object
poses; generator shared with the benchmark), only smaller: 32x32 images, two ~24-frame episodes of
smooth synthetic trajectories, one task string (= skill description) per dataset.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.bench_policy import CAMERAS, ENV_DIM, FPS, make_skill_dataset, robot_features  # noqa: F401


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
