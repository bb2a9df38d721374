"""ACT-LoRA configuration: LeRobot's ACT plus one LoRA adapter per skill (COLADA paper, Sec. ACT-LoRA).

Registered as policy type `act_lora`, so `lerobot-train --policy.type=act_lora` and `lerobot-eval`
pick it up once this distribution is installed (LeRobot imports every `lerobot_policy_*` package).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from lerobot.configs import PreTrainedConfig
from lerobot.configs.types import NormalizationMode
from lerobot.policies.act.configuration_act import ACTConfig

# Adapter names become keys of torch ModuleDicts and folder names in the skill library:
# lower-case letters, digits, "_" and "-", starting with a letter or digit (no ".", "/", "..").
SKILL_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")

# ACT's normalisation plus the environment state (ACT's mapping has no ENV entry: raw units).
NORMALIZATION_WITH_ENV: dict[str, NormalizationMode] = {
    "VISUAL": NormalizationMode.MEAN_STD, "STATE": NormalizationMode.MEAN_STD,
    "ENV": NormalizationMode.MEAN_STD, "ACTION": NormalizationMode.MEAN_STD,
}


def skill_slug(text: str) -> str:
    """Adapter name derived from a task description ("Open the drawer!" -> "open_the_drawer")."""
    slug = re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")[:64]
    if not slug:
        raise ValueError(f"Task description {text!r} gives an empty skill name.")
    return slug


@PreTrainedConfig.register_subclass("act_lora")
@dataclass
class ActLoraConfig(ACTConfig):
    """ACT with LoRA adapters on its transformer; defaults are the CPU kitchen configuration.

    Kitchen defaults (2-core CPU, 3 cameras at 96x96, 20 fps): transformer width 256 with 8 heads and
    feed-forward 1024 (the paper's LIBERO size), 4 encoder / 2 decoder layers, chunk 50 (2.5 s at 20 fps),
    ResNet-18 trained from scratch (`pretrained_backbone_weights=None`: nothing is downloaded).

    LoRA (through peft) sits on the transformer encoder and decoder attention (the whole
    nn.MultiheadAttention: q, k, v and output projection) and feed-forward layers (linear1, linear2),
    rank 8 (the paper, after TAIL). `model.decoder.layers.0.self_attn` is left out: its input is all
    zeros, so it can never learn anything. The CVAE encoder gets adapters too when `lora_vae_encoder`
    (see `lora_target_modules`).

    Args:
        lora_r: LoRA rank.
        lora_alpha: LoRA scaling numerator (scale = alpha / r).
        lora_vae_encoder: Also adapt the CVAE encoder's attention and feed-forward layers.
        skills: Adapter name -> task description (= skill description). Filled automatically from the
            dataset's tasks when empty and a dataset is given (`lerobot-train`), one adapter per task.
        train_base: True (pretraining): the shared base and every adapter train together, each sample
            through its own skill's adapter. False: only adapters train (see `ActLoraPolicy.set_trainable`).
        normalization_mapping: ACT's, plus `ENV` standardised. LeRobot's ACT leaves
            `observation.environment_state` in raw units: object positions that vary by a centimetre
            would reach the network as changes of 0.01 beside unit-variance joints.
        env_std_floor: Environment-state dimensions whose pretraining std is below this stay in raw units
            (mean 0, std 1) instead of being divided by a near-zero std: a dimension the pretraining data
            never moved (a parked tool's height, the butter coverage before any skill spreads butter)
            would otherwise turn physics jitter, or a new skill's first change of it, into inputs of
            thousands (see `processor_act_lora.floor_environment_stats`).
        state_noise_std: Std of Gaussian noise added to the normalised `observation.state` (the arm's
            joints) in training only. Scripted demonstrations move smoothly, so the joints mid-motion
            foretell where the arm is going and a policy can learn to continue its own motion instead of
            reading the object it should go to (the "copycat" shortcut of behaviour cloning); blurred
            joints make the object poses the informative input. 0 turns it off: on the kitchen's base,
            0.1 left place_lettuce where it was and stopped the sawing (README, "Pretraining and skills").
    """

    n_obs_steps: int = 1
    chunk_size: int = 50
    n_action_steps: int = 50

    vision_backbone: str = "resnet18"
    pretrained_backbone_weights: str | None = None
    dim_model: int = 256
    n_heads: int = 8
    dim_feedforward: int = 1024
    n_encoder_layers: int = 4
    n_decoder_layers: int = 2
    latent_dim: int = 32
    n_vae_encoder_layers: int = 4

    # Training from scratch on a few hundred demonstrations: ACT's 1e-5 is too slow.
    optimizer_lr: float = 1e-4
    optimizer_lr_backbone: float = 1e-4

    lora_r: int = 8
    lora_alpha: int = 16
    lora_vae_encoder: bool = True
    skills: dict[str, str] = field(default_factory=dict)
    train_base: bool = True
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=lambda: dict(NORMALIZATION_WITH_ENV))
    env_std_floor: float = 1e-3
    state_noise_std: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        if self.env_std_floor < 0:
            raise ValueError(f"`env_std_floor` must be >= 0, got {self.env_std_floor}.")
        if self.state_noise_std < 0:
            raise ValueError(f"`state_noise_std` must be >= 0, got {self.state_noise_std}.")
        if self.lora_r < 1:
            raise ValueError(f"`lora_r` must be >= 1, got {self.lora_r}.")
        for name in self.skills:
            validate_skill_name(name)
        tasks = list(self.skills.values())
        if len(set(tasks)) != len(tasks):
            raise ValueError(f"Two skills share one task description: {self.skills}.")

    def lora_target_modules(self) -> str:
        """peft `target_modules` regex (full match on module names of the policy).

        Why the CVAE encoder gets adapters: it only runs in training, where it encodes the demonstrated
        action chunk into the latent z that the decoder is conditioned on, and at inference z is 0 (the
        prior mean). For a new skill a frozen CVAE encoder would map the new actions to wherever the
        pretraining skills put them and its KL term would have no gradient, so the new adapter would learn
        to decode latents it never sees at inference. With adapters there, the KL term pulls the new skill's
        posterior to the prior, as in pretraining. It costs nothing at inference (the module is skipped).
        """
        attn_ff = r"(self_attn|linear1|linear2)"
        parts = [
            rf"model\.encoder\.layers\.\d+\.{attn_ff}",
            r"model\.decoder\.layers\.\d+\.(multihead_attn|linear1|linear2)",
            r"model\.decoder\.layers\.[1-9]\d*\.self_attn",  # layer 0's self-attention sees zeros only
        ]
        if self.lora_vae_encoder and self.use_vae:
            parts.append(rf"model\.vae_encoder\.layers\.\d+\.{attn_ff}")
        return "|".join(parts)


def validate_skill_name(name: str) -> str:
    """Return `name` if it is a safe adapter / folder name, else raise ValueError saying why."""
    if not isinstance(name, str) or not SKILL_NAME_RE.match(name):
        raise ValueError(
            f"Invalid skill name {name!r}: use 1-64 characters of a-z, 0-9, '_' or '-', starting with a "
            "letter or digit (no path characters such as '/', '.', '..')."
        )
    return name
