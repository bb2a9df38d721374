"""Train stage: pretrain the shared ACT-LoRA base on several skills, then learn new skills one adapter each.

- `pretrain`: one shared base + one adapter per pretraining skill, trained together; each batch is drawn
  from one skill's dataset and goes through that skill's adapter. Writes the base and the adapters into
  the skill library.
- `finetune`: a new skill from its dataset. The base and every other adapter stay frozen; only the new
  adapter trains. With the backbone frozen and no image augmentation, the ResNet features of each
  frame are computed once and reused every step, so a step runs only the transformer.
- `policy_type="act"` is the baseline: stock LeRobot ACT, pretrained on the same data and then fully
  fine-tuned on the new skill (no library, it overwrites what it knew).

Datasets are LeRobot datasets at `datasets/<skill>/` (one task string = the skill's description each).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType
from lerobot.datasets.compute_stats import aggregate_stats
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.feature_utils import dataset_to_policy_features
from tqdm.auto import tqdm

from lerobot_policy_act_lora import (NORMALIZATION_WITH_ENV, ActLoraConfig, ActLoraPolicy, floor_environment_stats,
                                     validate_skill_name)
from pipeline.skill_library import SkillLibrary, SkillLibraryError
from pipeline.video_backend import video_backend

POLICY_TYPES = ("act_lora", "act")


class DatasetError(ValueError):
    """A skill dataset is missing, empty or does not fit the base; the message says which and why."""


# ----- datasets ------------------------------------------------------------------------------------
def _available(datasets_dir: Path) -> list[str]:
    if not datasets_dir.is_dir():
        return []
    return sorted(p.name for p in datasets_dir.iterdir() if (p / "meta" / "info.json").is_file())


def open_skill_dataset(root: Path, chunk_size: int | None = None) -> LeRobotDataset:
    """Open datasets/<skill>/ as a LeRobot dataset (actions as chunks when `chunk_size` is given).

    Raises DatasetError (listing the datasets next to it) when there is no dataset at `root`, and when it
    has no frames or more than one task.
    """
    root = Path(root)
    if not (root / "meta" / "info.json").is_file():
        raise DatasetError(
            f"No LeRobot dataset at {root}; datasets in {root.parent}: {_available(root.parent) or 'none'}."
        )
    meta = LeRobotDatasetMetadata(f"local/{root.name}", root=root)
    if meta.total_episodes == 0 or meta.total_frames == 0:
        raise DatasetError(f"Dataset {root} is empty (0 episodes): record demonstrations first.")
    if len(meta.tasks) != 1:
        raise DatasetError(f"Dataset {root} has {len(meta.tasks)} tasks; a skill dataset has exactly one.")
    delta = None
    if chunk_size:
        delta = {"action": [i / meta.fps for i in range(chunk_size)]}
    return LeRobotDataset(f"local/{root.name}", root=root, delta_timestamps=delta, video_backend=video_backend())


def frame_tensors(ds: LeRobotDataset, keys: list[str], chunk_size: int) -> dict[str, torch.Tensor]:
    """Every frame's non-image features and its action chunk, padded past the episode's end as LeRobot's
    `delta_timestamps` pad them, read from the parquet columns: no video is decoded. For policies that
    use no camera, this replaces the DataLoader (LeRobotDataset always decodes every camera)."""
    hf = ds.hf_dataset.with_format("numpy")
    episode = torch.from_numpy(np.asarray(hf["episode_index"]))
    n = len(episode)
    ends = torch.nonzero(torch.diff(episode, append=episode[-1:] + 1)).flatten()
    last = ends.repeat_interleave(torch.diff(ends, prepend=torch.tensor([-1])))
    index = torch.arange(n)[:, None] + torch.arange(chunk_size)[None]
    pad = index > last[:, None]
    index = torch.minimum(index, last[:, None])
    out = {k: torch.from_numpy(np.stack(hf[k])).float() for k in keys}
    out["action"] = torch.from_numpy(np.stack(hf["action"])).float()[index]
    out["action_is_pad"] = pad
    return out


def uses_cameras(config: ACTConfig) -> bool:
    return bool(config.image_features)


def dataset_task(ds: LeRobotDataset) -> str:
    return str(ds.meta.tasks.index[0])


def split_features(meta: LeRobotDatasetMetadata) -> tuple[dict, dict]:
    """(input_features, output_features) of a dataset, as LeRobot policies take them."""
    feats = dataset_to_policy_features(meta.features)
    out = {k: f for k, f in feats.items() if f.type is FeatureType.ACTION}
    return {k: f for k, f in feats.items() if k not in out}, out


def check_features(meta: LeRobotDatasetMetadata, config: ACTConfig, root: Path) -> None:
    """Refuse a dataset whose features differ from what the base policy was built for."""
    inputs, outputs = split_features(meta)
    want = {**config.input_features, **config.output_features}
    got = {**inputs, **outputs}
    problems = [f"{k}: missing" for k in want if k not in got]
    problems += [f"{k}: shape {tuple(got[k].shape)} != base {tuple(want[k].shape)}"
                 for k in want if k in got and tuple(got[k].shape) != tuple(want[k].shape)]
    # Extra features of a kind the base reads (another camera) do not fit; others (cameras for a
    # policy that reads no camera) are simply not used.
    used = {f.type for f in want.values()}
    problems += [f"{k}: not in the base" for k in got if k not in want and got[k].type in used]
    if problems:
        raise DatasetError(f"Dataset {root} does not match the base's features: {'; '.join(problems)}.")


def _loader(ds, batch_size: int, num_workers: int, seed: int) -> Iterator[dict]:
    """Endless shuffled batches of one dataset."""
    gen = torch.Generator().manual_seed(seed)
    while True:
        yield from torch.utils.data.DataLoader(
            ds, batch_size=batch_size, shuffle=True, num_workers=num_workers, generator=gen, drop_last=False
        )


# ----- training loop ------------------------------------------------------------------------------
@dataclass
class TrainResult:
    """What a training run did (also written into the skill's metadata)."""

    steps: int
    seconds: float
    step_seconds: float
    first_loss: float
    final_loss: float
    extra: dict[str, Any] = field(default_factory=dict)
    losses: list[float] = field(default_factory=list)
    """The loss of every step (the loss curve)."""


def _train_loop(policy, next_batch: Callable[[int], dict], steps: int, optimizer, desc: str,
                grad_clip: float = 10.0, cosine_decay: bool = False) -> TrainResult:
    """Plain supervised loop with a tqdm bar showing the loss (first step excluded from step timing);
    `cosine_decay` anneals the learning rate to 0 over the steps."""
    policy.train()
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, steps) if cosine_decay else None
    params = [p for g in optimizer.param_groups for p in g["params"]]
    losses: list[float] = []
    start = time.perf_counter()
    t1 = start
    bar = tqdm(range(steps), desc=desc, unit="step", dynamic_ncols=True)
    for step in bar:
        loss, _ = policy.forward(next_batch(step))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, grad_clip)
        optimizer.step()
        if schedule is not None:
            schedule.step()
        losses.append(loss.item())
        if step == 0:
            t1 = time.perf_counter()
        if step % 10 == 0 or step == steps - 1:
            bar.set_postfix(loss=f"{np.mean(losses[-10:]):.4f}")
    end = time.perf_counter()
    timed = max(steps - 1, 1)
    return TrainResult(
        steps=steps, seconds=end - start, step_seconds=(end - t1) / timed if steps > 1 else end - start,
        first_loss=losses[0], final_loss=float(np.mean(losses[-10:])), losses=losses,
    )


