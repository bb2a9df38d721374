"""`make pretrain`: the kitchen's pretraining skills end to end. Scripted experts demonstrate each skill
through the recorders (one MCAP per episode), the converter builds `datasets/<skill>/`, and the shared
ACT-LoRA base trains with one adapter per skill; then each skill's adapter is learned again alone on the
frozen base, as a new skill is. Recordings and datasets that exist are not redone."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.convert import ConvertConfig, convert
from pipeline.train import FinetuneConfig, PretrainConfig, TrainResult, config_record, finetune, pretrain
from recorders.session import record
from sim.skills import SKILLS

# The two skills the demo and the quality benchmark teach later are left out of pretraining.
NEW_SKILLS = ("apply_butter", "pour_pepper")
PRETRAIN_SKILLS = tuple(s for s in SKILLS if s not in NEW_SKILLS)

# The CPU configuration: the policy reads the arm's joints and the kitchen's object state, no camera.
# An image backbone (ResNet-18, 45 MB) alone exceeds the 20 MB a shipped base may take, and training
# ACT on three 96x96 cameras to useful success takes hours on 2 cores (see README, "ACT-LoRA").
# No CVAE: on scripted demonstrations its posterior collapsed (KL 0.000 after 10000 steps, so z carried
# nothing), while its encoder took 60% of each step (187 -> 79 ms); no dropout: the base underfits (2 cm
# TCP error at the grasp on its own training frames), it does not overfit.
STATE_POLICY: dict[str, Any] = {
    "dim_model": 256, "dim_feedforward": 512, "n_encoder_layers": 3, "n_decoder_layers": 1,
    "use_vae": False, "dropout": 0.0, "chunk_size": 20, "n_action_steps": 10,
}
STATE_KEYS = ("observation.state", "observation.environment_state")
# The GPU configuration: the paper's visuomotor ACT-LoRA on all three cameras.
VISION_POLICY: dict[str, Any] = {
    "dim_model": 256, "dim_feedforward": 1024, "n_encoder_layers": 4, "n_decoder_layers": 4, "chunk_size": 50,
    "n_action_steps": 50,
}


@dataclass
class KitchenPretrainConfig:
    """Defaults reproduce the shipped base (`policies/pretrained/kitchen/`)."""

    skills: tuple[str, ...] = PRETRAIN_SKILLS
    episodes: int = 100
    """Scripted demonstrations recorded per skill (failed ones are dropped at conversion). 25 left the
    base 54% successful on its evaluation seeds, 100 made it 84% (README, "Pretraining and skills")."""
    episode_multiplier: dict[str, int] = field(default_factory=lambda: {"place_lettuce": 2})
    """Skills recorded `episodes` times this many. A grasp a few millimetres off misses the lettuce leaf,
    the thinnest item: on base df477571676c its adapter learned again from 200 demonstrations succeeded
    77/80 on the evaluation seeds, from 100 62/80 (README, "Pretraining and skills")."""
    seed: int = 1000
    """Scene seed of the first demonstration."""
    noise: float = 0.002
    """Demonstrator waypoint noise (m std)."""
    recordings_dir: Path = Path("recordings")
    datasets_dir: Path = Path("datasets")
    library: Path = Path("skills")
    steps: int = 20000
    batch_size: int = 32
    vision: bool = False
    """True: the GPU configuration (three cameras); False: the CPU state configuration."""
    device: str = "cpu"
    policy: dict[str, Any] = field(default_factory=dict)
    """Extra overrides of the policy configuration."""
    cosine_decay: bool = True
    """Anneal the learning rate to 0 over the steps: at 4000 steps the base's TCP came within 5-7 mm of
    its training grasps, nearer than at 20000 steps of ACT's constant rate (8 mm)."""
    env_std_floor: float = PretrainConfig.env_std_floor
    """Environment-state dimensions that vary less than this in the pretraining data stay in raw units;
    the others (object positions and yaws) are standardised (`ActLoraConfig.env_std_floor`)."""
    env_std_from: str = PretrainConfig.env_std_from
    """Standardise the environment state by its spread over the scenes ("scenes") or over all frames
    ("frames", LeRobot's statistics); see `PretrainConfig.env_std_from`."""
    refine_steps: int = 4000
    """ACT-LoRA: after the base and the adapters trained together, each skill's adapter is learned again,
    fresh and alone, on the frozen base (`finetune`, these steps, `batch_size`): in joint training a skill
    gets an eighth of the steps. place_lettuce on base df477571676c, 80 rollouts: the jointly trained
    adapter 49/80, learned again 62/80 (README, "Pretraining and skills"). 0: keep the joint adapters."""
    policy_type: str = "act_lora"
    """"act_lora" (the shared base + one adapter per skill, into `library`) or "act" (the stock ACT
    baseline, one policy for every skill, into `act_dir`)."""
    act_dir: Path = Path("outputs/act/base")

    def __post_init__(self) -> None:
        bad = {k: v for k, v in self.episode_multiplier.items() if k not in SKILLS or not isinstance(v, int) or v < 1}
        if bad:
            raise ValueError(f"episode_multiplier: {bad} is not a kitchen skill with a whole number >= 1 "
                             f"(skills: {', '.join(SKILLS)})")

    def episodes_of(self, skill: str) -> int:
        """Scripted demonstrations recorded for `skill`."""
        return self.episodes * self.episode_multiplier.get(skill, 1)


