"""Task knowledge that outlives a session: recipes, learned skills and confirmed phrasings.

One small JSON file, replaced atomically (temp file in the same folder, then rename), so a crash
never leaves it half-written.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

VERSION = 1


def task_key(task: str) -> str:
    """Normalised recipe name: 'A Veggie Sandwich!' and 'veggie sandwich' are the same task."""
    ws = re.findall(r"[a-z']+", task.lower())
    return " ".join(w for w in ws if w not in {"a", "an", "the", "me", "some", "please", "my"})


@dataclass
class LearnedSkill:
    description: str
    demos: list[str] = field(default_factory=list)


@dataclass
class AgentMemory:
    path: Path
    recipes: dict[str, list[str]] = field(default_factory=dict)
    learned_skills: dict[str, LearnedSkill] = field(default_factory=dict)
    phrasings: dict[str, list[str]] = field(default_factory=dict)  # skill name -> user phrasings

    @classmethod
    def load(cls, path: Path) -> AgentMemory:
        path = Path(path)
        if not path.exists():
            return cls(path)
        try:
            data = json.loads(path.read_text())
            if data.get("version") != VERSION:
                raise ValueError(f"version {data.get('version')!r}, expected {VERSION}")
            return cls(path, recipes={k: list(v) for k, v in data["recipes"].items()},
                       learned_skills={k: LearnedSkill(**v) for k, v in data["learned_skills"].items()},
                       phrasings={k: list(v) for k, v in data["phrasings"].items()})
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"agent memory {path}: unreadable ({e}); move it away to start afresh") from e

    def recipe(self, task: str) -> list[str] | None:
        return self.recipes.get(task_key(task))

    def remember_recipe(self, task: str, steps: list[str]) -> None:
        self.recipes[task_key(task)] = list(steps)

    def remember_skill(self, name: str, description: str, demos: list[str]) -> None:
        self.learned_skills[name] = LearnedSkill(description, list(demos))

    def remember_phrasing(self, skill: str, text: str) -> None:
        if text not in self.phrasings.setdefault(skill, []):
            self.phrasings[skill].append(text)

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = {"version": VERSION, "recipes": self.recipes, "phrasings": self.phrasings,
                "learned_skills": {k: asdict(v) for k, v in self.learned_skills.items()}}
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=self.path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(data, f, indent=1)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
