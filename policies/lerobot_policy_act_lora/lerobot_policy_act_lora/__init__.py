"""ACT-LoRA LeRobot policy plugin: ACT with one LoRA adapter per skill on a shared base (COLADA)."""

from .configuration_act_lora import ActLoraConfig, skill_slug, validate_skill_name
from .modeling_act_lora import ActLoraPolicy, hash_state_dict
from .processor_act_lora import make_act_lora_pre_post_processors

__all__ = [
    "ActLoraConfig",
    "ActLoraPolicy",
    "hash_state_dict",
    "make_act_lora_pre_post_processors",
    "skill_slug",
    "validate_skill_name",
]
