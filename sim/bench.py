"""`make bench-sim`: scripted-expert success per skill over seeded episodes, and sim speed (control
steps per second with and without rendering the three cameras) against real time."""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
from rich.console import Console
from rich.table import Table

from sim.experts import make_expert
from sim.kitchen import FPS, Kitchen
from sim.scene import SceneConfig
from sim.skills import SKILLS


@dataclass
class BenchSimConfig:
    """What `bench_sim` measures."""

    episodes: int = 50
    """Seeded episodes per skill (seeds 0..episodes-1)."""
    speed_steps: int = 300
    """Control steps timed for the speed table."""
    image_size: int = 96
    """Camera resolution for the rendering speed figure (the env's default)."""
    workers: int = 2
    """Processes for the success table (the machine's cores)."""


def expert_episode(skill: str, seed: int, kitchen: Kitchen | None = None, noise: float = 0.0) -> tuple[bool, int]:
    """Run the scripted expert of `skill` from seed `seed`; (success, steps)."""
    kitchen = kitchen or Kitchen()
    spec = SKILLS[skill]
    kitchen.reset(seed, skill, spec.scene_preconditions(seed))
    expert = make_expert(skill, kitchen, seed=seed, noise=noise)
    for step in range(1, spec.max_steps + 1):
        kitchen.step(expert.act())
        if spec.success(kitchen):
            return True, step
    return False, spec.max_steps


def _skill_success(args: tuple[str, int]) -> tuple[str, list[bool], list[int]]:
    skill, episodes = args
    kitchen = Kitchen()
    results = [expert_episode(skill, seed, kitchen) for seed in range(episodes)]
    return skill, [ok for ok, _ in results], [n for _, n in results]


def measure_speed(steps: int, image_size: int) -> dict[str, float]:
    """Control steps per second for physics only and physics + three camera renders, replaying a
    scripted expert's actions (so IK is not in the timing), plus the expert with its IK."""
    kitchen = Kitchen(SceneConfig(image_height=image_size, image_width=image_size))
    kitchen.reset(0, "place_bread")
    expert = make_expert("place_bread", kitchen, seed=0)
    t0 = time.perf_counter()
    actions = []
    for _ in range(steps):
        actions.append(expert.act())
        kitchen.step(actions[-1])
    with_ik = steps / (time.perf_counter() - t0)
    rates = {"expert (IK + physics)": with_ik}
    for label, render in (("physics only", False), ("physics + 3 cameras", True)):
        kitchen.reset(0, "place_bread")
        t0 = time.perf_counter()
        for action in actions:
            kitchen.step(action)
            if render:
                kitchen.render_all()
        rates[label] = steps / (time.perf_counter() - t0)
    kitchen.close()
    return rates


def bench_sim(config: BenchSimConfig = BenchSimConfig(), console: Console | None = None) -> dict:
    """Print the per-skill expert success table and the speed table; return the figures."""
    console = console or Console(width=max(Console().width, 120))
    jobs = [(skill, config.episodes) for skill in SKILLS]
    success: dict[str, list[bool]] = {}
    steps: dict[str, list[int]] = {}
    with console.status("running scripted experts...") as status, ProcessPoolExecutor(config.workers) as pool:
        for skill, ok, n in pool.map(_skill_success, jobs):
            success[skill], steps[skill] = ok, n
            status.update(f"done {len(success)}/{len(SKILLS)} skills")
    table = Table(title=f"Scripted experts, {config.episodes} seeded episodes per skill (target >= 95%)")
    for col in ("skill", "success", "rate", "mean steps", "tool", "description"):
        table.add_column(col)
    for skill, spec in SKILLS.items():
        rate = float(np.mean(success[skill]))
        table.add_row(skill, f"{sum(success[skill])}/{config.episodes}", f"{rate:.0%}",
                      f"{np.mean(steps[skill]):.0f}", spec.tool or "-", spec.description,
                      style=None if rate >= 0.95 else "red")
    console.print(table)
    rates = measure_speed(config.speed_steps, config.image_size)
    speed = Table(title=f"Sim speed, {config.speed_steps} control steps at {FPS} Hz, "
                        f"{config.image_size}x{config.image_size} cameras (target: 3 cameras >= 2x real time)")
    for col in ("mode", "steps/s", "x real time"):
        speed.add_column(col)
    for label, rate in rates.items():
        speed.add_row(label, f"{rate:.0f}", f"{rate / FPS:.1f}x")
    console.print(speed)
    overall = float(np.mean([np.mean(v) for v in success.values()]))
    console.print(f"bench-sim: experts {overall:.1%} overall, 3 cameras at "
                  f"{rates['physics + 3 cameras'] / FPS:.1f}x real time")
    return {"success": success, "speed": rates}
