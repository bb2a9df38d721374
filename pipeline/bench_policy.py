"""Benchmark of ACT-LoRA against stock LeRobot ACT, measured side by side in one run (CPU by default).

Prints one table: chunk inference latency (stock ACT, ACT-LoRA with the adapter active, ACT-LoRA
merged), adapter hot-swap time, adapter size as a fraction of the base, fine-tune step time against
LeRobot's own `lerobot-train --peft.*` path on the same config and data, and the time from "dataset
ready" to "adapter registered" for 5 demonstrations. Data are synthetic LeRobot datasets with the
kitchen robot's features (or real ones with --datasets) and the default kitchen ActLoraConfig.

    python -m pipeline.bench_policy              # full run (several minutes on 2 cores)
    python -m pipeline.bench_policy --quick      # fewer repetitions and steps
"""

from __future__ import annotations

import argparse
import copy
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from pipeline.video_backend import video_backend

FPS = 20
CAMERAS = ("front", "top", "wrist")
ENV_DIM = 7
JOINTS = [f"joint_{i}" for i in range(1, 8)] + ["gripper"]


def robot_features(image_size: int = 32, env_dim: int = ENV_DIM) -> dict:
    """LeRobot feature spec of the kitchen robot (images stored as PNG, no video)."""
    feats = {
        "observation.state": {"dtype": "float32", "shape": (8,), "names": JOINTS},
        "action": {"dtype": "float32", "shape": (8,), "names": JOINTS},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (env_dim,),
            "names": [f"obj_{i}" for i in range(env_dim)],
        },
    }
    for cam in CAMERAS:
        feats[f"observation.images.{cam}"] = {
            "dtype": "image",
            "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channels"],
        }
    return feats


def make_skill_dataset(
    root: Path,
    task: str | list[str],
    *,
    seed: int,
    n_episodes: int = 2,
    n_frames: int = 30,
    image_size: int = 32,
    env_dim: int = ENV_DIM,
    repo_id: str | None = None,
) -> Path:
    """Write a real LeRobot dataset of `n_episodes` smooth joint-space trajectories for one skill.

    `task` may list one task per episode (cycled) for a multi-task dataset. Each skill (seed) moves the joints along its own sinusoid; images are colour fields that
    follow the arm, so observations and actions are related and a policy can learn something.
    """
    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(
        repo_id or f"local/{Path(root).name}",
        fps=FPS,
        features=robot_features(image_size, env_dim),
        root=root,
        robot_type="fr3",
        use_videos=False,
    )
    amp = rng.uniform(0.2, 0.6, size=8).astype(np.float32)
    freq = rng.uniform(0.5, 1.5, size=8).astype(np.float32)
    yy, xx = np.mgrid[0:image_size, 0:image_size].astype(np.float32) / image_size
    tasks = [task] if isinstance(task, str) else list(task)
    for ep in range(n_episodes):
        q0 = rng.normal(0.0, 0.1, size=8).astype(np.float32)
        obj = rng.uniform(-0.3, 0.3, size=env_dim).astype(np.float32)
        t = np.arange(n_frames + 1, dtype=np.float32) / FPS
        traj = q0 + amp * np.sin(2 * np.pi * freq * t[:, None] / 2)
        for i in range(n_frames):
            state, action = traj[i], traj[i + 1]
            frame = {
                "observation.state": state.astype(np.float32),
                "action": action.astype(np.float32),
                "observation.environment_state": obj,
                "task": tasks[ep % len(tasks)],
            }
            for c, cam in enumerate(CAMERAS):
                img = np.stack(
                    [np.sin(3 * xx + state[c]), np.cos(3 * yy + state[c + 1]), (xx + yy) / 2 + 0 * c],
                    axis=-1,
                )
                frame[f"observation.images.{cam}"] = ((img * 0.5 + 0.5).clip(0, 1) * 255).astype(np.uint8)
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return Path(root)


# ----- measurements -------------------------------------------------------------------------------
@dataclass
class BenchConfig:
    """Benchmark knobs (defaults: the documented CPU kitchen configuration).

    Args:
        work_dir: Scratch folder for datasets, library and checkpoints.
        image_size: Camera resolution (kitchen: 96).
        demos: Demonstrations of the new skill for the fine-tune measurements (paper: 5).
        frames: Frames per demonstration (10 s at 20 fps).
        batch_size: Training batch size.
        finetune_steps: Steps of the timed "dataset ready -> adapter registered" run.
        lerobot_steps: Steps of LeRobot's `lerobot-train --peft.*` run (its first step is not timed).
        latency_reps: Timed chunk predictions per variant.
        threads: torch CPU threads (0 = torch default).
    """

    work_dir: Path
    image_size: int = 96
    demos: int = 5
    frames: int = 200
    batch_size: int = 16
    finetune_steps: int = 1000
    lerobot_steps: int = 8
    latency_reps: int = 30
    threads: int = 0


