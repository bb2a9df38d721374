"""`colada dagger SKILL`: DAgger (Ross, Gordon and Bagnell, 2011) for a kitchen skill, with the scripted
expert as the labeller.

A policy cloned from demonstrations has seen only states on the demonstrator's path. In the kitchen it
drifts a centimetre off that path in the fast part of an approach and then keeps the offset to the grasp
(`colada probe`: the grasp it plans from the expert's states lands on the item, its own closed-loop grasp
beside it). Each round here lets the skill's adapter drive the arm, records every state it visits with the
expert's action at that step (`recorders.sources.CorrectedPolicySource`, one MCAP per episode, failed
rollouts kept: their states are the ones missing), converts the rollouts into their own dataset, and trains
the skill's adapter again, from a fresh start, on the demonstrations and all corrections so far. The base
and every other adapter stay as they are.

This needs an expert that can label any state, so it is for the simulated kitchen's skills; a person's
corrections (HG-DAgger) would need a source that records them the same way. Measured on `place_lettuce`
(README, "Pretraining and skills", session 10): two rounds did not raise its success (39/80 and 38/80
against 47/80 for the adapter shipped then, on base 36cb3d3204af). The expert's labels are timed from the
episode's start, not replanned from the visited state, which is the likeliest reason."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from pipeline.convert import ConvertConfig, convert
from pipeline.evaluate import EvalResult, controller_env, evaluate, library_controller
from pipeline.train import FinetuneConfig, TrainResult, finetune, open_skill_dataset
from recorders.session import record
from recorders.sources import CorrectedPolicySource
from sim.skills import get_skill

DAGGER_SEED = 2000
"""Scene seed of the first corrected rollout: after the pretraining demonstrations' 1000-1099, before the
evaluation scenes (100000 on)."""


@dataclass
class DaggerConfig:
    """DAgger rounds for one skill of a skill library (the library's adapter is replaced)."""

    skill: str
    library: Path = Path("skills")
    rounds: int = 1
    episodes: int = 100
    """Corrected rollouts recorded per round."""
    seed: int = DAGGER_SEED
    recordings_dir: Path = Path("recordings")
    """Rollouts go to `recordings_dir/dagger/<skill>/`, appended round after round."""
    datasets_dir: Path = Path("datasets")
    """The demonstrations are `datasets_dir/<skill>/`; the corrections become `datasets_dir/dagger/<skill>/`."""
    steps: int = FinetuneConfig.steps
    batch_size: int = 32
    lr: float = FinetuneConfig.lr
    eval_episodes: int = 0
    """Evaluation rollouts after each round (0: none)."""


@dataclass
class DaggerRound:
    """What one round did."""

    round: int
    rollouts: int
    rollout_successes: int
    """How many of the recorded rollouts (driven by the adapter before this round) succeeded."""
    training: TrainResult
    evaluation: EvalResult | None
    seconds: float


def corrections_root(cfg: DaggerConfig) -> Path:
    """The dataset of the expert-labelled rollouts of `cfg.skill`."""
    return Path(cfg.datasets_dir) / "dagger" / cfg.skill


def run_dagger(cfg: DaggerConfig) -> list[DaggerRound]:
    """`cfg.rounds` rounds of roll out, label, aggregate and retrain; prints one line per round."""
    get_skill(cfg.skill)
    demonstrations = Path(cfg.datasets_dir) / cfg.skill
    open_skill_dataset(demonstrations)  # refused (DatasetError) before any rollout is recorded
    folder = Path(cfg.recordings_dir) / "dagger" / cfg.skill
    rounds = []
    for i in range(cfg.rounds):
        t0 = time.perf_counter()
        have = len(list(folder.glob("episode_*.mcap"))) if folder.is_dir() else 0
        controller = library_controller(cfg.library, cfg.skill)
        # The kitchen renders only the cameras the policy reads: a state policy's rollouts need no image,
        # and training reads the corrections as a dataset of their own beside the demonstrations.
        results = record(cfg.skill, cfg.episodes, CorrectedPolicySource(controller), folder, seed=cfg.seed + have,
                         env=controller_env(controller, cfg.skill))
        # Every rollout is kept: a failed one holds the states the demonstrations lacked, each labelled
        # with the expert's action.
        topics = "colada" if controller.uses_cameras else "colada_state"
        convert(cfg.skill, folder, ConvertConfig(datasets_dir=corrections_root(cfg).parent, topic_map=topics,
                                                 video=False, only_success=False))
        training = finetune(FinetuneConfig(skill=cfg.skill, dataset_root=demonstrations,
                                           extra_dataset_roots=(corrections_root(cfg),), library=cfg.library,
                                           steps=cfg.steps, batch_size=cfg.batch_size, lr=cfg.lr))
        evaluation = None
        if cfg.eval_episodes:
            evaluation = evaluate(library_controller(cfg.library, cfg.skill), cfg.skill, cfg.eval_episodes)
        done = DaggerRound(i + 1, len(results), sum(r.success is True for r in results), training, evaluation,
                           time.perf_counter() - t0)
        rounds.append(done)
        print(f"dagger {cfg.skill} round {done.round}: {done.rollout_successes}/{done.rollouts} rollouts succeeded "
              f"before it; retrained in {training.seconds:.0f} s"
              + (f"; now {evaluation.summary()}" if evaluation else "") + f" ({done.seconds:.0f} s)")
    return rounds
