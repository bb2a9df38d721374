"""`make bench-skill`: what a robot knows before and after learning two new skills, for ACT-LoRA and for
stock ACT with full fine-tuning (the paper's forgetting baseline), measured by rollouts in the kitchen.

    python -m pipeline.bench_skill                # the CPU configuration (state policies)
    python -m pipeline.bench_skill --gpu          # the GPU configuration (three cameras, pretrains both)

Both policies start from a base pretrained on the kitchen's 8 pretraining skills with the same data and
configuration (`make pretrain`; the CPU run reuses the shipped ACT-LoRA base when it was made that way),
learn `apply_butter` then `pour_pepper` from 5 scripted demonstrations each, and are rolled out 20 times
per skill (the policy's own actions, evaluation seeds 100000+) before and after. ACT-LoRA learns each
new skill as an adapter on its frozen base; ACT trains every weight on each new skill in turn.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pipeline.evaluate import EVAL_SEED, checkpoint_controller, evaluate, library_controller, wilson_interval
from pipeline.pretrain import (NEW_SKILLS, KitchenPretrainConfig, manifest_differences, manifest_path,
                              prepare_datasets, run_pretrain)
from pipeline.skill_library import SHIPPED_LIBRARY


@dataclass
class BenchSkillConfig:
    """Defaults are the CPU configuration; `gpu()` gives the larger one."""

    out_dir: Path = Path("outputs/bench_skill")
    pretrain: KitchenPretrainConfig = field(default_factory=KitchenPretrainConfig)
    """How both bases are pretrained (8 skills, demos, steps, policy size)."""
    lora_base: Path | None = SHIPPED_LIBRARY
    """An ACT-LoRA library pretrained with `pretrain` to start from (copied); None: pretrain one."""
    new_skills: tuple[str, ...] = NEW_SKILLS
    demos: int = 5
    """Scripted demonstrations recorded per new skill."""
    demo_seed: int = 5000
    """Scene seed of the first demonstration (demonstration, pretraining and evaluation scenes differ)."""
    finetune_steps: int = 1500
    """Optimiser steps per new skill, both policies (`make finetune`'s default)."""
    rollouts: int = 20
    workers: int = 2
    """Parallel rollout processes."""

    @classmethod
    def gpu(cls) -> BenchSkillConfig:
        """The paper-sized visuomotor configuration: three cameras, both bases pretrained on CUDA."""
        out = Path("outputs/bench_skill_gpu")
        return cls(out_dir=out, lora_base=None, workers=8,
                   pretrain=KitchenPretrainConfig(vision=True, device="cuda", steps=30000, episodes=50,
                                                  recordings_dir=out / "pretrain_recordings",
                                                  datasets_dir=out / "pretrain_datasets",
                                                  library=out / "act_lora_base"))


def _one_thread() -> None:
    """Worker initialiser: one torch thread per rollout process (the processes are the parallelism)."""
    import torch

    torch.set_num_threads(1)


def _eval_job(kind: str, path: str, skill: str, rollouts: int, device: str) -> tuple[str, str, list[bool]]:
    controller = (library_controller if kind == "act_lora" else checkpoint_controller)(path, skill, device)
    result = evaluate(controller, skill, rollouts, EVAL_SEED, progress=False)
    return path, skill, result.successes


def _rollouts(jobs: list[tuple[str, Path, str]], cfg: BenchSkillConfig, console: Console) -> dict:
    """Success lists keyed by (policy path, skill), rollouts spread over `workers` processes."""
    args = [(kind, str(path), skill, cfg.rollouts, cfg.pretrain.device) for kind, path, skill in jobs]
    results: dict[tuple[str, str], list[bool]] = {}
    with console.status(f"rollouts: 0/{len(jobs)} skills") as status:
        if cfg.workers > 1:
            pool = ProcessPoolExecutor(cfg.workers, mp_context=get_context("spawn"), initializer=_one_thread)
            done = (f.result() for f in [pool.submit(_eval_job, *a) for a in args])
        else:
            pool, done = None, (_eval_job(*a) for a in args)
        for path, skill, successes in done:
            results[(path, skill)] = successes
            console.log(f"{Path(path).name} {skill}: {sum(successes)}/{len(successes)}")
            status.update(f"rollouts: {len(results)}/{len(jobs)} skills ({skill}: {sum(successes)}/{len(successes)})")
        if pool is not None:
            pool.shutdown()
    return results


def _new_skill_datasets(cfg: BenchSkillConfig) -> Path:
    """Record `demos` scripted demonstrations of each new skill and convert them (kept if present)."""
    from pipeline.convert import ConvertConfig, convert
    from recorders.session import record

    datasets = cfg.out_dir / "datasets"
    for i, skill in enumerate(cfg.new_skills):
        if (datasets / skill / "meta" / "info.json").is_file():
            continue
        folder = cfg.out_dir / "recordings" / skill
        shutil.rmtree(folder, ignore_errors=True)
        record(skill, cfg.demos, "scripted", folder, seed=cfg.demo_seed + 100 * i, noise=cfg.pretrain.noise)
        convert(skill, folder, ConvertConfig(datasets_dir=datasets, only_success=True))
    return datasets


def _lora_library(cfg: BenchSkillConfig) -> Path:
    """A fresh copy of the pretrained ACT-LoRA library (pretrained here if none is given)."""
    target = cfg.out_dir / "act_lora"
    shutil.rmtree(target, ignore_errors=True)
    if cfg.lora_base is None:
        if not (Path(cfg.pretrain.library) / "_base").is_dir():
            run_pretrain(cfg.pretrain)
        shutil.copytree(cfg.pretrain.library, target)
    else:
        if not (Path(cfg.lora_base) / "_base").is_dir():
            raise FileNotFoundError(f"no ACT-LoRA base in {cfg.lora_base}: run `make pretrain` first")
        shutil.copytree(cfg.lora_base, target)
    return target


def _act_base(cfg: BenchSkillConfig, console: Console) -> Path:
    """Stock ACT pretrained on the same skills, data and configuration (trained once, then kept while its
    manifest matches the pretraining configuration and datasets)."""
    act_cfg = dataclasses.replace(cfg.pretrain, policy_type="act", act_dir=cfg.out_dir / "act_base")
    differs = manifest_differences(manifest_path(act_cfg), act_cfg)
    trained = (act_cfg.act_dir / "config.json").is_file()
    if trained and differs:
        console.log(f"stock ACT base in {act_cfg.act_dir} differs ({differs}): pretraining it again")
    if differs or not trained:
        run_pretrain(act_cfg)
    return act_cfg.act_dir


def _check_same_pretraining(cfg: BenchSkillConfig, library: Path, console: Console) -> None:
    """The shipped base is only a fair starting point if it was pretrained with `cfg.pretrain`'s settings
    (refused otherwise) on datasets like the ones the stock ACT base trains on (warned otherwise: another
    machine's recordings may differ by a frame)."""
    pretrain_cfg = dataclasses.replace(cfg.pretrain, library=library)
    differs = manifest_differences(manifest_path(pretrain_cfg), pretrain_cfg)
    if differs.settings:
        raise ValueError(f"{library} was pretrained with a different configuration ({', '.join(differs.settings)}); "
                         f"pass --pretrain-lora to pretrain a matching ACT-LoRA base")
    if differs.datasets:
        console.log(f"[yellow]{library} was pretrained on datasets of another size: {'; '.join(differs.datasets)}")


def _cell(successes: list[bool] | None) -> str:
    if successes is None:
        return "-"
    k, n = sum(successes), len(successes)
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} = {k / n:.0%} [{lo:.0%}-{hi:.0%}]"