def _optimizer(policy) -> torch.optim.Optimizer:
    cfg = policy.config
    return torch.optim.AdamW(policy.get_optim_params(), lr=cfg.optimizer_lr, weight_decay=cfg.optimizer_weight_decay)


# ----- pretraining --------------------------------------------------------------------------------
ENV_STD_FROM = ("scenes", "frames")  # what the environment state is standardised by (PretrainConfig.env_std_from)


@dataclass
class PretrainConfig:
    """Pretraining of the shared base.

    Args:
        dataset_roots: One LeRobot dataset per pretraining skill (datasets/<skill>/; folder name = skill).
        library: Skill library to write the base and the adapters into (act_lora).
        policy_type: "act_lora" (ours) or "act" (stock ACT baseline, saved to `output_dir`).
        output_dir: Where the "act" baseline checkpoint goes.
        policy: Overrides of the policy config (ActLoraConfig / ACTConfig fields), e.g. {"dim_model": 256}.
        steps: Optimiser steps (each on one skill's batch, skills drawn in proportion to their frames).
        batch_size: Samples per step (16-32 on the CPU box).
        num_workers: DataLoader worker processes per skill (0 = decode in the main process).
        observation_keys: Observation features the policy reads (None: all the datasets have). E.g.
            ("observation.state", "observation.environment_state") makes a policy that reads no camera; it
            trains from in-memory tensors without decoding any video.
        env_std_floor: Environment-state dimensions whose std is below this stay in raw units, the others
            are standardised (see `ActLoraConfig.env_std_floor`); the stock ACT baseline gets the same
            inputs, so the two differ only in how they learn.
        env_std_from: What the environment state is standardised by: "scenes" (each dimension by how much
            it varies from one scene to the next, `scene_spread_stats`) or "frames" (LeRobot's std over all
            frames). Objects start within ~1.5 cm of their places while a carried one travels tens of cm,
            so over all frames the leaf's start varied by 0.1 units and the policy followed it by a quarter:
            `place_lettuce` from scratch (4000 steps, 40 rollouts) 26/40 by frames, 32/40 by scenes, the
            grasp's slope on the leaf's position 0.27 / 0.95 (README, "Pretraining and skills").
        cosine_decay: Anneal the learning rate to 0 over the steps (cosine) rather than keep ACT's constant
            rate.
        seed: Seed for init and sampling.
        device: "cpu" or "cuda".
    """

    dataset_roots: list[Path]
    library: Path = Path("skills")
    policy_type: str = "act_lora"
    output_dir: Path | None = None
    policy: dict[str, Any] = field(default_factory=dict)
    steps: int = 5000
    batch_size: int = 16
    num_workers: int = 0
    observation_keys: tuple[str, ...] | None = None
    env_std_floor: float = ActLoraConfig.env_std_floor
    env_std_from: str = "scenes"
    cosine_decay: bool = False
    seed: int = 0
    device: str = "cpu"

    def __post_init__(self):
        if self.env_std_from not in ENV_STD_FROM:
            raise ValueError(f"env_std_from must be one of {ENV_STD_FROM}, got {self.env_std_from!r}.")


