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
