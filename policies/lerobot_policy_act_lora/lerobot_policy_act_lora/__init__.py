"""ACT-LoRA LeRobot policy plugin: ACT with one LoRA adapter per skill on a shared base (COLADA)."""

from .configuration_act_lora import NORMALIZATION_WITH_ENV, ActLoraConfig, skill_slug, validate_skill_name
from .modeling_act_lora import ActLoraPolicy, hash_state_dict
from .processor_act_lora import floor_environment_stats, make_act_lora_pre_post_processors

__all__ = [
    "NORMALIZATION_WITH_ENV",
    "ActLoraConfig",
    "ActLoraPolicy",
    "floor_environment_stats",
    "hash_state_dict",
    "make_act_lora_pre_post_processors",
    "skill_slug",
    "validate_skill_name",
]
