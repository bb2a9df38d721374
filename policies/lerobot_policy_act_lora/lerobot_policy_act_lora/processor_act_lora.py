"""Pre/post-processing for ACT-LoRA: the same pipelines as ACT (normalise, batch, device; unnormalise),
with the environment state standardised too (see `ActLoraConfig.normalization_mapping`).

The `task` string passes through untouched: the policy uses it to pick each sample's skill adapter.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from .configuration_act_lora import ActLoraConfig


def make_act_lora_pre_post_processors(
    config: ActLoraConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    **kwargs: Any,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """LeRobot's default policy processors for `config` (what ACT uses), on floored environment stats."""
    if dataset_stats is not None:
        dataset_stats = floor_environment_stats(dataset_stats, config.input_features, config.env_std_floor)
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)


def floor_environment_stats(stats: dict[str, dict[str, Any]], features: dict[str, PolicyFeature],
                            floor: float) -> dict[str, dict[str, Any]]:
    """`stats` with each dimension of the environment-state (`ENV`) features among `features` whose std is
    below `floor` set to mean 0, std 1, so that LeRobot's MEAN_STD normalisation leaves it in raw units.

    Written here because LeRobot's normaliser has only an epsilon (1e-8) against a zero std.
    """
    out = dict(stats)
    for key, feature in features.items():
        if feature.type is not FeatureType.ENV or key not in stats:
            continue
        mean, std = np.asarray(stats[key]["mean"]), np.asarray(stats[key]["std"])
        still = std < floor
        out[key] = {**stats[key], "mean": np.where(still, 0.0, mean), "std": np.where(still, 1.0, std)}
    return out