def scene_spread_stats(stats: dict[str, dict[str, Any]], datasets: list[LeRobotDataset],
                       features: dict, floor: float) -> dict[str, dict[str, Any]]:
    """`stats` with the std of each environment-state dimension replaced by its spread over the scenes:
    the std over the first frames of the episodes, the smallest any dataset has above `floor` (the
    finest variation a skill must tell apart), never more than the std over all frames. Dimensions that
    no dataset varies from scene to scene keep their std (and `floor_environment_stats` then floors them).

    Written here because LeRobot's statistics are over all frames only: a carried object's travel then
    sets the scale, and the centimetre a scene moves it by becomes a tenth of a unit."""
    out = dict(stats)
    for key, feature in features.items():
        if feature.type is not FeatureType.ENV or key not in stats:
            continue
        spread = np.full(np.shape(stats[key]["std"]), np.inf)
        for ds in datasets:
            hf = ds.hf_dataset.with_format("numpy")
            _, first = np.unique(np.asarray(hf["episode_index"]), return_index=True)
            std = np.stack(hf[key])[first].std(0)
            spread = np.where(std > floor, np.minimum(spread, std), spread)
        out[key] = {**stats[key], "std": np.minimum(np.asarray(stats[key]["std"]), spread)}
    return out


def make_policy_config(meta: LeRobotDatasetMetadata, policy_type: str, overrides: dict, device: str,
                       observation_keys: tuple[str, ...] | None = None,
                       env_std_floor: float = ActLoraConfig.env_std_floor) -> ACTConfig:
    if policy_type not in POLICY_TYPES:
        raise ValueError(f"policy_type must be one of {POLICY_TYPES}, got {policy_type!r}.")
    inputs, outputs = split_features(meta)
    if observation_keys is not None:
        unknown = sorted(set(observation_keys) - set(inputs))
        if unknown:
            raise DatasetError(f"observation_keys {unknown} are not features of the dataset ({sorted(inputs)}).")
        inputs = {k: f for k, f in inputs.items() if k in observation_keys}
    cls = ActLoraConfig if policy_type == "act_lora" else ACTConfig
    if cls is ACTConfig:
        kwargs = {"pretrained_backbone_weights": None, "normalization_mapping": dict(NORMALIZATION_WITH_ENV), **overrides}
    else:
        kwargs = {"env_std_floor": env_std_floor, **overrides}
    return cls(input_features=inputs, output_features=outputs, device=device, **kwargs)


