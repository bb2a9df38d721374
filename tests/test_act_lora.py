"""ACT-LoRA policy plugin: LeRobot integration, LoRA placement, per-skill routing, base integrity."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from fixtures_policy import TINY_POLICY_FLAGS, TINY_POLICY_KWARGS, make_skill_dataset, robot_features
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import get_policy_class, make_policy, make_pre_post_processors
from lerobot.utils.feature_utils import dataset_to_policy_features
from lerobot.utils.import_utils import register_third_party_plugins
from peft.tuners.tuners_utils import BaseTunerLayer
from safetensors.torch import load_file

from lerobot_policy_act_lora import ActLoraConfig, ActLoraPolicy, make_act_lora_pre_post_processors
from pipeline.train import make_policy_config

TASKS = ["pick up the cup", "open the drawer"]
OFFLINE_ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}


@pytest.fixture(scope="module")
def two_task_dataset(tmp_path_factory) -> LeRobotDataset:
    root = make_skill_dataset(tmp_path_factory.mktemp("ds") / "two_tasks", TASKS, seed=3, n_episodes=2, n_frames=20)
    return LeRobotDataset("local/two_tasks", root=root, delta_timestamps={"action": [i / 20 for i in range(10)]})


def tiny_policy(meta, **overrides) -> ActLoraPolicy:
    config = make_policy_config(meta, "act_lora", {**TINY_POLICY_KWARGS, "dropout": 0.0, **overrides}, "cpu")
    torch.manual_seed(0)
    return ActLoraPolicy(config, dataset_meta=meta)


def batch_of(ds: LeRobotDataset, policy, n: int = 4) -> dict:
    pre, _ = make_act_lora_pre_post_processors(policy.config, ds.meta.stats)
    items = [ds[i * (len(ds) // n)] for i in range(n)]  # spans both episodes, so both tasks
    batch = torch.utils.data.default_collate(items)
    return pre(batch)


def test_lerobot_discovers_the_plugin():
    register_third_party_plugins()
    assert PreTrainedConfig.get_choice_class("act_lora") is ActLoraConfig
    assert get_policy_class("act_lora") is ActLoraPolicy
    cfg = ActLoraConfig(**TINY_POLICY_KWARGS)
    assert cfg.pretrained_backbone_weights is None  # offline default: backbone from scratch
    pre, post = make_pre_post_processors(cfg)
    assert pre is not None and post is not None


def test_stock_lerobot_train_then_reload_like_lerobot_eval(two_task_dataset, tmp_path):
    """`lerobot-train --policy.type=act_lora` with no extra flags, then LeRobot's own loading path."""
    out = tmp_path / "train"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")),
        "--dataset.repo_id=local/two_tasks", f"--dataset.root={two_task_dataset.root}",
        "--policy.type=act_lora", "--policy.push_to_hub=false", "--policy.device=cpu",
        *TINY_POLICY_FLAGS, "--steps=2", "--batch_size=4", "--save_freq=2", "--num_workers=0",
        "--wandb.enable=false", f"--output_dir={out}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=OFFLINE_ENV, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    saved = json.loads((ckpt / "config.json").read_text())
    assert saved["type"] == "act_lora"
    assert sorted(saved["skills"].values()) == sorted(TASKS)  # one adapter per dataset task

    register_third_party_plugins()
    cfg = PreTrainedConfig.from_pretrained(ckpt)
    cfg.pretrained_path = ckpt
    policy = make_policy(cfg, ds_meta=two_task_dataset.meta)
    assert isinstance(policy, ActLoraPolicy)
    on_disk = load_file(str(ckpt / "model.safetensors"))
    in_memory = policy.state_dict()
    assert set(on_disk) == set(in_memory)
    assert all(torch.equal(on_disk[k], in_memory[k]) for k in on_disk)
    lora_keys = [k for k in on_disk if ".lora_" in k]
    assert lora_keys and any(on_disk[k].abs().sum() > 0 for k in lora_keys if ".lora_B." in k)  # adapters trained
    pre, _ = make_pre_post_processors(cfg, pretrained_path=str(ckpt))
    chunk = policy.predict_action_chunk(pre(torch.utils.data.default_collate([two_task_dataset[0]])))
    assert chunk.shape == (1, cfg.chunk_size, 8)