def _time_interleaved(fns: dict[str, callable], reps: int, warmup: int = 3) -> dict[str, float]:
    """Median seconds per call of each function, calls interleaved round by round so that load
    changes on a shared machine hit every variant alike."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in times.items()}


def _lerobot_peft_step_s(cfg: BenchConfig, base_dir: Path, ds_root: Path, target_modules: str) -> tuple[float, float]:
    """Median (update_s, update_s + data_s) per step of stock `lerobot-train --peft.*` on the same data."""
    out = cfg.work_dir / "lerobot_peft_run"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")), f"--policy.path={base_dir}",
        f"--dataset.repo_id=local/{ds_root.name}", f"--dataset.root={ds_root}", "--policy.push_to_hub=false",
        "--policy.device=cpu", f"--peft.target_modules={target_modules}", "--peft.r=8", "--peft.lora_alpha=16",
        f"--steps={cfg.lerobot_steps}", f"--batch_size={cfg.batch_size}", "--log_freq=1", "--num_workers=0",
        f"--save_freq={10**9}", "--save_checkpoint=false", "--wandb.enable=false", f"--output_dir={out}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    log = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise RuntimeError(f"lerobot-train --peft failed:\n{log[-3000:]}")
    upd = [float(x) for x in re.findall(r"updt_s:([0-9.]+)", log)][1:]
    data = [float(x) for x in re.findall(r"data_s:([0-9.]+)", log)][1:]
    return statistics.median(upd), statistics.median(u + d for u, d in zip(upd, data))


def run(cfg: BenchConfig) -> list[tuple[str, str, str, str]]:
    """All measurements; returns table rows (what, measured, target, verdict)."""
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    from pipeline.skill_library import SkillLibrary, time_skill_switch
    from pipeline.train import FinetuneConfig, PretrainConfig, finetune, make_policy_config, pretrain

    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    work = cfg.work_dir
    datasets = work / "datasets"
    skills = {"pick_cup": "pick up the cup", "open_drawer": "open the drawer", "pour_pepper": "pour the pepper"}
    for seed, (skill, task) in enumerate(skills.items()):
        if not (datasets / skill).exists():
            n = cfg.demos if skill == "pour_pepper" else 2
            make_skill_dataset(datasets / skill, task, seed=seed, n_episodes=n, n_frames=cfg.frames,
                               image_size=cfg.image_size)
    rows = []

    # Base: pretrain only a few steps (the weights' values do not change any timing).
    lib = SkillLibrary(work / "skills")
    if not lib.has_base():
        pretrain(PretrainConfig(dataset_roots=[datasets / "pick_cup", datasets / "open_drawer"],
                                library=lib.root, steps=2, batch_size=cfg.batch_size))
    lora_policy, pre, _ = lib.load_policy()
    config = lora_policy.config
    ds = LeRobotDataset("local/pick_cup", root=datasets / "pick_cup", video_backend=video_backend())
    batch = pre(torch.utils.data.default_collate([ds[0]]))
    batch.pop("task")

    # 1. Chunk inference latency, same config: stock ACT with the base weights, ACT-LoRA, merged.
    stock_cfg = make_policy_config(ds.meta, "act", {k: getattr(config, k) for k in (
        "chunk_size", "n_action_steps", "dim_model", "n_heads", "dim_feedforward", "n_encoder_layers",
        "n_decoder_layers", "latent_dim", "n_vae_encoder_layers", "optimizer_lr")}, "cpu")
    stock = ACTPolicy(stock_cfg)
    stock.load_state_dict(lora_policy.base_state_dict(), strict=True)
    stock.eval()
    lora_policy.set_skill("pick_cup")
    merged = _merged_act(lora_policy, "pick_cup", stock_cfg)
    with torch.no_grad():
        torch.testing.assert_close(merged.predict_action_chunk(batch), lora_policy.predict_action_chunk(batch),
                                   rtol=1e-4, atol=1e-5)  # merging is the same function
    with torch.no_grad():
        t = _time_interleaved({"stock": lambda: stock.predict_action_chunk(batch),
                               "lora": lambda: lora_policy.predict_action_chunk(batch),
                               "merged": lambda: merged.predict_action_chunk(batch)}, cfg.latency_reps)
    t_stock, t_lora, t_merged = t["stock"], t["lora"], t["merged"]
    rows.append(("chunk inference, stock ACT", f"{1e3 * t_stock:.1f} ms", "-", "reference"))
    rows.append(("chunk inference, ACT-LoRA adapter active", f"{1e3 * t_lora:.1f} ms ({t_lora / t_stock:.2f}x)",
                 "<= 1.05x", _verdict(t_lora / t_stock <= 1.05)))
    rows.append(("chunk inference, ACT-LoRA merged", f"{1e3 * t_merged:.1f} ms ({t_merged / t_stock:.2f}x)",
                 "<= 1.05x", _verdict(t_merged / t_stock <= 1.05)))

    # 2. Hot swap between loaded adapters.
    switch = time_skill_switch(lora_policy, lora_policy.skill_names, n=500)
    rows.append(("adapter switch (set_skill)", f"{1e3 * switch:.3f} ms", "<= 5 ms", _verdict(switch <= 5e-3)))

    # 3. Adapter size against the base.
    adapter_params = sum(p.numel() for p in lora_policy.adapter_parameters("pick_cup").values())
    base_params = sum(t.numel() for t in lora_policy.base_state_dict().values())
    adapter_bytes = (lib.skill_dir("pick_cup") / "adapter_model.safetensors").stat().st_size
    base_bytes = (lib.base_dir / "model.safetensors").stat().st_size
    frac = adapter_params / base_params
    rows.append(("adapter size / base", f"{adapter_params / 1e3:.0f}k / {base_params / 1e6:.1f}M params = "
                 f"{100 * frac:.2f}% ({adapter_bytes / 2**20:.2f} / {base_bytes / 2**20:.1f} MiB)",
                 "<= 2%", _verdict(frac <= 0.02)))

    # 4. Fine-tune step time vs LeRobot's --peft path (same config, data, rank, targets).
    stock_dir = work / "stock_act_base"
    stock.save_pretrained(stock_dir)
    s_pre, s_post = make_pre_post_processors(stock_cfg, dataset_stats=ds.meta.stats)
    s_pre.save_pretrained(stock_dir)
    s_post.save_pretrained(stock_dir)
    lr_upd, lr_total = _lerobot_peft_step_s(cfg, stock_dir, datasets / "pour_pepper", config.lora_target_modules())

    # 5. Dataset ready -> adapter registered, 5 demos (also gives our step time).
    result = finetune(FinetuneConfig(skill="pour_pepper", datasets_dir=datasets, library=lib.root,
                                     steps=cfg.finetune_steps, batch_size=cfg.batch_size))
    ours = result.step_seconds
    rows.append(("fine-tune step, LeRobot lerobot-train --peft", f"{1e3 * lr_upd:.0f} ms update "
                 f"({1e3 * lr_total:.0f} ms with data loading)", "-", "reference"))
    rows.append(("fine-tune step, ACT-LoRA (cached features)", f"{1e3 * ours:.1f} ms ({ours / lr_total:.3f}x of "
                 f"LeRobot's step, {ours / lr_upd:.3f}x of its update)", "<= 0.5x", _verdict(ours / lr_total <= 0.5)))
    total = result.extra["ready_to_registered_s"]
    rows.append((f"dataset ready -> adapter registered ({cfg.demos} demos x {cfg.frames} frames, "
                 f"{cfg.finetune_steps} steps)", f"{total:.1f} s (feature cache {result.extra['feature_cache_s']:.1f} s)",
                 "-", "measured"))
    return rows


def _merged_act(policy, skill: str, stock_cfg):
    """Stock ACTPolicy holding `policy`'s base with `skill`'s adapter merged in (peft merge + unload)."""
    from lerobot.policies.act.modeling_act import ACTPolicy
    from peft.tuners.lora.layer import MultiheadAttention as LoraMHA
    from peft.tuners.tuners_utils import BaseTunerLayer

    work = copy.deepcopy(policy)
    work.set_skill(skill)
    for name, module in list(work.named_modules()):
        if not isinstance(module, BaseTunerLayer) or name.endswith("out_proj"):
            continue  # an attention's out_proj is merged with its attention
        parent, attr = name.rsplit(".", 1)
        if isinstance(module, LoraMHA):
            plain = module.unload_and_optionally_merge_module(merge=True, safe_merge=False, adapter_names=[skill])
        else:
            module.merge(adapter_names=[skill])
            plain = module.get_base_layer()
        setattr(work.get_submodule(parent), attr, plain)
    merged = ACTPolicy(stock_cfg)
    merged.load_state_dict(work.state_dict(), strict=True)
    return merged.eval()


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def print_table(rows: list[tuple[str, str, str, str]], header: str) -> None:
    widths = [max(len(r[i]) for r in rows + [("what", "measured", "target", "verdict")]) for i in range(4)]
    line = " | ".join("{:<%d}" % w for w in widths)
    print(header)
    print(line.format("what", "measured", "target", "verdict"))
    print("-+-".join("-" * w for w in widths))
    for r in rows:
        print(line.format(*r))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work-dir", type=Path, default=None, help="scratch folder (default: a temp dir)")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and fine-tune steps")
    parser.add_argument("--finetune-steps", type=int, default=None)
    parser.add_argument("--threads", type=int, default=0)
    args = parser.parse_args(argv)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    with tempfile.TemporaryDirectory() as tmp:
        cfg = BenchConfig(work_dir=args.work_dir or Path(tmp), threads=args.threads)
        if args.quick:
            cfg.finetune_steps, cfg.latency_reps, cfg.lerobot_steps = 100, 15, 5
        if args.finetune_steps:
            cfg.finetune_steps = args.finetune_steps
        start = time.perf_counter()
        rows = run(cfg)
    print_table(rows, f"ACT-LoRA vs stock ACT, kitchen config, {torch.get_num_threads()} CPU threads, "
                      f"torch {torch.__version__}, batch {cfg.batch_size}, {cfg.image_size}x{cfg.image_size} x3 cameras")
    print(f"bench_policy: {len(rows)} measurements in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
