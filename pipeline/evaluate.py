"""Evaluation: rollouts of a learned skill in the kitchen, the policy's own actions only, with the
success rate and its Wilson 95% interval (as `lerobot-eval` reports)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation
from tqdm import tqdm

from sim.env import KitchenEnv
from sim.skills import get_skill

EVAL_SEED = 100_000  # evaluation scenes start here, far from the demonstration seeds


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% for z = 1.96)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


class PolicyController:
    """A LeRobot policy with its processors, driving the kitchen one action at a time."""

    def __init__(self, policy, preprocessor, postprocessor, skill: str | None = None):
        self.policy, self.pre, self.post = policy, preprocessor, postprocessor
        self.device = next(policy.parameters()).device
        self.skill = skill

    @property
    def uses_cameras(self) -> bool:
        """Whether the policy reads camera images (else the kitchen need not render)."""
        return bool(getattr(self.policy.config, "image_features", None))

    @property
    def action_shape(self) -> tuple[int, ...]:
        return tuple(self.policy.config.output_features["action"].shape)

    def check_env(self, env: KitchenEnv) -> None:
        """Refuse an env whose actions are not the policy's (a policy trained on another robot's data)."""
        if self.action_shape != env.action_space.shape:
            raise ValueError(
                f"the policy outputs actions of shape {self.action_shape}, the kitchen takes {env.action_space.shape} "
                f"(7 joint targets + gripper): it was trained on other data; pretrain one on the kitchen's "
                "datasets with `make pretrain`")

    def reset(self, skill: str | None = None) -> None:
        """Start an episode; for ACT-LoRA, hot-swap to `skill`'s adapter."""
        self.skill = skill or self.skill
        if hasattr(self.policy, "set_skill") and self.skill is not None:
            self.policy.set_skill(self.skill)
        self.policy.reset()

    def _task(self) -> str:
        """The skill's task text: its adapter's description, else the kitchen skill's."""
        learned = getattr(self.policy.config, "skills", {}) or {}
        if self.skill in learned:
            return learned[self.skill]
        return get_skill(self.skill).description if self.skill else ""

    def _batch(self, obs: dict[str, Any]) -> dict[str, Any]:
        return self.pre({**preprocess_observation(obs), "task": [self._task()]})

    @torch.no_grad()
    def act(self, obs: dict[str, Any]) -> np.ndarray:
        action = self.post(self.policy.select_action(self._batch(obs)))
        return action.squeeze(0).cpu().numpy().astype(np.float32)

    @torch.no_grad()
    def plan(self, obs: dict[str, Any]) -> np.ndarray:
        """The action chunk the policy predicts from `obs` (chunk_size x action), executing nothing and
        leaving the policy's action queue as it was."""
        chunk = self.post(self.policy.predict_action_chunk(self._batch(obs)))
        return chunk.squeeze(0).cpu().numpy().astype(np.float32)


@dataclass
class EvalResult:
    """Outcome of `episodes` rollouts of one skill."""

    skill: str
    successes: list[bool] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def rate(self) -> float:
        return float(np.mean(self.successes)) if self.successes else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(sum(self.successes), len(self.successes))

    def summary(self) -> str:
        lo, hi = self.interval
        return (f"{self.skill}: {sum(self.successes)}/{len(self.successes)} = {self.rate:.0%} "
                f"(Wilson 95% {lo:.0%}-{hi:.0%})")

    def as_dict(self) -> dict[str, Any]:
        lo, hi = self.interval
        return {"episodes": len(self.successes), "successes": int(sum(self.successes)), "rate": self.rate,
                "wilson95": [lo, hi], "seed": EVAL_SEED}