def test_pretrained_backbone_unavailable_offline_is_a_clear_error(monkeypatch, tmp_path, two_task_dataset):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))  # empty weights cache
    with pytest.raises(RuntimeError, match=r"ResNet18_Weights.IMAGENET1K_V1.*not available.*from scratch"):
        tiny_policy(two_task_dataset.meta, pretrained_backbone_weights="ResNet18_Weights.IMAGENET1K_V1")
    with pytest.raises(ValueError, match="Unknown `pretrained_backbone_weights`"):
        tiny_policy(two_task_dataset.meta, pretrained_backbone_weights="NoSuchWeights.X")


def _targeted_names(policy: ActLoraPolicy) -> set[str]:
    pattern = re.compile(policy.config.lora_target_modules())
    plain = ACTPolicy(policy.config)  # same architecture without adapters
    return {n for n, _ in plain.named_modules() if pattern.fullmatch(n)}


def test_every_targeted_module_has_an_adapter_that_changes_the_output(two_task_dataset):
    policy = tiny_policy(two_task_dataset.meta)
    skill = policy.skill_names[0]
    policy.set_skill(skill)
    wrapped = {n for n, m in policy.named_modules()
               if isinstance(m, BaseTunerLayer) and not n.endswith(".out_proj")}
    targets = _targeted_names(policy)
    assert wrapped == targets  # peft skipped nothing, added nothing
    assert "model.decoder.layers.0.self_attn" not in targets  # zero input: never learns
    assert {"model.decoder.layers.1.self_attn", "model.vae_encoder.layers.0.self_attn"} <= targets

    batch = batch_of(two_task_dataset, policy)
    policy.train()  # the CVAE encoder only runs in training; dropout is 0, the latent noise is seeded

    def actions():
        torch.manual_seed(1)
        with torch.no_grad():
            return policy.model(dict(batch, **{"observation.images": [batch[k] for k in policy.config.image_features]}))[0]

    reference = actions()
    lora_b = {n: p for n, p in policy.named_parameters() if f".lora_B.{skill}." in n}
    # One B matrix per Linear target, two per attention target (q/k/v in_proj and out_proj): test each.
    assert len(lora_b) == sum(2 if n.endswith("attn") else 1 for n in targets)
    for name, p in lora_b.items():
        with torch.no_grad():
            p.normal_(0, 0.5)
        changed = not torch.equal(actions(), reference)
        with torch.no_grad():
            p.zero_()
        assert changed, f"adapter {name} does not change the output"
    assert torch.equal(actions(), reference)  # all B back to zero: exactly the base


def test_mixed_task_batch_routes_each_sample_and_trains_each_adapter(two_task_dataset):
    policy = tiny_policy(two_task_dataset.meta)
    assert sorted(policy.config.skills.values()) == sorted(TASKS)
    for name, p in policy.named_parameters():  # give both adapters distinct non-zero weights
        if ".lora_B." in name:
            with torch.no_grad():
                p.normal_(0, 0.3)
    batch = batch_of(two_task_dataset, policy)
    assert len(set(batch["task"])) == 2
    mixed = policy.predict_action_chunk(batch)
    for i, task in enumerate(batch["task"]):
        skill = next(s for s, t in policy.config.skills.items() if t == task)
        other = next(s for s in policy.skill_names if s != skill)
        one = {k: (v[i : i + 1] if torch.is_tensor(v) and v.ndim else v) for k, v in batch.items()}
        one["task"] = [task]
        policy.set_skill(skill)
        own = policy.predict_action_chunk(one)
        policy.set_skill(other)
        wrong = policy.predict_action_chunk(one)
        policy.set_skill(None)
        torch.testing.assert_close(mixed[i : i + 1], own, rtol=1e-5, atol=1e-6)
        assert not torch.allclose(own, wrong)

    policy.train()
    loss, _ = policy.forward(batch)
    loss.backward()
    for skill in policy.skill_names:
        grads = [p.grad for n, p in policy.named_parameters() if f".lora_B.{skill}." in n]
        assert all(g is not None and g.abs().sum() > 0 for g in grads), skill
    base_grads = [p.grad for n, p in policy.named_parameters() if ".lora_" not in n and p.requires_grad]
    assert base_grads and all(g is not None for g in base_grads)  # pretraining: the base trains too