def pretrain(cfg: PretrainConfig) -> TrainResult:
    """Train the shared base and one adapter per skill together; register them in the library."""
    if not cfg.dataset_roots:
        raise DatasetError("pretrain needs at least one skill dataset.")
    torch.manual_seed(cfg.seed)
    roots = [Path(r) for r in cfg.dataset_roots]
    skills = [validate_skill_name(r.name) for r in roots]
    probe = open_skill_dataset(roots[0])
    config = make_policy_config(probe.meta, cfg.policy_type, cfg.policy, cfg.device, cfg.observation_keys,
                                cfg.env_std_floor)
    datasets = [open_skill_dataset(r, config.chunk_size) for r in roots]
    for ds, root in zip(datasets, roots):
        check_features(ds.meta, config, root)
    stats = aggregate_stats([ds.meta.stats for ds in datasets])
    if cfg.env_std_from == "scenes":
        stats = scene_spread_stats(stats, datasets, config.input_features, cfg.env_std_floor)
    if isinstance(config, ActLoraConfig):
        config.skills = {s: dataset_task(ds) for s, ds in zip(skills, datasets)}
        policy = ActLoraPolicy(config)
    else:  # ACT-LoRA's processor factory floors the stats itself; LeRobot's ACT one does not
        stats = floor_environment_stats(stats, config.input_features, cfg.env_std_floor)
        policy = ACTPolicy(config)
    policy.to(cfg.device)
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    weights = np.array([len(ds) for ds in datasets], dtype=float)
    rng = np.random.default_rng(cfg.seed)
    if uses_cameras(config):
        loaders = [_loader(ds, cfg.batch_size, cfg.num_workers, cfg.seed + i) for i, ds in enumerate(datasets)]

        def next_batch(_step: int) -> dict:
            return pre(next(loaders[rng.choice(len(loaders), p=weights / weights.sum())]))
    else:
        caches = [normalised_frames(pre, ds, list(config.input_features), config.chunk_size) for ds in datasets]
        gen = torch.Generator().manual_seed(cfg.seed)

        def next_batch(_step: int) -> dict:
            i = rng.choice(len(caches), p=weights / weights.sum())
            idx = torch.randint(len(datasets[i]), (cfg.batch_size,), generator=gen)
            return {**{k: v[idx].to(cfg.device) for k, v in caches[i].items()},
                    "task": [dataset_task(datasets[i])] * cfg.batch_size}

    result = _train_loop(policy, next_batch, cfg.steps, _optimizer(policy), f"pretrain {cfg.policy_type}",
                         cosine_decay=cfg.cosine_decay)
    info = {"skills": skills, "datasets": [str(r) for r in roots], "steps": cfg.steps,
            "batch_size": cfg.batch_size, "seconds": round(result.seconds, 1), "final_loss": result.final_loss}
    if isinstance(policy, ActLoraPolicy):
        lib = SkillLibrary(cfg.library)
        base_hash = lib.save_base(policy, pre, post, info={"pretraining": info})
        for skill, ds, root in zip(skills, datasets, roots):
            lib.register_skill(policy, skill, dataset=_dataset_info(ds, root),
                               training={"phase": "pretrain", **info})
        where = f"base {base_hash[:12]} + {len(skills)} adapters in {lib.root}"
    else:
        out = Path(cfg.output_dir or "outputs/act_baseline")
        policy.save_pretrained(out)
        pre.save_pretrained(out)
        post.save_pretrained(out)
        where = str(out)
    result.extra = {"where": where}
    print(f"pretrain {cfg.policy_type}: {len(skills)} skills, {cfg.steps} steps in {result.seconds:.1f} s "
          f"({1000 * result.step_seconds:.0f} ms/step), loss {result.first_loss:.3f} -> {result.final_loss:.3f}; "
          f"saved {where}")
    return result


def _dataset_info(ds: LeRobotDataset, root: Path) -> dict[str, Any]:
    return {"path": str(root), "episodes": ds.meta.total_episodes, "frames": ds.meta.total_frames,
            "fps": ds.meta.fps, "task": dataset_task(ds)}


