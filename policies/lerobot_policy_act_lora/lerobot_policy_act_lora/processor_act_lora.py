"""Pre/post-processing for ACT-LoRA: the same pipelines as ACT (normalise, batch, device; unnormalise).

The `task` string passes through untouched: the policy uses it to pick each sample's skill adapter.
"""

from __future__ import annotations

from typing import Any

import torch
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
    """LeRobot's default policy processors for `config` (what ACT uses)."""
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
