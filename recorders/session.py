"""Recording sessions: episodes of one skill from one source into ``recordings/<skill>/episode_NNNNNN.mcap``.

Episode controls: start/stop (:meth:`RecordingSession.record_episode`), discard and re-record (operator
controls or :meth:`RecordingSession.discard`), mark success/failure (controls while recording, or
:meth:`RecordingSession.mark` afterwards), resume a session (numbering and seeds continue after the
files already in the folder, so new episodes append to the skill).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from recorders.mcap_rewrite import is_complete, rewrite
from recorders.mcap_writer import META_OUTCOME, EpisodeInfo, EpisodeWriter, ImageFormat
from recorders.sources import Control, ScriptedExpertSource, Source

EPISODE_FILE = re.compile(r"^episode_(\d{6})\.mcap$")
SKILL_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
ENV_ID = "colada/Kitchen-v0"


def check_skill(skill: str) -> str:
    if not isinstance(skill, str) or not SKILL_NAME.match(skill):
        raise ValueError(f"invalid skill name {skill!r}: use 1-64 letters, digits, '_' or '-' (no path characters)")
    return skill


@dataclass
class EpisodeResult:
    path: Path | None  # None when discarded
    index: int
    seed: int
    success: bool | None
    steps: int
    seconds: float  # wall time
    control: Control | None = None  # the control that ended it, if any
    write_seconds: float = 0.0  # wall time spent writing MCAP

    def line(self) -> str:
        outcome = {True: "success", False: "failure", None: "unknown"}[self.success]
        where = self.path.name if self.path else "discarded"
        how = f" ({self.control.value})" if self.control else ""
        return f"episode {self.index:3d}  seed {self.seed:5d}  {outcome:8s} {self.steps:4d} steps  {self.seconds:5.1f} s  {where}{how}"


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


class RecordingSession:
    """Records episodes of ``skill`` into ``out_dir`` (default ``recordings/<skill>``), resuming numbering."""

    def __init__(
        self,
        skill: str,
        out_dir: str | Path | None = None,
        *,
        image_size: tuple[int, int] = (96, 96),
        image_format: ImageFormat = "raw",
        operator: str = "",
        env: Any = None,
        post_success_s: float = 1.0,
    ) -> None:
        self.skill = check_skill(skill)
        # Recording goes on this long after the success check first passes (or until the source is
        # done): cut at that first frame, a pick-and-place demo would end as the fingers start to open,
        # and a policy cloned from it would barely see the release (it stalls holding the item). As in
        # LeRobot's own sim datasets, the demonstrator's motion is recorded to its end.
        self.post_success_s = post_success_s
        self.out_dir = Path(out_dir) if out_dir is not None else Path("recordings") / skill
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.image_format, self.operator = image_format, operator
        if env is None:
            import gymnasium as gym

            import sim  # noqa: F401 - registers colada/Kitchen-v0

            env = gym.make(ENV_ID, skill=skill, obs_type="pixels_agent_pos", image_size=tuple(image_size))
        self.env = env
        self.kitchen = env.unwrapped.kitchen
        self.truncated_files = [p for p in self.existing() if not is_complete(p)]
        for p in self.truncated_files:
            print(f"warning: {p} is truncated (recorder killed?): run `colada recover {p}`")

    def existing(self) -> list[Path]:
        """Episode files already in the folder, in index order."""
        return sorted(p for p in self.out_dir.iterdir() if EPISODE_FILE.match(p.name))

    def next_index(self) -> int:
        found = [int(EPISODE_FILE.match(p.name).group(1)) for p in self.existing()]
        return max(found) + 1 if found else 0

    def record_episode(
        self, source: Source, seed: int | None = None, max_steps: int | None = None, notes: str = ""
    ) -> EpisodeResult:
        """Record one episode (re-recording it while the operator asks to); returns its result."""
        index = self.next_index()
        seed = index if seed is None else seed
        while True:
            result = self._run(source, index, seed, max_steps, notes)
            if result.control is not Control.RERECORD:
                return result
            print(f"episode {index:3d}  re-recording (seed {seed})")

    def _run(self, source: Source, index: int, seed: int, max_steps: int | None, notes: str) -> EpisodeResult:
        t_wall = time.perf_counter()
        k = self.kitchen
        obs, info = self.env.reset(seed=seed)
        source.reset(k, self.skill, seed)
        from sim.skills import SKILLS

        skill = SKILLS.get(self.skill)
        max_steps = max_steps or (skill.max_steps if skill else 300)
        ep_info = EpisodeInfo(
            skill=self.skill, task=skill.description if skill else self.skill, fps=int(k.fps),
            joint_names=list(k.joint_names), camera_names=list(obs.get("pixels", {})), device=source.device,
            seed=seed, operator=self.operator, notes=notes, clock="sim",
        )
        path = self.out_dir / f"episode_{index:06d}.mcap"
        writer = EpisodeWriter(path, ep_info, image_format=self.image_format,
                               scene=("scene.xml", "application/xml", k.model_xml.encode()))
        control: Control | None = None
        success = bool(info.get("is_success", False))
        try:
            self._log_obs(writer, obs)
            after_success = round(self.post_success_s * k.fps)
            succeeded_at: int | None = None
            for step in range(max_steps):
                controls = source.poll_controls()
                if controls:
                    control = controls[0]
                    break
                action = source.act(obs)
                label = source.label
                writer.log_action(_ns(k.time), action if label is None else label, source.ee_target)
                obs, _, terminated, truncated, info = self.env.step(action)
                self._log_obs(writer, obs)
                success = bool(info.get("is_success", False))  # the outcome is the final state's
                if terminated and succeeded_at is None:
                    succeeded_at = step
                if truncated or source.done or (succeeded_at is not None and step - succeeded_at >= after_success):
                    break
        except BaseException:
            writer.close(success=None, notes="recording raised")
            raise
        steps, written = writer.steps, writer.write_seconds
        if control in (Control.DISCARD, Control.RERECORD):
            writer.discard()
            return EpisodeResult(None, index, seed, None, steps, time.perf_counter() - t_wall, control, written)
        if control is Control.SUCCESS:
            success = True
        elif control is Control.FAILURE:
            success = False
        writer.close(success=success, notes=notes, ended_by=control.value if control else "env")
        return EpisodeResult(path, index, seed, success, steps, time.perf_counter() - t_wall, control, written)

    def _log_obs(self, writer: EpisodeWriter, obs: dict) -> None:
        k = self.kitchen
        writer.log_observation(_ns(k.time), obs["agent_pos"], obs.get("pixels"), obs.get("environment_state"),
                               k.ee_pose())

    def discard(self, path: str | Path) -> None:
        """Delete a recorded episode."""
        Path(path).unlink()

    def mark(self, path: str | Path, success: bool, notes: str = "") -> None:
        """Set the outcome of a closed episode (rewrites its ``colada.outcome`` metadata)."""
        rewrite(path, path, replace_metadata={META_OUTCOME: {"success": str(bool(success)).lower(), "notes": notes,
                                                            "marked": "true"}})

    def close(self) -> None:
        self.env.close()


def make_source(device: str, noise: float = 0.0, pause_probability: float = 0.0) -> Source:
    """``scripted`` (the skill's expert) or a teleop device name (keyboard, spacemouse, gamepad)."""
    if device == "scripted":
        return ScriptedExpertSource(noise=noise, pause_probability=pause_probability)
    from recorders.teleop import DEVICES, TeleopSource

    if device not in DEVICES:
        raise ValueError(f"unknown device {device!r}: use scripted, {', '.join(DEVICES)}")
    return TeleopSource(DEVICES[device]())


def record(
    skill: str,
    n: int,
    device: str | Source = "scripted",
    out_dir: str | Path | None = None,
    *,
    seed: int | None = None,
    noise: float = 0.0,
    pause_probability: float = 0.0,
    image_size: tuple[int, int] = (96, 96),
    image_format: ImageFormat = "raw",
    max_steps: int | None = None,
    operator: str = "",
    notes: str = "",
    env: Any = None,
) -> list[EpisodeResult]:
    """Record ``n`` kept episodes of ``skill`` (default folder ``recordings/<skill>``, appending).

    Seeds default to the episode index, so a resumed session continues with fresh scenes. Prints one
    line per episode with its outcome, then a summary line. ``env``: the kitchen to record in (default: one
    rendering every camera at ``image_size``; a state-only one records no camera).
    """
    session = RecordingSession(skill, out_dir, image_size=image_size, image_format=image_format, operator=operator,
                               env=env)
    source = make_source(device, noise, pause_probability) if isinstance(device, str) else device
    results: list[EpisodeResult] = []
    try:
        kept = 0
        while kept < n:
            episode_seed = None if seed is None else seed + len(results)
            result = session.record_episode(source, seed=episode_seed, max_steps=max_steps, notes=notes)
            results.append(result)
            print(f"{skill}  {result.line()}", flush=True)
            kept += result.path is not None
            if result.control is Control.QUIT:
                break
    finally:
        source.close()
        session.close()
    ok = sum(r.success is True for r in results if r.path)
    print(f"recorded {kept} episode(s) of {skill} into {session.out_dir}: {ok} successful, "
          f"{len(results) - kept} discarded")
    return results
