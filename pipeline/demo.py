"""`make demo`: the main job. For now it runs the kitchen's scripted experts through a recipe with
all three cameras and writes the rollout as a video and an image strip, so a newcomer sees the
kitchen; the dialogue agent's learn-and-do session builds on it."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import numpy as np
from tqdm import tqdm

from sim.env import KitchenEnv
from sim.tasks import TASKS, expert_controller, run_task


@dataclass
class DemoConfig:
    """What the demo runs and where it writes."""

    output: str = "outputs/demo"
    """Folder for the video and the image strip."""
    task: str = "lettuce_sandwich_with_butter"
    """Recipe to make (see `colada skills`)."""
    seed: int = 0
    """Scene layout seed."""
    image_size: int = 160
    """Camera resolution of the video (training uses 96)."""
    strip_frames: int = 8
    """Frames in the image strip."""


def write_video(path: Path, frames: list[np.ndarray], fps: int) -> None:
    """H.264 video through PyAV, written to a temporary name and renamed when complete."""
    tmp = path.with_name(f".partial-{path.name}")
    iio.imwrite(tmp, np.stack(frames), plugin="pyav", fps=fps, codec="libx264")
    tmp.replace(path)


def run_demo(config: DemoConfig = DemoConfig()) -> dict[str, Path]:
    """Make `config.task` with the scripted experts; write `<task>.mp4` and `<task>.png`."""
    if config.task not in TASKS:
        raise KeyError(f"unknown task {config.task!r}; known tasks: {', '.join(TASKS)}")
    out = Path(config.output)
    out.mkdir(parents=True, exist_ok=True)
    env = KitchenEnv(TASKS[config.task][0], image_size=config.image_size)
    frames: list[np.ndarray] = []
    bar = tqdm(desc=f"{config.task}", unit="step", mininterval=1.0)

    def on_step(skill: str, obs: dict, action: np.ndarray) -> None:
        frames.append(np.concatenate([obs["pixels"][c] for c in env.kitchen.camera_names], axis=1))
        if bar.postfix != skill:
            bar.set_postfix_str(skill, refresh=False)
        bar.update()

    t0 = time.perf_counter()
    result = run_task(env, config.task, expert_controller(config.seed), seed=config.seed, on_step=on_step)
    bar.close()
    env.close()
    video, strip = out / f"{config.task}.mp4", out / f"{config.task}.png"
    write_video(video, frames, env.metadata["render_fps"])
    picks = np.linspace(0, len(frames) - 1, config.strip_frames).round().astype(int)
    tmp = strip.with_name(f".partial-{strip.name}")
    iio.imwrite(tmp, np.concatenate([frames[i] for i in picks], axis=0))
    tmp.replace(strip)
    for skill, ok, n in zip(result.skills, result.success, result.steps):
        print(f"  {skill:16s} {'success' if ok else 'FAILED'} in {n} steps")
    print(f"demo: {config.task} {'made' if result.task_success else 'not made'} by the scripted experts "
          f"({len(frames)} steps, {time.perf_counter() - t0:.0f} s); wrote {video} and {strip}")
    return {"video": video, "strip": strip}
