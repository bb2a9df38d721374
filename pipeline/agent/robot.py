"""The robot as the dialogue agent sees it: a small Protocol the lead implements over the sim,
recorders, convert, train and skill-library stages.

The agent never imports those stages; it talks to any object with these methods, so the same
state machine drives the MuJoCo kitchen, a real arm, or a test double.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol, runtime_checkable

SkillOrigin = Literal["pretrained", "learned"]


@dataclass(frozen=True)
class SkillEntry:
    """A skill the robot can execute: its library name and its linguistic description."""

    name: str
    description: str
    origin: SkillOrigin = "pretrained"


@dataclass(frozen=True)
class DemoResult:
    """Outcome of a demonstration round: how many episodes passed their success check."""

    n_ok: int
    n_requested: int
    paths: list[Path] = field(default_factory=list)  # the successful episodes (one MCAP each)
    seconds: float = 0.0  # human time spent demonstrating (sim time in simulation)
    error: str = ""
    step_done: bool | None = None
    """Whether the step asked for is done in the task's scene after the round (a robot that records a
    demonstration there checks it); None: it cannot tell, and a successful demonstration is taken to
    have done it."""


@dataclass(frozen=True)
class TrainResult:
    """Outcome of fine-tuning an adapter for a new skill and registering it in the library."""

    ok: bool
    seconds: float = 0.0
    error: str = ""
    losses: list[float] = field(default_factory=list)  # training loss per step (the session view plots it)


@dataclass(frozen=True)
class ExecResult:
    """Outcome of running one skill (by the policy, or by the human when asked for help)."""

    success: bool
    seconds: float = 0.0
    error: str = ""
    recording: Path | None = None  # the run as an MCAP episode, when the robot records it


@runtime_checkable
class Robot(Protocol):
    """What the dialogue agent needs from the robot side.

    Implementations report durations in `seconds` (sim time in simulation, wall time on hardware);
    the agent's time metrics use these figures, not its own clock.
    """

    def known_skills(self) -> list[SkillEntry]:
        """Skills in the robot's skill library now (pretrained ones and those learned so far)."""
        ...

    def reset_scene(self, task: str) -> None:
        """Set the scene up for `task` (a recipe name, may be one the robot has never seen)."""
        ...

    def execute(self, skill_name: str) -> ExecResult:
        """Run the library skill `skill_name` on the current scene; success from its own check."""
        ...

    def record_demos(self, skill_name: str, description: str, n: int) -> DemoResult:
        """Record `n` demonstrations of a new skill (teleop device, or a scripted demonstrator
        standing in for the user, which resolves `description` to what it demonstrates).

        Each demonstration starts from the current scene state; the scene is left as the last
        successful demonstration left it, so the step it was asked for is done.
        """
        ...

    def learn_skill(self, skill_name: str, description: str, demos: list[Path]) -> TrainResult:
        """Convert `demos`, fine-tune an adapter and register `skill_name` in the skill library."""
        ...

    def human_perform(self, description: str) -> ExecResult:
        """The user does the step `description` themselves (what the inverse-semantics agent asks)."""
        ...

    def task_success(self, task: str) -> bool | None:
        """Whether the scene satisfies `task`'s goal; None when the robot cannot judge this task."""
        ...
