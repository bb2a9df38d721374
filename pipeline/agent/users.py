"""The user side of a session: a person at the terminal, or a script.

Speech hook: `TerminalUser(listen=..., speak=...)` takes any `() -> str` speech-to-text callable
and any `(text) -> None` text-to-speech callable (config `speech_in` / `speech_out` name them as
"module:callable"); without them it reads and prints text.
"""

from __future__ import annotations

import importlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import yaml

# What the agent is asking for, so a scripted user can answer by kind.
KINDS = ("request", "steps", "confirm_plan", "propose", "demo_request", "more_demos", "assist_request")


@dataclass(frozen=True)
class Reply:
    text: str
    seconds: float  # human time this answer took


class User(Protocol):
    def tell(self, text: str) -> None: ...

    def ask(self, prompt: str, kind: str) -> Reply | None:
        """The user's answer to `prompt`, or None when the user is gone (end of input/script)."""
        ...


def load_callable(spec: str) -> Callable:
    """'package.module:function' -> the function (clear error naming the spec)."""
    module, _, attr = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as e:
        raise ValueError(f"'{spec}': cannot load this callable ({e}); expected 'package.module:callable'") from e


class TerminalUser:
    def __init__(self, listen: Callable[[], str] | None = None, speak: Callable[[str], None] | None = None,
                 out: Callable[[str], None] = print) -> None:
        self.listen, self.speak, self.out = listen, speak, out

    def tell(self, text: str) -> None:
        self.out(f"robot> {text}")
        if self.speak:
            self.speak(text)

    def ask(self, prompt: str, kind: str) -> Reply | None:
        self.tell(prompt)
        t0 = time.monotonic()
        try:
            text = self.listen() if self.listen else input("you> ")
        except EOFError:
            return None
        return Reply(text, time.monotonic() - t0)


class ScriptedUser:
    """Answers from a script: `turns` (one line per question, in order) and/or `answers` (by the
    question's kind; a string answers every time, a list is used up in order). Turns go first.
    When the script has no answer the user is gone and the session ends."""

    def __init__(self, turns: list[str] | None = None, answers: dict[str, str | list[str]] | None = None,
                 seconds_per_turn: float = 5.0, echo: Callable[[str], None] | None = None) -> None:
        self.turns = list(turns or [])
        self.answers = {k: (list(v) if isinstance(v, list) else v) for k, v in (answers or {}).items()}
        bad = set(self.answers) - set(KINDS)
        if bad:
            raise ValueError(f"scripted user: unknown question kinds {sorted(bad)}; known: {list(KINDS)}")
        self.seconds_per_turn, self.echo = seconds_per_turn, echo
        self.transcript: list[tuple[str, str]] = []

    def tell(self, text: str) -> None:
        self.transcript.append(("robot", text))
        if self.echo:
            self.echo(f"robot> {text}")

    def ask(self, prompt: str, kind: str) -> Reply | None:
        self.tell(prompt)
        if self.turns:
            text = self.turns.pop(0)
        else:
            a = self.answers.get(kind)
            if isinstance(a, list):
                if not a:
                    return None
                text = a.pop(0)
            elif a is None:
                return None
            else:
                text = a
        self.transcript.append(("user", text))
        if self.echo:
            self.echo(f"you> {text}")
        return Reply(text, self.seconds_per_turn)


def load_script(path: Path, seconds_per_turn: float = 5.0, echo: Callable[[str], None] | None = None) -> ScriptedUser:
    """Read a script file (YAML or JSON): a list of lines, or {turns: [...], answers: {kind: ...}}."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) if path.suffix in {".yaml", ".yml"} else json.loads(path.read_text())
    except FileNotFoundError as e:
        raise ValueError(f"script {path}: file not found") from e
    except (yaml.YAMLError, json.JSONDecodeError) as e:
        raise ValueError(f"script {path}: not valid {'YAML' if path.suffix in {'.yaml', '.yml'} else 'JSON'} ({e})") from e
    if isinstance(data, list):
        data = {"turns": data}
    if not isinstance(data, dict) or not set(data) <= {"turns", "answers"}:
        raise ValueError(f"script {path}: expected a list of lines or a mapping with 'turns' and/or 'answers'")
    turns = [str(t) if t is not None else "" for t in data.get("turns") or []]
    return ScriptedUser(turns, data.get("answers") or {}, seconds_per_turn, echo)