def _mean(rows: list[list[bool] | None]) -> str:
    rows = [r for r in rows if r is not None]
    if not rows:
        return "-"
    k, n = sum(sum(r) for r in rows), sum(len(r) for r in rows)
    return f"{k}/{n} = {k / n:.0%}"


def bench_skill(cfg: BenchSkillConfig = BenchSkillConfig(), console: Console | None = None) -> dict:
    """Run the benchmark, print the table, write `out_dir/bench_skill.json`; return the figures."""
    from pipeline.skill_library import SkillLibrary
    from pipeline.train import FinetuneConfig, finetune

    console = console or Console(width=max(Console().width, 140))
    t0 = time.perf_counter()
    cfg.out_dir.mkdir(parents=True, exist_ok=True)
    pretrained = list(cfg.pretrain.skills)
    lora = _lora_library(cfg)
    prepare_datasets(cfg.pretrain)  # the stock ACT base's data, compared with the ACT-LoRA base's
    _check_same_pretraining(cfg, lora, console)
    act_base = _act_base(cfg, console)
    datasets = _new_skill_datasets(cfg)
    base_hash = SkillLibrary(lora).base_hash()

    before = _rollouts([("act_lora", lora, s) for s in pretrained] + [("act", act_base, s) for s in pretrained],
                       cfg, console)
    seconds: dict[str, float] = {}
    act_last = act_base
    for skill in cfg.new_skills:
        seconds[f"act_lora {skill}"] = finetune(FinetuneConfig(
            skill=skill, datasets_dir=datasets, library=lora, steps=cfg.finetune_steps,
            device=cfg.pretrain.device)).seconds
        out = cfg.out_dir / f"act_after_{skill}"
        shutil.rmtree(out, ignore_errors=True)
        seconds[f"act {skill}"] = finetune(FinetuneConfig(
            skill=skill, datasets_dir=datasets, policy_type="act", base_dir=act_last, output_dir=out,
            steps=cfg.finetune_steps, device=cfg.pretrain.device)).seconds
        act_last = out
    every = pretrained + list(cfg.new_skills)
    after = _rollouts([("act_lora", lora, s) for s in every] + [("act", act_last, s) for s in every], cfg, console)
    base_unchanged = SkillLibrary(lora).base_hash() == base_hash

    table = Table(title=f"Skill success before/after learning {' + '.join(cfg.new_skills)} from {cfg.demos} demos "
                        f"each ({cfg.rollouts} rollouts per cell, Wilson 95%)")
    for col in ("skill", "kind", "ACT-LoRA before", "ACT-LoRA after", "ACT full FT before", "ACT full FT after"):
        table.add_column(col)
    figures: dict[str, dict] = {}
    for skill in every:
        new = skill in cfg.new_skills
        row = {"act_lora_before": before.get((str(lora), skill)), "act_lora_after": after[(str(lora), skill)],
               "act_before": before.get((str(act_base), skill)), "act_after": after[(str(act_last), skill)]}
        figures[skill] = row
        table.add_row(skill, "new" if new else "pretrained", *(_cell(v) for v in row.values()),
                      end_section=skill == pretrained[-1])
    for label, skills in (("pretrained mean", pretrained), ("new mean", list(cfg.new_skills))):
        table.add_row(label, "", *(_mean([figures[s][k] for s in skills])
                                   for k in ("act_lora_before", "act_lora_after", "act_before", "act_after")),
                      style="bold")
    console.print(table)
    wall = time.perf_counter() - t0
    report = {"config": json.loads(json.dumps(dataclasses.asdict(cfg), default=str)), "base_hash": base_hash,
              "base_unchanged": base_unchanged, "finetune_seconds": seconds, "seconds": round(wall, 1),
              "eval_seed": EVAL_SEED, "success": figures}
    fd, tmp = tempfile.mkstemp(dir=cfg.out_dir, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(report, f, indent=1)
    os.replace(tmp, cfg.out_dir / "bench_skill.json")
    console.print(f"bench-skill: pretrained skills ACT-LoRA {_mean([figures[s]['act_lora_before'] for s in pretrained])}"
                  f" -> {_mean([figures[s]['act_lora_after'] for s in pretrained])} (base {base_hash[:12]} "
                  f"{'unchanged' if base_unchanged else 'CHANGED'}), ACT full FT "
                  f"{_mean([figures[s]['act_before'] for s in pretrained])} -> "
                  f"{_mean([figures[s]['act_after'] for s in pretrained])}; new skills ACT-LoRA "
                  f"{_mean([figures[s]['act_lora_after'] for s in cfg.new_skills])}, ACT "
                  f"{_mean([figures[s]['act_after'] for s in cfg.new_skills])}; {wall / 60:.0f} min")
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--gpu", action="store_true", help="the GPU configuration (cameras, CUDA, pretrains both)")
    parser.add_argument("--pretrain-lora", action="store_true", help="pretrain the ACT-LoRA base instead of "
                        "copying the shipped one")
    parser.add_argument("--rollouts", type=int, default=None)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--out-dir", type=Path, default=None)
    args = parser.parse_args(argv)
    cfg = BenchSkillConfig.gpu() if args.gpu else BenchSkillConfig()
    if args.pretrain_lora:
        cfg.lora_base = None
        cfg.pretrain.library = (args.out_dir or cfg.out_dir) / "act_lora_base"
    for name in ("rollouts", "workers", "out_dir"):
        if getattr(args, name) is not None:
            setattr(cfg, name, getattr(args, name))
    bench_skill(cfg)


if __name__ == "__main__":
    main()
