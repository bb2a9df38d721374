"""`make demo`: COLADA in one run. A scripted user asks for a lettuce sandwich with butter; the robot
knows every step but `apply_butter`, says so, asks for 5 demonstrations, records them (the scripted
demonstrator stands in for teleoperation), converts them, fine-tunes the adapter, registers the skill
and makes the sandwich. A second request for the same sandwich then runs with no questions. Every
step the robot does is the ACT-LoRA policy with the skill's adapter; the outcome of each step is the
kitchen's success check. The demo works in its own folder from a copy of the shipped base."""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import yaml

from pipeline.agent import AgentConfig, run_session
from pipeline.agent.metrics import format_metrics, log_metrics
from pipeline.agent.session_log import read_log
from pipeline.agent.users import ScriptedUser
from pipeline.agent_robot import SimRobot, SimRobotConfig, copy_library
from pipeline.skill_library import SHIPPED_LIBRARY
from pipeline.train import FinetuneConfig
from pipeline.video_backend import quiet_ffmpeg


REQUEST = "make me a lettuce sandwich with butter"
RECIPE = "put the bread on the plate, spread butter on it, add lettuce, then close the sandwich with the top slice"
ANSWERS = {"confirm_plan": "yes", "propose": "yes", "demo_request": "sure", "more_demos": "yes",
           "assist_request": "okay"}


@dataclass
class DemoConfig:
    """What the demo runs and where it writes (everything under `output`, recreated each run)."""

    output: Path = Path("outputs/demo")
    library: Path = SHIPPED_LIBRARY
    """The pretrained skill library to start from (copied, never modified)."""
    demos: int = 5
    finetune_steps: int = FinetuneConfig.steps
    seed: int = 0
    """Scene layout of both sessions."""
    video: bool = True
    """Write each session's executed steps as a video (front camera)."""
    sessions: int = 2
    robot: dict = field(default_factory=dict)
    """Extra SimRobotConfig fields."""


def _frames_hook(frames: list[np.ndarray]):
    def on_step(skill: str, obs: dict, action: np.ndarray, info: dict) -> None:
        if "pixels" in obs:
            frames.append(np.concatenate([obs["pixels"][c] for c in ("front", "top", "wrist")], axis=1))

    return on_step


def _write_video(path: Path, frames: list[np.ndarray], fps: int = 20) -> None:
    if not frames:
        return
    tmp = path.with_name(f".partial-{path.name}")
    quiet_ffmpeg()  # after LeRobot's encoders FFmpeg would print the encoder's statistics
    iio.imwrite(tmp, np.stack(frames), plugin="pyav", fps=fps, codec="libx264")
    tmp.replace(path)


def _steps_report(log: Path) -> list[str]:
    lines = []
    for e in read_log(log):
        if e.get("event") == "exec":
            who = {"robot": f"policy + adapter '{e.get('skill')}'", "demonstration": "the user's demonstration",
                   "human": "the user", "nobody": "nobody"}.get(e.get("executor"), e.get("executor"))
            lines.append(f"    {e.get('text')!r:60s} {'success' if e.get('success') else 'FAILED'} ({who})")
    return lines


def run_demo(config: DemoConfig = DemoConfig()) -> list[Path]:
    """Two sessions (teach, then ask again); returns their JSONL logs."""
    out = Path(config.output)
    if not (Path(config.library) / "_base").is_dir():
        raise FileNotFoundError(f"no pretrained skill library at {config.library} (run `make pretrain`)")
    for sub in ("skills", "datasets", "recordings", "sessions", "memory.json"):
        target = out / sub
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
    out.mkdir(parents=True, exist_ok=True)
    library = copy_library(Path(config.library), out / "skills")
    frames: list[np.ndarray] = []
    robot = SimRobot(SimRobotConfig(library=library, datasets_dir=out / "datasets", recordings_dir=out / "recordings",
                                    seed=config.seed, finetune_steps=config.finetune_steps,
                                    on_step=_frames_hook(frames) if config.video else None, **config.robot))
    cfg = AgentConfig(memory_path=out / "memory.json", log_dir=out / "sessions", n_demos=config.demos)
    print(f"demo: robot knows {', '.join(s.name for s in robot.known_skills())}")
    logs = []
    for session in range(1, config.sessions + 1):
        frames.clear()
        t0 = time.perf_counter()
        user = ScriptedUser([REQUEST], {**ANSWERS, "steps": [RECIPE], "request": [REQUEST]},
                            cfg.scripted_turn_seconds, echo=print)
        print(f"\n=== session {session}: the user asks {REQUEST!r} ===")
        log = run_session(cfg, robot, user, tag=f"demo-session{session}")
        logs.append(log)
        metrics = log_metrics(log)
        print(f"--- session {session} done in {time.perf_counter() - t0:.0f} s: {format_metrics(metrics)}")
        print("\n".join(_steps_report(log)))
        if config.video:
            _write_video(out / f"session{session}.mp4", frames)
        from viz.output import ViewerConfig
        from viz.views import view_session

        view_session(log, None, ViewerConfig(save=str(out / f"session{session}.rrd")))
    summary = {"logs": [str(p) for p in logs], "metrics": [log_metrics(p) for p in logs]}
    (out / "summary.yaml").write_text(yaml.safe_dump(summary, sort_keys=False))
    print(f"\ndemo: {len(logs)} sessions; logs {', '.join(map(str, logs))}; videos and summary in {out}")
    return logs