def test_adapters_never_touch_the_base_and_the_base_attention_trains(two_task_dataset):
    policy = tiny_policy(two_task_dataset.meta)
    batch = batch_of(two_task_dataset, policy)
    for name, p in policy.named_parameters():
        if ".lora_B." in name:
            with torch.no_grad():
                p.normal_(0, 0.3)

    # Fine-tuning mode: only one adapter trains; many forward/backward/steps leave the base bit-identical.
    skill = policy.skill_names[0]
    policy.set_trainable(base=False, skills=[skill])
    before = policy.base_hash()
    opt = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-2)
    policy.train()
    for _ in range(3):
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.eval()
    policy.predict_action_chunk(batch)
    assert policy.base_hash() == before

    # Pretraining mode: the base attention weights are the optimiser's parameters and change.
    policy.set_trainable(base=True, skills=policy.skill_names)
    attn = policy.model.encoder.layers[0].self_attn.get_base_layer()
    w_param = attn.in_proj_weight
    w0 = w_param.detach().clone()
    opt = torch.optim.AdamW(policy.get_optim_params(), lr=1e-2)
    policy.train()
    loss, _ = policy.forward(batch)
    opt.zero_grad()
    loss.backward()
    opt.step()
    assert attn.in_proj_weight is w_param  # still the registered parameter (peft's own MHA LoRA swaps it)
    assert not torch.equal(attn.in_proj_weight, w0)


def test_kitchen_default_adapter_is_at_most_two_percent_of_the_base():
    """The documented CPU kitchen config: 3 cameras 96x96, 8-d state/action, object poses."""
    feats = dataset_to_policy_features(robot_features(image_size=96))
    inputs = {k: f for k, f in feats.items() if k != "action"}
    config = ActLoraConfig(input_features=inputs, output_features={"action": feats["action"]},
                           skills={"pour_pepper": "pour the pepper"})
    policy = ActLoraPolicy(config)
    adapter = sum(p.numel() for p in policy.adapter_parameters("pour_pepper").values())
    base = sum(t.numel() for t in policy.base_state_dict().values())
    assert adapter / base <= 0.02, (adapter, base)


def test_environment_state_is_standardised_except_where_pretraining_never_moved_it():
    """LeRobot's ACT leaves `observation.environment_state` (type ENV) in raw units, where a centimetre
    of object motion is an input change of 0.01. ACT-LoRA standardises it; a dimension whose
    pretraining std is below the floor (a parked tool, a skill's progress no pretraining skill made)
    passes raw rather than divided by ~0."""
    from lerobot.configs.types import FeatureType, PolicyFeature

    features = {"observation.state": PolicyFeature(FeatureType.STATE, (2,)),
                "observation.environment_state": PolicyFeature(FeatureType.ENV, (3,))}
    cfg = ActLoraConfig(**TINY_POLICY_KWARGS, input_features=features,
                        output_features={"action": PolicyFeature(FeatureType.ACTION, (2,))})
    stats = {"observation.state": {"mean": [0.0, 0.0], "std": [1.0, 1.0]},
             "observation.environment_state": {"mean": [0.40, 0.012, 0.25], "std": [0.01, 1e-6, 0.0]},
             "action": {"mean": [0.0, 0.0], "std": [1.0, 1.0]}}
    pre, _ = make_pre_post_processors(cfg, dataset_stats=stats)
    env = torch.tensor([[0.42, 0.012 + 1e-4, 0.75]])  # 2 cm off; jitter 100x its std; a new skill's 0.5
    out = pre({"observation.state": torch.zeros(1, 2), "observation.environment_state": env,
               "task": ["t"]})["observation.environment_state"]
    assert torch.allclose(out, torch.tensor([[2.0, 0.012 + 1e-4, 0.75]]), atol=1e-4)


def test_state_noise_blurs_the_joints_in_training_only(two_task_dataset):
    """`state_noise_std` adds Gaussian noise of that std to the normalised joints the network sees in
    training (against the copycat shortcut, see ActLoraConfig), never at inference, and leaves the
    caller's batch as it was."""
    policy = tiny_policy(two_task_dataset.meta, state_noise_std=0.5)
    batch = {**batch_of(two_task_dataset, policy, n=8), "task": [TASKS[0]] * 8}  # one adapter, one pass
    clean = batch["observation.state"].clone()
    seen: list[torch.Tensor] = []
    inner = policy.model.forward
    policy.model.forward = lambda b: (seen.append(b["observation.state"].clone()), inner(b))[1]

    policy.train()
    policy.forward(batch)
    noise = seen[-1] - clean
    assert 0.35 < noise.std().item() < 0.65 and noise.abs().min() > 0
    torch.testing.assert_close(batch["observation.state"], clean)
    policy.eval()
    policy.predict_action_chunk(batch)
    torch.testing.assert_close(seen[-1], clean)
    with pytest.raises(ValueError, match="state_noise_std"):
        tiny_policy(two_task_dataset.meta, state_noise_std=-0.1)
