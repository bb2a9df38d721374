"""Skill lookup: which library skill (if any) a step of the plan asks for.

Each skill is represented by a set of texts (its description, its name as words, aliases and
phrasings users confirmed for it); a request's score against a skill is the best cosine over
that set. Raw cosine confuses skills that share words ("put a slice of cheese on the bread" vs
"slice the cheese": 0.83 with MiniLM), and executing the wrong skill is worse than asking, so
three guards sit on top of the threshold:

- verb check: the request's head verb is mapped to an action class (data/lexicon.yaml); a skill
  whose own head verbs all belong to other classes is vetoed for this request;
- object check: the request's first object word must be the first object word of one of the
  skill's texts ("place cheese on the bread" is about cheese, not bread);
- margin: the best eligible skill must beat the second by `margin`, else the agent asks.

Thresholds are per encoder (data/thresholds.yaml, fitted by pipeline.agent.calibration).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from pipeline.agent.encoders import TextEncoder

_WORD = re.compile(r"[a-z']+")


def words(text: str) -> list[str]:
    return _WORD.findall(text.lower())


@dataclass(frozen=True)
class DecisionRule:
    threshold: float
    margin: float = 0.0
    verb_check: bool = True
    object_check: bool = True


@dataclass
class LibrarySkill:
    name: str
    description: str
    origin: str = "pretrained"
    phrasings: list[str] = field(default_factory=list)
    include_name: bool = True  # the name as words ("place cheese") is one of the texts

    def texts(self) -> list[str]:
        name = [self.name.replace("_", " ")] if self.include_name else []
        return list(dict.fromkeys([self.description, *name, *self.phrasings]))


@dataclass(frozen=True)
class LookupResult:
    query: str
    best: str | None  # best eligible skill (None when the library is empty or all are vetoed)
    score: float
    second: str | None
    second_score: float
    closest: str | None  # best skill ignoring vetoes (what the inarticulate agent runs)
    closest_score: float
    verb_class: str | None
    object_word: str | None
    vetoed: tuple[str, ...]
    scores: dict[str, float]
    match: bool
    reason: str  # why it matched or not, in words the agent can say

    def to_log(self) -> dict:
        r4 = lambda x: round(float(x), 4)  # noqa: E731
        return {
            "query": self.query, "best": self.best, "score": r4(self.score), "second": self.second,
            "second_score": r4(self.second_score), "closest": self.closest,
            "closest_score": r4(self.closest_score), "verb_class": self.verb_class,
            "object_word": self.object_word, "vetoed": list(self.vetoed),
            "scores": {k: r4(v) for k, v in self.scores.items()}, "match": self.match, "reason": self.reason,
        }


class Lexicon:
    """Head verbs, action classes and object words (data/lexicon.yaml)."""

    def __init__(self, path: Path) -> None:
        data = yaml.safe_load(Path(path).read_text())
        self.politeness = set(data["politeness"])
        self.verb_to_class = {v: c for c, verbs in data["classes"].items() for v in verbs}
        self.non_objects = set(data["function_words"]) | set(data["unit_words"]) | self.politeness

    def head_verb(self, text: str) -> str | None:
        return next((w for w in words(text) if w not in self.politeness), None)

    def verb_class(self, text: str) -> str | None:
        head = self.head_verb(text)
        return self.verb_to_class.get(head) if head else None

    def object_word(self, text: str, vocabulary: set[str]) -> str | None:
        """First word after the head verb (from the start when the head is no known verb, as in
        "bread on the plate") that names an object the library knows about."""
        ws = [w for w in words(text) if w not in self.politeness]
        if ws and ws[0] in self.verb_to_class:
            ws = ws[1:]
        return next((w for w in ws if w in vocabulary and w not in self.non_objects), None)


class SkillMatcher:
    """Scores requests against the skill library and applies the decision rule."""

    def __init__(self, encoder: TextEncoder, rule: DecisionRule, lexicon: Lexicon,
                 cache: dict[str, np.ndarray] | None = None) -> None:
        self.encoder, self.rule, self.lexicon = encoder, rule, lexicon
        self.skills: dict[str, LibrarySkill] = {}
        self._cache = {} if cache is None else cache  # text -> embedding, shareable between matchers

    def set_skills(self, skills: list[LibrarySkill]) -> None:
        self.skills = {s.name: s for s in skills}
        self.prime([t for s in skills for t in s.texts()])

    def prime(self, texts: list[str]) -> None:
        """Embed `texts` in one batch (one call per text is several times slower)."""
        self._embed(list(texts))

    def add_skill(self, skill: LibrarySkill) -> None:
        self.skills[skill.name] = skill

    def add_phrasing(self, name: str, text: str) -> None:
        skill = self.skills[name]
        if text not in skill.texts():
            skill.phrasings.append(text)

    def _embed(self, texts: list[str]) -> np.ndarray:
        todo = [t for t in dict.fromkeys(texts) if t not in self._cache]
        if todo:
            for t, e in zip(todo, self.encoder.encode(todo)):
                self._cache[t] = e
        return np.stack([self._cache[t] for t in texts])

    def _vetoes(self, query: str) -> tuple[str | None, str | None, tuple[str, ...]]:
        lex, rule = self.lexicon, self.rule
        vocabulary = {w for s in self.skills.values() for t in s.texts() for w in words(t)}
        qclass = lex.verb_class(query) if rule.verb_check else None
        qobj = lex.object_word(query, vocabulary) if rule.object_check else None
        vetoed = []
        for n, s in self.skills.items():
            classes = {c for t in s.texts() if (c := lex.verb_class(t))}
            objects = {o for t in s.texts() if (o := lex.object_word(t, vocabulary))}
            if (qclass and classes and qclass not in classes) or (qobj and objects and qobj not in objects):
                vetoed.append(n)
        return qclass, qobj, tuple(vetoed)

    def lookup(self, query: str) -> LookupResult:
        query = query.strip()
        names = list(self.skills)
        if not names:
            return LookupResult(query, None, 0.0, None, 0.0, None, 0.0, None, None, (), {}, False,
                                "my skill library is empty")
        q = self._embed([query])[0]
        scores = {n: float(np.max(self._embed(self.skills[n].texts()) @ q)) for n in names}
        qclass, qobj, vetoed = self._vetoes(query)
        eligible = sorted((n for n in names if n not in vetoed), key=lambda n: -scores[n])
        closest = max(names, key=lambda n: scores[n])
        best = eligible[0] if eligible else None
        second = eligible[1] if len(eligible) > 1 else None
        s1 = scores[best] if best else 0.0
        s2 = scores[second] if second else 0.0
        r = self.rule
        if best is None:
            match, reason = False, "none of my skills does that"
        elif s1 < r.threshold:
            match = False
            reason = f"my closest skill is '{best}' at similarity {s1:.2f}, below my threshold {r.threshold:.2f}"
        elif s1 - s2 < r.margin:
            match = False
            reason = f"'{best}' ({s1:.2f}) and '{second}' ({s2:.2f}) are both close, and I cannot tell which you mean"
        else:
            match, reason = True, f"'{best}' matches at similarity {s1:.2f}"
        if closest in vetoed and not match:
            reason += f" ('{closest}' sounds similar, {scores[closest]:.2f}, but does something else)"
        return LookupResult(query, best, s1, second, s2, closest, scores[closest], qclass, qobj, vetoed,
                            scores, match, reason)


def load_rule(thresholds_file: Path, encoder_name: str, threshold: float | None = None,
              margin: float | None = None, verb_check: bool | None = None,
              object_check: bool | None = None) -> DecisionRule:
    """The calibrated rule for `encoder_name`, with any explicit overrides applied."""
    data = yaml.safe_load(Path(thresholds_file).read_text()) if Path(thresholds_file).exists() else {}
    entry = (data or {}).get(encoder_name)
    if entry is None and threshold is None:
        raise ValueError(f"{thresholds_file}: no calibrated threshold for encoder '{encoder_name}'; run "
                         f"`python -m pipeline.agent.calibration --encoder {encoder_name} --write` or set lookup.threshold")
    entry = entry or {}
    pick = lambda given, key, default: entry.get(key, default) if given is None else given  # noqa: E731
    return DecisionRule(threshold=float(pick(threshold, "threshold", 0.0)), margin=float(pick(margin, "margin", 0.0)),
                        verb_check=bool(pick(verb_check, "verb_check", True)),
                        object_check=bool(pick(object_check, "object_check", True)))
