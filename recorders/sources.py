"""Demonstration sources behind one small interface, so a new device is one class.

A :class:`Source` gives one action per control step of a simulated episode. Operator episode controls
(stop, mark success/failure, discard, re-record, quit) come from :meth:`Source.poll_controls`.
"""

from __future__ import annotations

import abc
import enum
from typing import Any

import numpy as np


class Control(enum.Enum):
    """Episode controls an operator (or a scripted device) can send while recording."""

    STOP = "stop"  # end the episode; outcome from the env's is_success
    SUCCESS = "success"  # end the episode and mark it successful
    FAILURE = "failure"  # end the episode and mark it failed
    DISCARD = "discard"  # throw the episode away and go on with the next one
    RERECORD = "rerecord"  # throw the episode away and record it again with the same seed
    QUIT = "quit"  # end the episode (kept, outcome from the env) and end the session


class Source(abc.ABC):
    """A demonstrator for simulated episodes."""

    device: str = "unknown"  # recorded in the episode metadata

    def reset(self, kitchen: Any, skill: str, seed: int) -> None:
        """Called after the env reset, before the first :meth:`act`."""

    @abc.abstractmethod
    def act(self, observation: dict) -> np.ndarray:
        """Action (8,) float32 for the current step: joint position targets + gripper opening."""

    @property
    def ee_target(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Current Cartesian end-effector target (pos, quat wxyz), if the source has one."""
        return None

    @property
    def label(self) -> np.ndarray | None:
        """The action to record for the step :meth:`act` just gave, when it is not the one executed (a
        corrective source records its expert's action); None: record the executed action."""
        return None

    @property
    def done(self) -> bool:
        """The source has nothing more to do (e.g. the scripted plan is finished)."""
        return False

    def poll_controls(self) -> list[Control]:
        """Controls sent since the last call."""
        return []

    def close(self) -> None:
        """Release devices."""


class ScriptedExpertSource(Source):
    """The kitchen's scripted expert as a stand-in demonstrator, with optional human-like noise
    (waypoint jitter, m std) and pauses (probability of a pause before each waypoint)."""

    device = "scripted"

    def __init__(self, noise: float = 0.0, pause_probability: float = 0.0) -> None:
        self.noise, self.pause_probability = noise, pause_probability
        self._expert = None

    def reset(self, kitchen: Any, skill: str, seed: int) -> None:
        from sim.experts import make_expert

        self._expert = make_expert(skill, kitchen, seed=seed, noise=self.noise, pause_probability=self.pause_probability)

    def act(self, observation: dict) -> np.ndarray:
        return np.asarray(self._expert.act(), dtype=np.float32)

    @property
    def ee_target(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self._expert.ee_target if self._expert is not None else None

    @property
    def done(self) -> bool:
        return bool(self._expert is not None and self._expert.done)


class CorrectedPolicySource(ScriptedExpertSource):
    """DAgger's data: a learned policy drives the arm and the scripted expert labels every state it
    visits with the expert's own action at that step.

    Cloned demonstrations only show states on the demonstrator's path; a policy that drifts a centimetre
    off it meets states no demonstration labelled and keeps the offset (README, "Where it fails now").
    Recorded this way, an episode holds exactly those states, each with the action that leads back to
    the demonstrator's plan. The expert is the one the demonstrations came from, without noise: its plan
    is made from the scene at the start and timed from there, so its label for step t is where its own
    demonstration would command the arm at t. `controller` is anything with `reset(skill)` and
    `act(observation)` (e.g. `pipeline.evaluate.PolicyController`)."""

    device = "dagger"

    def __init__(self, controller: Any) -> None:
        super().__init__()
        self.controller = controller
        self._label: np.ndarray | None = None

    def reset(self, kitchen: Any, skill: str, seed: int) -> None:
        super().reset(kitchen, skill, seed)
        self.controller.reset(skill)

    def act(self, observation: dict) -> np.ndarray:
        self._label = super().act(observation)
        return np.asarray(self.controller.act(observation), dtype=np.float32)

    @property
    def label(self) -> np.ndarray | None:
        return self._label
