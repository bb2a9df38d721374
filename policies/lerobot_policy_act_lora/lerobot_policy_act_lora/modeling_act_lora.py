"""ACT-LoRA policy: LeRobot's ACTPolicy with one peft LoRA adapter per skill on a shared base.

Each sample goes through the adapter of its skill (its `task` string, or the skill chosen with
`set_skill`). peft cannot mix adapters inside one batch for nn.MultiheadAttention, so a mixed batch is
split into one sub-batch per skill; batches of one skill (what `pipeline.train` feeds) need no split.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from peft import LoraConfig
from peft.functional import get_peft_model_state_dict, inject_adapter_in_model, set_peft_model_state_dict
from peft.tuners.lora.layer import Linear as PeftLoraLinear
from peft.tuners.lora.layer import MultiheadAttention as PeftLoraMultiheadAttention
from peft.tuners.tuners_utils import BaseTunerLayer
from torch import Tensor, nn
from torch.func import functional_call

from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.utils.constants import OBS_STATE

from .configuration_act_lora import ActLoraConfig, skill_slug, validate_skill_name

TASK = "task"


class _InferenceWeightCache:
    """The active adapter's merged weights W + dW, reused while no tensor involved has changed.

    Inference (no autograd) then costs what a merged model costs, yet the base itself is never written.
    Keyed by adapter name and the tensors' in-place version counters, so any update invalidates it;
    holds one adapter per layer (the active one) to bound memory.
    """

    def __init__(self):
        self.key = None
        self.weights: tuple[Tensor, ...] = ()

    def get(self, key, compute):
        if key != self.key:
            self.weights, self.key = compute(), key
        return self.weights


def _versions(*tensors: Tensor) -> tuple:
    return tuple((id(t), t._version) for t in tensors)


class FunctionalLoraMultiheadAttention(PeftLoraMultiheadAttention):
    """peft's LoRA layer for nn.MultiheadAttention with a forward that never writes the base weights.

    Written by hand because peft 0.22's own forward merges the delta into the base weights before each
    call and subtracts it afterwards: (W + dW) - dW is not W bit for bit, so the shared base drifts with
    every forward pass of any skill (no bitwise zero forgetting), and the base weight is re-registered
    as a new frozen Parameter, so the optimiser's reference goes stale and the base attention stops
    training during joint pretraining. Here the adapted weights W + dW are handed to the unchanged
    module through `torch.func.functional_call`: the base is untouched and gradients reach both.
    Everything else (adapter bookkeeping, merge for deployment, saving) is peft's.
    """

    def forward(self, query: Tensor, *args: Any, **kwargs: Any):
        self._check_forward_args(query, *args, **kwargs)
        active = [a for a in self.active_adapters if a in self.lora_A]
        if self.disable_adapters or self.merged or not active:
            if self.disable_adapters and self.merged:
                self.unmerge()
            return self.base_layer(query, *args, **kwargs)
        mha = self.get_base_layer()
        out_proj = mha.out_proj  # peft lora.Linear around the original output projection

        def adapted() -> tuple[Tensor, Tensor]:
            w_in, w_out = mha.in_proj_weight, out_proj.get_base_layer().weight
            for a in active:
                w_in = w_in + self.get_delta_weight(a)
                w_out = w_out + out_proj.get_delta_weight(a)
            return w_in, w_out

        if torch.is_grad_enabled():
            w_in, w_out = adapted()
        else:
            tensors = [mha.in_proj_weight, out_proj.get_base_layer().weight]
            for a in active:
                tensors += [self.lora_A[a].weight, self.lora_B[a].weight,
                            out_proj.lora_A[a].weight, out_proj.lora_B[a].weight]
            cache = self.__dict__.setdefault("_inference_cache", _InferenceWeightCache())
            w_in, w_out = cache.get((tuple(active), _versions(*tensors)), adapted)
        return functional_call(
            mha, {"in_proj_weight": w_in, "out_proj.base_layer.weight": w_out}, (query, *args), kwargs
        )


class FunctionalLoraLinear(PeftLoraLinear):
    """peft's LoRA Linear; at inference it runs one matmul with the cached merged weight W + dW.

    Training keeps peft's forward (base(x) + B(A(x)) * scale). The base weight is never written.
    """

    def forward(self, x: Tensor, *args: Any, **kwargs: Any) -> Tensor:
        active = [a for a in self.active_adapters if a in self.lora_A]
        if torch.is_grad_enabled() or self.disable_adapters or self.merged or not active or args or kwargs:
            return super().forward(x, *args, **kwargs)
        base = self.get_base_layer()
        tensors = [base.weight] + [w for a in active for w in (self.lora_A[a].weight, self.lora_B[a].weight)]

        def adapted() -> tuple[Tensor]:
            w = base.weight
            for a in active:
                w = w + self.get_delta_weight(a)
            return (w,)

        cache = self.__dict__.setdefault("_inference_cache", _InferenceWeightCache())
        (w,) = cache.get((tuple(active), _versions(*tensors)), adapted)
        return nn.functional.linear(x, w, base.bias)


def make_lora_config(config: ActLoraConfig) -> LoraConfig:
    """peft LoraConfig for one skill adapter (dropout 0: attention LoRA is applied as a weight delta)."""
    lora = LoraConfig(
        r=config.lora_r,
        lora_alpha=config.lora_alpha,
        lora_dropout=0.0,
        target_modules=config.lora_target_modules(),
        bias="none",
    )
    lora._register_custom_module(
        {nn.MultiheadAttention: FunctionalLoraMultiheadAttention, nn.Linear: FunctionalLoraLinear}
    )
    return lora


def _is_lora_key(name: str) -> bool:
    return ".lora_" in name


def base_key(name: str) -> str:
    """State-dict key of the same tensor in stock ACT (peft inserts `.base_layer`)."""
    return name.replace(".base_layer", "")


def _check_backbone_weights(config: ActLoraConfig) -> None:
    """Fail early and clearly when pretrained backbone weights are asked for but cannot be had."""
    name = config.pretrained_backbone_weights
    if not name:
        return
    import torchvision

    try:
        weights = torchvision.models.get_weight(name)
    except (ValueError, KeyError, AttributeError):
        raise ValueError(
            f"Unknown `pretrained_backbone_weights` {name!r} (expected a torchvision name such as "
            "'ResNet18_Weights.IMAGENET1K_V1', or None to train the backbone from scratch)."
        ) from None
    cached = Path(torch.hub.get_dir()) / "checkpoints" / os.path.basename(weights.url)
    if cached.is_file():
        return
    hint = (
        f"Pretrained backbone weights {name!r} are not available: {cached} does not exist. Put the file "
        f"there (from {weights.url}) or pass --policy.pretrained_backbone_weights=null to train the "
        "backbone from scratch (the default)."
    )
    if os.environ.get("HF_HUB_OFFLINE") == "1":
        raise RuntimeError(hint + " (HF_HUB_OFFLINE=1: not downloading.)")
    try:
        weights.get_state_dict(progress=False)
    except Exception as err:  # any download failure: URLError, timeout, HTTP error
        raise RuntimeError(f"{hint} Download failed: {err}") from None


class _FeatureMapPassthrough(nn.Module):
    """Stands in for the ResNet when the batch already holds its layer4 feature maps (cached)."""

    def forward(self, x: Tensor) -> dict[str, Tensor]:
        return {"feature_map": x}


class ActLoraPolicy(ACTPolicy):
    """ACT whose transformer carries one LoRA adapter per skill (config.skills)."""

    config_class = ActLoraConfig
    name = "act_lora"

    def __init__(self, config: ActLoraConfig, dataset_meta=None, **kwargs):
        _check_backbone_weights(config)
        if not config.skills and dataset_meta is not None:
            config.skills = {skill_slug(t): t for t in dataset_meta.tasks.index}
        super().__init__(config, **kwargs)
        self._explicit_skill: str | None = None
        for skill in list(config.skills):
            self._inject(skill)
        self._active: str | None = None
        self.set_trainable(base=config.train_base, skills=list(config.skills))
        if config.skills:
            self._activate(next(iter(config.skills)))

    # ----- adapters -------------------------------------------------------------------------------
    @property
    def skill_names(self) -> list[str]:
        return list(self.config.skills)

    def _inject(self, skill: str) -> None:
        with warnings.catch_warnings():
            # peft warns that the model already has a peft_config when a second adapter is added: intended.
            warnings.simplefilter("ignore", UserWarning)
            inject_adapter_in_model(make_lora_config(self.config), self, adapter_name=skill)
        self._lora_layers = [m for m in self.modules() if isinstance(m, BaseTunerLayer)]
        self._active = None  # peft made the new adapter active on every layer

    def add_skill(self, skill: str, task: str, *, init_zero: bool = False) -> None:
        """Add a fresh adapter for a new skill (peft init: lora_B = 0, so it starts at the base output)."""
        validate_skill_name(skill)
        if skill in self.config.skills:
            raise ValueError(f"Skill {skill!r} already has an adapter on this policy.")
        if task in self.config.skills.values():
            raise ValueError(f"Task {task!r} already belongs to another skill on this policy.")
        trainable, previous = self._trainable, self._active
        self.config.skills[skill] = task
        self._inject(skill)
        if init_zero:
            for name, p in self.adapter_parameters(skill).items():
                nn.init.zeros_(p)
        self.set_trainable(**trainable)
        self._activate(previous or skill)

    def remove_skill(self, skill: str) -> None:
        """Drop a skill's adapter from the loaded policy (the base is untouched)."""
        self._require(skill)
        from peft.functional import delete_adapter

        del self.config.skills[skill]
        if self._explicit_skill == skill:
            self._explicit_skill = None
        delete_adapter(self, skill)
        self._active = None
        if self.config.skills:
            self._activate(next(iter(self.config.skills)))
        self.set_trainable(**self._trainable)

    def adapter_parameters(self, skill: str) -> dict[str, nn.Parameter]:
        """The parameters of one skill's adapter, by full name."""
        self._require(skill)
        tag_a, tag_b = f".lora_A.{skill}.", f".lora_B.{skill}."
        return {n: p for n, p in self.named_parameters() if tag_a in n or tag_b in n}

    def adapter_state_dict(self, skill: str) -> dict[str, Tensor]:
        """peft-format state dict of one adapter (keys without the adapter name), for saving."""
        self._require(skill)
        sd = get_peft_model_state_dict(self, adapter_name=skill)
        return {k: v.detach().clone().contiguous() for k, v in sd.items()}

    def load_adapter_state_dict(self, skill: str, state_dict: dict[str, Tensor]) -> None:
        """Load saved adapter weights into the (already added) adapter `skill`; refuses partial loads."""
        self._require(skill)
        expected = set(get_peft_model_state_dict(self, adapter_name=skill))
        got = set(state_dict)
        if expected != got:
            missing, extra = sorted(expected - got)[:3], sorted(got - expected)[:3]
            raise ValueError(
                f"Adapter weights for {skill!r} do not fit this policy: missing {missing}, unexpected {extra}."
            )
        result = set_peft_model_state_dict(self, state_dict, adapter_name=skill)
        bad = [k for k in result.unexpected_keys if _is_lora_key(k)]
        if bad:
            raise ValueError(f"Adapter weights for {skill!r} were not all loaded: {bad[:3]}.")

    def base_state_dict(self) -> dict[str, Tensor]:
        """Shared base weights (everything but adapters) under stock ACT key names."""
        return {base_key(k): v for k, v in self.state_dict().items() if not _is_lora_key(k)}

    def base_hash(self) -> str:
        """Content hash (sha256) of the shared base: names, dtypes, shapes and bytes of every tensor."""
        return hash_state_dict(self.base_state_dict())

    def _require(self, skill: str) -> None:
        if skill not in self.config.skills:
            raise KeyError(f"No adapter for skill {skill!r} on this policy; loaded skills: {self.skill_names}.")

    # ----- routing ----------------------------------------------------------------------------------
    def set_skill(self, skill: str | None) -> None:
        """Hot swap: route every following sample through `skill`'s adapter (None: route by task).

        Only flips peft's active adapter on each LoRA layer (no disk access, no weight copy) and clears
        the action queue, which was filled by the previous skill.
        """
        if skill is not None:
            self._require(skill)
        self._explicit_skill = skill
        if skill is not None:
            self._activate(skill)
        self.reset()

    def _activate(self, skill: str) -> None:
        if skill == self._active:
            return
        # Not peft's `set_adapter`: it also sets requires_grad=False on the other adapters, and a leaf
        # whose requires_grad is switched off between forward and backward loses its gradient, which
        # breaks a mixed-skill batch in pretraining. Setting the active adapter is all routing needs.
        for layer in self._lora_layers:
            layer._active_adapter = [skill]
        self._active = skill

    def set_trainable(self, *, base: bool, skills: list[str]) -> None:
        """Choose what trains: the shared base (pretraining) and/or the adapters of `skills`."""
        for s in skills:
            self._require(s)
        self._trainable = {"base": base, "skills": list(skills)}
        self._apply_requires_grad()

    def _apply_requires_grad(self) -> None:
        trainable = getattr(self, "_trainable", {"base": True, "skills": []})
        tags = [(f".lora_A.{s}.", f".lora_B.{s}.") for s in trainable["skills"]]
        for n, p in self.named_parameters():
            if _is_lora_key(n):
                p.requires_grad_(any(a in n or b in n for a, b in tags))
            else:
                p.requires_grad_(trainable["base"])

    def _skill_groups(self, batch: dict[str, Any], batch_size: int) -> list[tuple[str, Tensor | None]]:
        """[(skill, sample indices or None for the whole batch)] for this batch."""
        if self._explicit_skill is not None:
            return [(self._explicit_skill, None)]
        if not self.config.skills:
            raise RuntimeError("This ACT-LoRA policy has no skill adapters; add one with add_skill().")
        tasks = batch.get(TASK)
        if tasks is None:
            if len(self.config.skills) == 1:
                return [(self.skill_names[0], None)]
            raise ValueError(
                f"The batch has no 'task' and no skill is set (set_skill); skills: {self.skill_names}."
            )
        if isinstance(tasks, str):
            tasks = [tasks] * batch_size
        by_task = {t: s for s, t in self.config.skills.items()}
        unknown = sorted({t for t in tasks if t not in by_task})
        if unknown:
            raise ValueError(
                f"No skill adapter for task(s) {unknown}; known tasks: {sorted(by_task)}."
            )
        skills = [by_task[t] for t in tasks]
        if len(set(skills)) == 1:
            return [(skills[0], None)]
        groups: dict[str, list[int]] = {}
        for i, s in enumerate(skills):
            groups.setdefault(s, []).append(i)
        return [(s, torch.tensor(idx)) for s, idx in groups.items()]

    @staticmethod
    def _sub_batch(batch: dict[str, Any], idx: Tensor, batch_size: int) -> dict[str, Any]:
        out = {}
        for k, v in batch.items():
            if isinstance(v, Tensor) and v.ndim > 0 and v.shape[0] == batch_size:
                out[k] = v[idx.to(v.device)]
            elif isinstance(v, list) and len(v) == batch_size:
                out[k] = [v[i] for i in idx.tolist()]
            else:
                out[k] = v
        return out

    def _batch_size(self, batch: dict[str, Any]) -> int:
        key = next(iter(self.config.image_features), None) or "observation.environment_state"
        return batch[key].shape[0]

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor]) -> Tensor:
        n = self._batch_size(batch)
        groups = self._skill_groups(batch, n)
        if len(groups) == 1:
            self._activate(groups[0][0])
            return super().predict_action_chunk(batch)
        out = None
        for skill, idx in groups:
            self._activate(skill)
            chunk = super().predict_action_chunk(self._sub_batch(batch, idx, n))
            if out is None:
                out = chunk.new_empty((n, *chunk.shape[1:]))
            out[idx.to(chunk.device)] = chunk
        return out

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        n = self._batch_size(batch)
        if self.training and self.config.state_noise_std > 0 and OBS_STATE in batch:
            noise = self.config.state_noise_std * torch.randn_like(batch[OBS_STATE])
            batch = {**batch, OBS_STATE: batch[OBS_STATE] + noise}
        groups = self._skill_groups(batch, n)
        if len(groups) == 1:
            self._activate(groups[0][0])
            return super().forward(batch)
        loss, info = 0.0, {}
        for skill, idx in groups:
            self._activate(skill)
            g_loss, g_info = super().forward(self._sub_batch(batch, idx, n))
            w = len(idx) / n
            loss = loss + w * g_loss
            for k, v in g_info.items():
                info[k] = info.get(k, 0.0) + w * v
        return loss, info

    # ----- cached backbone features -------------------------------------------------------------
    @torch.no_grad()
    def backbone_features(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """ResNet layer4 feature maps of every camera of a (normalised) batch: what the cache stores."""
        return {k: self.model.backbone(batch[k])["feature_map"] for k in self.config.image_features}

    @contextmanager
    def cached_backbone(self):
        """Within this block, image keys of a batch hold backbone feature maps instead of images.

        Used when the backbone is frozen and images are not augmented: the features of each frame are
        computed once and reused every epoch (no ResNet forward or backward per step).
        """
        backbone = self.model.backbone
        self.model.backbone = _FeatureMapPassthrough()
        try:
            yield self
        finally:
            self.model.backbone = backbone


def hash_state_dict(state_dict: dict[str, Tensor]) -> str:
    """sha256 over sorted (name, dtype, shape, raw bytes) of each tensor: equal iff bitwise equal."""
    h = hashlib.sha256()
    for k in sorted(state_dict):
        t = state_dict[k].detach().cpu().contiguous()
        h.update(f"{k}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()

