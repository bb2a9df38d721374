"""Sandwich recipes as ordered skill lists; a task episode runs them one after another in one
scene, carrying the state over."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim.env import KitchenEnv

TASKS: dict[str, tuple[str, ...]] = {
    "veggie_sandwich": ("place_bread", "place_lettuce", "place_tomato", "pour_pepper", "place_top_bread"),
    "lettuce_sandwich_with_butter": ("place_bread", "apply_butter", "place_lettuce", "place_top_bread"),
    "cheese_sandwich": ("slice_cheese", "place_bread", "place_cheese", "place_top_bread"),
}

# A controller for one skill: given the env at the skill's start, returns an action function.
Controller = Callable[[KitchenEnv, str], Callable[[dict], np.ndarray]]


@dataclass
class TaskResult:
    """Outcome of a task episode: each skill's success and step count, in order."""

    task: str
    skills: list[str]
    success: list[bool] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)

    @property
    def task_success(self) -> bool:
        return len(self.success) == len(self.skills) and all(self.success)


def run_task(env: KitchenEnv, task: str, controller: Controller, seed: int = 0,
             stop_on_failure: bool = True, on_step: Callable[[str, dict, np.ndarray], None] | None = None) -> TaskResult:
    """Run recipe `task` in one scene: every skill starts where the previous one left the kitchen."""
    if task not in TASKS:
        raise KeyError(f"unknown task {task!r}; known tasks: {', '.join(TASKS)}")
    skills = list(TASKS[task])
    result = TaskResult(task, skills)
    obs, _ = env.reset(seed=seed, options={"skill": skills[0], "preconditions": ()})
    for i, skill in enumerate(skills):
        if i > 0:
            obs, _ = env.begin_skill(skill)
        act = controller(env, skill)
        ok, steps = False, 0
        for steps in range(1, env.skill.max_steps + 1):
            action = act(obs)
            if on_step is not None:
                on_step(skill, obs, action)
            obs, _, terminated, _, info = env.step(action)
            if terminated:
                ok = True
                break
        result.success.append(ok)
        result.steps.append(steps)
        if not ok and stop_on_failure:
            break
    return result


def expert_controller(seed: int = 0, noise: float = 0.0) -> Controller:
    """Scripted experts as the controller of every skill."""
    from sim.experts import make_expert

    def controller(env: KitchenEnv, skill: str):
        expert = make_expert(skill, env.kitchen, seed=seed, noise=noise)
        return lambda obs: expert.act()

    return controller