def _recordings(skill: str, cfg: KitchenPretrainConfig) -> Path:
    folder = Path(cfg.recordings_dir) / skill
    have = len(list(folder.glob("episode_*.mcap"))) if folder.is_dir() else 0
    want = cfg.episodes_of(skill)
    if have < want:
        record(skill, want - have, "scripted", folder, seed=cfg.seed + have, noise=cfg.noise)
    return folder


def prepare_datasets(cfg: KitchenPretrainConfig) -> list[Path]:
    """The pretraining datasets, recorded and converted where missing (successful episodes only)."""
    roots = []
    for skill in cfg.skills:
        root = Path(cfg.datasets_dir) / skill
        if not (root / "meta" / "info.json").is_file():
            convert(skill, _recordings(skill, cfg), ConvertConfig(datasets_dir=cfg.datasets_dir, only_success=True))
        roots.append(root)
    return roots


def run_pretrain(cfg: KitchenPretrainConfig = KitchenPretrainConfig()) -> TrainResult:
    """Record (if missing), convert (if missing) and pretrain; write `pretrain.json` beside the base."""
    roots = prepare_datasets(cfg)
    policy = {**(VISION_POLICY if cfg.vision else STATE_POLICY), **cfg.policy}
    train_cfg = PretrainConfig(dataset_roots=roots, library=cfg.library, policy=policy, steps=cfg.steps,
                               batch_size=cfg.batch_size, device=cfg.device, policy_type=cfg.policy_type,
                               output_dir=cfg.act_dir, observation_keys=None if cfg.vision else STATE_KEYS,
                               env_std_floor=cfg.env_std_floor, env_std_from=cfg.env_std_from,
                               cosine_decay=cfg.cosine_decay)
    result = pretrain(train_cfg)
    if cfg.policy_type == "act_lora" and cfg.refine_steps:
        for skill, root in zip(cfg.skills, roots):
            finetune(FinetuneConfig(skill=skill, dataset_root=root, library=cfg.library, steps=cfg.refine_steps,
                                    batch_size=cfg.batch_size, device=cfg.device))
    write_manifest(cfg, result)
    return result


# What makes two pretrainings comparable: the settings below and the size of every skill's dataset (a
# change of the recorder or the demonstrators shows in the frame counts).
COMPARED_SETTINGS = ("skills", "episodes", "episode_multiplier", "seed", "noise", "steps", "batch_size", "vision",
                     "policy", "env_std_floor", "env_std_from", "cosine_decay", "refine_steps")


def dataset_sizes(cfg: KitchenPretrainConfig) -> dict[str, dict[str, int]]:
    """Episodes and frames of each pretraining dataset, as LeRobot's `info.json` counts them."""
    sizes = {}
    for skill in cfg.skills:
        info = json.loads((Path(cfg.datasets_dir) / skill / "meta" / "info.json").read_text())
        sizes[skill] = {"episodes": info["total_episodes"], "frames": info["total_frames"]}
    return sizes


def manifest_path(cfg: KitchenPretrainConfig) -> Path:
    """Where `pretrain.json` lies: beside the ACT-LoRA base, or in the stock ACT policy's folder."""
    return (Path(cfg.library) / "_base" if cfg.policy_type == "act_lora" else Path(cfg.act_dir)) / "pretrain.json"


def write_manifest(cfg: KitchenPretrainConfig, result: TrainResult) -> Path:
    """The command, configuration, data, training figures and (ACT-LoRA) base hash, next to the policy."""
    manifest: dict[str, Any] = {
        "command": "make pretrain" + ("" if cfg.policy_type == "act_lora" else f" POLICY={cfg.policy_type}"),
        "config": config_record(cfg),
        "datasets": dataset_sizes(cfg),
        "training": {"steps": result.steps, "seconds": round(result.seconds, 1),
                     "first_loss": result.first_loss, "final_loss": result.final_loss},
    }
    if cfg.policy_type == "act_lora":
        from pipeline.skill_library import SkillLibrary

        lib = SkillLibrary(cfg.library)
        manifest["base_hash"] = lib.base_hash()
        manifest["training"] = lib.base_info().get("pretraining", manifest["training"])
    path = manifest_path(cfg)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(manifest, f, indent=1)
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class ManifestDifferences:
    """How a recorded pretraining differs from a configuration: in its settings (a missing manifest is
    one), and in the sizes of its datasets (another machine's recordings may differ by a frame)."""

    settings: list[str] = field(default_factory=list)
    datasets: list[str] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.settings or self.datasets)

    def __str__(self) -> str:
        return "; ".join([*self.settings, *(f"datasets/{d}" for d in self.datasets)])


def manifest_differences(path: Path, cfg: KitchenPretrainConfig) -> ManifestDifferences:
    """What the pretraining recorded in the manifest at `path` did differently from `cfg` and its datasets
    (false: the same)."""
    if not path.is_file():
        return ManifestDifferences(settings=[f"no {path.name}"])
    manifest = json.loads(path.read_text())
    wanted = json.loads(json.dumps(config_record(cfg)))  # as the manifest reads back
    # A setting the manifest lacks is one added since: that pretraining ran with the code before it.
    settings = [k for k in COMPARED_SETTINGS if manifest["config"].get(k, ...) != wanted[k]]
    datasets = []
    if "datasets" in manifest:
        sizes = dataset_sizes(cfg)
        datasets = [f"{s} ({manifest['datasets'].get(s)} then, {sizes[s]} now)"
                    for s in cfg.skills if manifest["datasets"].get(s) != sizes[s]]
    return ManifestDifferences(settings, datasets)