# ----- learning a new skill -----------------------------------------------------------------------
@dataclass
class FinetuneConfig:
    """Learning one new skill.

    Args:
        skill: Skill name (folder name in datasets/ and in the library).
        dataset_root: Its dataset (default: `datasets_dir/<skill>`).
        extra_dataset_roots: More datasets of the same skill that train with it, frames drawn from all
            alike (DAgger's corrections, `pipeline.dagger`).
        datasets_dir: Folder of all skill datasets (used for the default and in error messages).
        library: Skill library holding the base (act_lora).
        policy_type: "act_lora", or "act" for the full fine-tuning baseline (`base_dir` -> `output_dir`).
        base_dir / output_dir: Baseline checkpoint in and out ("act" only).
        steps: Optimiser steps. On the kitchen's `apply_butter` from 5 demonstrations (a fresh adapter on
            base 36cb3d3204af, shipped until session 11, 40 rollouts each): 1500 steps 16/40, 4000 25/40,
            8000 23/40 (README, "Pretraining and skills"); 4000 take about 2 minutes on 2 CPU cores.
        batch_size: Samples per step.
        lr: Learning rate of the new adapter (LoRA trains well at ~10x the base's rate).
        cache_features: Compute the frozen ResNet's features once per frame (no image augmentation).
        seed: Seed for the adapter init and sampling.
        device: "cpu" or "cuda".
    """

    skill: str
    dataset_root: Path | None = None
    extra_dataset_roots: tuple[Path, ...] = ()
    datasets_dir: Path = Path("datasets")
    library: Path = Path("skills")
    policy_type: str = "act_lora"
    base_dir: Path | None = None
    output_dir: Path | None = None
    steps: int = 4000
    batch_size: int = 16
    lr: float = 1e-3
    cache_features: bool = True
    seed: int = 0
    device: str = "cpu"


@torch.no_grad()
def normalised_frames(pre, ds: LeRobotDataset, keys: list[str], chunk_size: int) -> dict[str, torch.Tensor]:
    """`frame_tensors` of `ds`, normalised by the policy's preprocessor once for all steps."""
    frames = frame_tensors(ds, keys, chunk_size)
    batch = pre({**frames, "task": [dataset_task(ds)] * len(frames["action"])})
    return {k: batch[k].cpu() for k in [*keys, "action", "action_is_pad"]}


@torch.no_grad()
def build_feature_cache(policy: ActLoraPolicy, pre, ds: LeRobotDataset, batch_size: int = 32) -> dict[str, torch.Tensor]:
    """Every frame of `ds`, normalised, with each camera replaced by its backbone feature map."""
    policy.eval()
    parts: dict[str, list[torch.Tensor]] = {}
    for batch in torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=False):
        batch = pre(batch)
        feats = policy.backbone_features(batch)
        keep = ("observation.state", "observation.environment_state", "action", "action_is_pad")
        for k, v in {**{k: batch[k] for k in keep if k in batch}, **feats}.items():
            parts.setdefault(k, []).append(v.cpu())
    return {k: torch.cat(v) for k, v in parts.items()}