def rollout(env: KitchenEnv, controller: PolicyController, skill: str, seed: int | None,
            on_step: Callable[[dict, np.ndarray, dict], None] | None = None, reset: bool = True) -> tuple[bool, int]:
    """One episode of `skill` driven by the policy: from a fresh seeded scene (`reset`) or from the
    scene as it is (task episodes). Returns (success, steps)."""
    if hasattr(controller, "check_env"):
        controller.check_env(env)
    if reset:
        obs, _ = env.reset(seed=seed, options={"skill": skill})
    else:
        obs, _ = env.begin_skill(skill)
    controller.reset(skill)
    for step in range(1, env.skill.max_steps + 1):
        action = controller.act(obs)
        obs, _, terminated, truncated, info = env.step(action)
        if on_step is not None:
            on_step(obs, action, info)
        if terminated:
            return True, step
        if truncated:
            break
    return False, env.skill.max_steps


def controller_env(controller, skill: str, image_size: int = 96) -> KitchenEnv:
    """The kitchen for `skill` as `controller` needs it: rendering its cameras only for a policy that reads
    them (a controller without `uses_cameras`, e.g. the scripted expert, reads none)."""
    cameras = getattr(controller, "uses_cameras", False)
    return KitchenEnv(skill, obs_type="pixels_agent_pos" if cameras else "state", image_size=image_size)


def evaluate(controller: PolicyController, skill: str, episodes: int = 20, seed: int = EVAL_SEED,
             image_size: int = 96, progress: bool = True) -> EvalResult:
    """`episodes` rollouts of `skill` from seeds `seed`, `seed + 1`, ..."""
    get_skill(skill)
    env = controller_env(controller, skill, image_size)
    result = EvalResult(skill)
    t0 = time.perf_counter()
    bar = tqdm(range(episodes), desc=f"eval {skill}", unit="episode", disable=not progress)
    for i in bar:
        ok, steps = rollout(env, controller, skill, seed + i)
        result.successes.append(ok)
        result.steps.append(steps)
        bar.set_postfix(success=f"{sum(result.successes)}/{len(result.successes)}")
    env.close()
    result.seconds = time.perf_counter() - t0
    return result


def library_controller(library: str | Path, skill: str, device: str = "cpu") -> PolicyController:
    """The skill library's base with `skill`'s adapter active."""
    from pipeline.skill_library import SkillLibrary

    policy, pre, post = SkillLibrary(library).load_policy([skill], device=device)
    return PolicyController(policy, pre, post, skill)


def checkpoint_controller(checkpoint: str | Path, skill: str, device: str = "cpu") -> PolicyController:
    """A stock LeRobot ACT checkpoint (e.g. the full fine-tuning baseline) asked to perform `skill`."""
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    checkpoint = Path(checkpoint)
    if not (checkpoint / "config.json").is_file():
        raise FileNotFoundError(f"no LeRobot checkpoint at {checkpoint} (config.json missing)")
    policy = ACTPolicy.from_pretrained(checkpoint).to(device).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint),
                                         preprocessor_overrides={"device_processor": {"device": device}})
    return PolicyController(policy, pre, post, skill)


def evaluate_library_skill(skill: str, library: str | Path = "skills", episodes: int = 20,
                           seed: int = EVAL_SEED, record: bool = True, device: str = "cpu") -> EvalResult:
    """Evaluate `skill` with its adapter from the skill library and store the result in its metadata."""
    from pipeline.skill_library import SkillLibrary

    result = evaluate(library_controller(library, skill, device), skill, episodes, seed)
    if record:
        SkillLibrary(library).record_evaluation(skill, result.as_dict())
    print(f"eval: {result.summary()} in {result.seconds:.0f} s")
    return result


def evaluate_checkpoint(checkpoint: str | Path, skill: str, episodes: int = 20, seed: int = EVAL_SEED,
                        device: str = "cpu") -> EvalResult:
    """Evaluate a stock LeRobot checkpoint (e.g. the full fine-tuning ACT baseline) on `skill`."""
    result = evaluate(checkpoint_controller(checkpoint, skill, device), skill, episodes, seed)
    print(f"eval: {result.summary()} in {result.seconds:.0f} s ({checkpoint})")
    return result