def finetune(cfg: FinetuneConfig) -> TrainResult:
    """Learn `cfg.skill`: a new adapter on the frozen base, registered in the library when done."""
    validate_skill_name(cfg.skill)
    root = Path(cfg.dataset_root) if cfg.dataset_root else Path(cfg.datasets_dir) / cfg.skill
    if cfg.policy_type == "act":
        if cfg.extra_dataset_roots:
            raise ValueError("extra_dataset_roots is for act_lora adapters; the stock ACT baseline trains on one dataset.")
        return _finetune_act_baseline(cfg, root)
    if cfg.policy_type != "act_lora":
        raise ValueError(f"policy_type must be one of {POLICY_TYPES}, got {cfg.policy_type!r}.")
    ready = time.perf_counter()
    lib = SkillLibrary(cfg.library)
    roots = [root, *map(Path, cfg.extra_dataset_roots)]
    tasks = [dataset_task(open_skill_dataset(r)) for r in roots]  # checks before the (slower) base load
    task = tasks[0]
    others = [f"{r} ({t!r})" for r, t in zip(roots[1:], tasks[1:]) if t != task]
    if others:
        raise DatasetError(f"Datasets of one skill must share its task {task!r} ({root}); not so: {', '.join(others)}.")
    policy, pre, _post = lib.load_base(cfg.device)
    parts = []
    for r in roots:
        part = open_skill_dataset(r, policy.config.chunk_size)
        check_features(part.meta, policy.config, r)
        parts.append(part)
    ds = parts[0]
    torch.manual_seed(cfg.seed)
    policy.add_skill(cfg.skill, task)
    policy.set_trainable(base=False, skills=[cfg.skill])
    policy.set_skill(cfg.skill)
    trainable = [p for p in policy.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=cfg.lr, weight_decay=0.0)
    gen = torch.Generator().manual_seed(cfg.seed)

    cameras = uses_cameras(policy.config)
    if cfg.cache_features or not cameras:
        t0 = time.perf_counter()
        if cameras:
            caches = [build_feature_cache(policy, pre, part) for part in parts]
        else:
            caches = [normalised_frames(pre, part, list(policy.config.input_features), policy.config.chunk_size)
                      for part in parts]
        cache = {k: torch.cat([c[k] for c in caches]) for k in caches[0]}
        cache_s = time.perf_counter() - t0
        n = len(cache["action"])

        def next_batch(_step: int) -> dict:
            idx = torch.randint(n, (min(cfg.batch_size, n),), generator=gen)
            return {k: v[idx].to(cfg.device) for k, v in cache.items()}

        with policy.cached_backbone() if cameras else nullcontext():
            result = _train_loop(policy, next_batch, cfg.steps, optimizer, f"finetune {cfg.skill}")
    else:
        cache_s = 0.0
        loader = _loader(torch.utils.data.ConcatDataset(parts), cfg.batch_size, 0, cfg.seed)
        result = _train_loop(policy, lambda _s: pre(next(loader)), cfg.steps, optimizer, f"finetune {cfg.skill}")
    policy.eval()
    training = {"phase": "finetune", **config_record(cfg),
                "seconds": round(result.seconds, 2), "step_ms": round(1000 * result.step_seconds, 2),
                "feature_cache_s": round(cache_s, 2), "first_loss": result.first_loss,
                "final_loss": result.final_loss, "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
    dataset = _dataset_info(ds, root)
    if len(parts) > 1:
        dataset["extra"] = [_dataset_info(p, r) for p, r in zip(parts[1:], roots[1:])]
    info = lib.register_skill(policy, cfg.skill, dataset=dataset, training=training)
    total = time.perf_counter() - ready
    result.extra = {"ready_to_registered_s": total, "feature_cache_s": cache_s, "skill_info": info}
    episodes = sum(p.meta.total_episodes for p in parts)
    print(f"finetune {cfg.skill}: {episodes} episodes, {cfg.steps} steps in {result.seconds:.1f} s "
          f"({1000 * result.step_seconds:.1f} ms/step, features cached in {cache_s:.1f} s), loss "
          f"{result.first_loss:.3f} -> {result.final_loss:.3f}; registered {lib.skill_dir(cfg.skill)} "
          f"{total:.1f} s after the dataset was ready")
    return result


def config_record(cfg: Any) -> dict[str, Any]:
    """A config dataclass as skill.json and pretrain.json store it (paths as strings, sequences as lists)."""
    return {k: _record_value(v) for k, v in dataclasses.asdict(cfg).items()}


def _record_value(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_record_value(v) for v in value]
    return value


def _finetune_act_baseline(cfg: FinetuneConfig, root: Path) -> TrainResult:
    """Stock ACT baseline: every weight trains on the new skill (what the paper compares against)."""
    if cfg.base_dir is None or cfg.output_dir is None:
        raise ValueError("policy_type='act' needs base_dir (pretrained ACT) and output_dir.")
    policy = ACTPolicy.from_pretrained(cfg.base_dir)
    policy.config.device = cfg.device
    ds = open_skill_dataset(root)
    check_features(ds.meta, policy.config, root)
    ds = open_skill_dataset(root, policy.config.chunk_size)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(cfg.base_dir),
                                         preprocessor_overrides={"device_processor": {"device": cfg.device}})
    policy.to(cfg.device)
    for p in policy.parameters():
        p.requires_grad_(True)
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=policy.config.optimizer_lr,
                                  weight_decay=policy.config.optimizer_weight_decay)
    loader = _loader(ds, cfg.batch_size, 0, cfg.seed)
    result = _train_loop(policy, lambda _s: pre(next(loader)), cfg.steps, optimizer, f"finetune act {cfg.skill}")
    out = Path(cfg.output_dir)
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    print(f"finetune act {cfg.skill}: {cfg.steps} steps in {result.seconds:.1f} s, loss "
          f"{result.first_loss:.3f} -> {result.final_loss:.3f}; saved {out} (all weights changed)")
    return result


__all__ = ["DatasetError", "FinetuneConfig", "PretrainConfig", "SkillLibraryError", "TrainResult",
           "finetune", "open_skill_dataset", "pretrain"]
