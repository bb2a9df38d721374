"""Calibrate the skill-lookup decision rule per encoder on the shipped paraphrase set.

Protocol (open set, as the agent meets it): for each skill in turn the library holds all other
skills, so that skill's paraphrases must be answered "unknown" (the case that matters: asked to
slice cheese with only place_cheese known); one more fold holds the full library. Requests in
`unknown` are never in the library. A decision is correct when it names the right skill, or
says unknown when the skill is not in the library.

precision = correct matches / matches (a wrong match executes the wrong skill);
recall    = correct matches / requests whose skill is in the library.
The rule is fitted on the calibration split (maximum correct - 5 x wrong matches: a wrong
execution costs five unneeded questions) and reported on the held-out test split.

Usage: python -m pipeline.agent.calibration [--encoder minilm] [--write]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from pipeline.agent.configuration_agent import DATA_DIR, EncoderConfig
from pipeline.agent.encoders import TextEncoder, make_encoder
from pipeline.agent.skill_lookup import DecisionRule, Lexicon, LibrarySkill, SkillMatcher

THRESHOLDS = np.round(np.arange(0.30, 0.99, 0.01), 2)
MARGINS = (0.0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.15)


@dataclass(frozen=True)
class Strategy:
    name: str
    phrasing_set: bool  # description + name + aliases, vs description only
    verb_check: bool
    object_check: bool
    use_margin: bool


STRATEGIES = (
    Strategy("cosine (description only)", False, False, False, False),
    Strategy("cosine + margin", False, False, False, True),
    Strategy("phrasing set", True, False, False, False),
    Strategy("phrasing set + verb", True, True, False, False),
    Strategy("phrasing set + verb + object", True, True, True, False),
    Strategy("phrasing set + verb + object + margin", True, True, True, True),
)
DEFAULT_STRATEGY = STRATEGIES[-1]


def load_paraphrases(path: Path = DATA_DIR / "paraphrases.yaml") -> dict[str, list[tuple[str, str | None]]]:
    """{"calib": [(text, skill or None)], "test": [...]}: even entries calibrate, odd ones test."""
    data = yaml.safe_load(Path(path).read_text())
    out: dict[str, list[tuple[str, str | None]]] = {"calib": [], "test": []}
    groups = [(name, texts) for name, texts in data["skills"].items()] + [(None, data["unknown"])]
    for skill, texts in groups:
        for i, t in enumerate(texts):
            out["calib" if i % 2 == 0 else "test"].append((t, skill))
    return out


def load_library(path: Path, phrasing_set: bool = True) -> list[LibrarySkill]:
    data = yaml.safe_load(Path(path).read_text())["skills"]
    return [
        LibrarySkill(n, d["description"], phrasings=list(d.get("aliases", [])) if phrasing_set else [],
                     include_name=phrasing_set)
        for n, d in data.items()
    ]


def _candidates(encoder: TextEncoder, strategy: Strategy, queries, skills_file: Path, lexicon: Lexicon,
                cache: dict | None = None):
    """Per (fold, query): gt-in-library skill or None, best eligible name, best and second score."""
    library = load_library(skills_file, strategy.phrasing_set)
    rule = DecisionRule(threshold=0.0, verb_check=strategy.verb_check, object_check=strategy.object_check)
    matcher = SkillMatcher(encoder, rule, lexicon, cache)
    matcher.prime([t for t, _ in queries])
    rows = []
    folds = [None] + [s.name for s in library]
    for held_out in folds:
        matcher.set_skills([s for s in library if s.name != held_out])
        for text, skill in queries:
            r = matcher.lookup(text)
            gt = skill if skill is not None and skill != held_out else None
            rows.append((gt, r.best, r.score, r.second_score, held_out, skill, text))
    return rows


def _evaluate(rows, threshold: float, margin: float) -> dict:
    n_known = sum(1 for r in rows if r[0] is not None)
    n_unknown = len(rows) - n_known
    accepted = [r for r in rows if r[1] is not None and r[2] >= threshold and r[2] - r[3] >= margin]
    correct = sum(1 for r in accepted if r[1] == r[0])
    wrong_on_unknown = sum(1 for r in accepted if r[0] is None)
    return {
        "precision": correct / len(accepted) if accepted else 1.0,
        "recall": correct / n_known if n_known else 0.0,
        "matches": len(accepted), "correct": correct, "wrong": len(accepted) - correct,
        "false_accept_unknown": wrong_on_unknown / n_unknown if n_unknown else 0.0,
        "n_known": n_known, "n_unknown": n_unknown,
        "cheese_confusions": sum(1 for r in accepted if r[1] != r[0] and {r[1], r[5]} == {"place_cheese", "slice_cheese"}),
    }


def fit(rows, strategy: Strategy, wrong_cost: float) -> tuple[float, float]:
    """Threshold and margin maximising correct matches - wrong_cost x wrong matches (a wrong
    execution costs `wrong_cost` times an unnecessary question); ties go to the stricter rule."""
    best_key, best = None, (float(THRESHOLDS[-1]), 0.0)
    for m in (MARGINS if strategy.use_margin else (0.0,)):
        for t in THRESHOLDS:
            e = _evaluate(rows, float(t), m)
            key = (e["correct"] - wrong_cost * e["wrong"], t, m)
            if best_key is None or key > best_key:
                best_key, best = key, (float(t), float(m))
    return best


def calibrate(encoder: TextEncoder, wrong_cost: float = 5.0,
              skills_file: Path = DATA_DIR / "default_skills.yaml",
              lexicon_file: Path = DATA_DIR / "lexicon.yaml",
              paraphrases_file: Path = DATA_DIR / "paraphrases.yaml") -> list[dict]:
    """Fit and evaluate every strategy; one dict per strategy with calib and test figures."""
    splits = load_paraphrases(paraphrases_file)
    lexicon = Lexicon(lexicon_file)
    report, cache = [], {}
    for s in STRATEGIES:
        calib = _candidates(encoder, s, splits["calib"], skills_file, lexicon, cache)
        test = _candidates(encoder, s, splits["test"], skills_file, lexicon, cache)
        t, m = fit(calib, s, wrong_cost)
        report.append({"strategy": s.name, "threshold": t, "margin": m, "verb_check": s.verb_check, "object_check": s.object_check,
                       "calib": _evaluate(calib, t, m), "test": _evaluate(test, t, m)})
    # Raw cosine held to the default rule's threshold: what the guards prevent at equal recall level.
    raw, t = STRATEGIES[0], report[-1]["threshold"]
    calib = _candidates(encoder, raw, splits["calib"], skills_file, lexicon, cache)
    test = _candidates(encoder, raw, splits["test"], skills_file, lexicon, cache)
    report.append({"strategy": f"cosine at threshold {t:.2f} (reference)", "threshold": t, "margin": 0.0,
                   "verb_check": False, "object_check": False, "calib": _evaluate(calib, t, 0.0), "test": _evaluate(test, t, 0.0)})
    return report


def format_report(report: list[dict], encoder_name: str) -> str:
    lines = [f"skill-lookup calibration, encoder={encoder_name} (fit on calib split, figures on test split)",
             f"{'strategy':38s} {'thr':>5s} {'margin':>6s} | {'P_cal':>5s} {'R_cal':>5s} | {'P_test':>6s} {'R_test':>6s} {'wrong':>5s} {'FA_unk':>6s} {'cheese':>6s}"]
    for r in report:
        c, t = r["calib"], r["test"]
        lines.append(f"{r['strategy']:38s} {r['threshold']:5.2f} {r['margin']:6.2f} | {c['precision']:5.2f} {c['recall']:5.2f} | "
                     f"{t['precision']:6.2f} {t['recall']:6.2f} {t['wrong']:5d} {t['false_accept_unknown']:6.2f} {t['cheese_confusions']:6d}")
    return "\n".join(lines)


def write_thresholds(report: list[dict], encoder_name: str, path: Path = DATA_DIR / "thresholds.yaml") -> None:
    """Store the default strategy's rule for `encoder_name` (atomic replace; other encoders kept)."""
    data = yaml.safe_load(path.read_text()) if path.exists() else {}
    r = next(x for x in report if x["strategy"] == DEFAULT_STRATEGY.name)
    data[encoder_name] = {
        "threshold": r["threshold"], "margin": r["margin"], "verb_check": r["verb_check"], "object_check": r["object_check"],
        "calibration": {"strategy": r["strategy"],
                        "test_precision": round(r["test"]["precision"], 3), "test_recall": round(r["test"]["recall"], 3),
                        "calib_precision": round(r["calib"]["precision"], 3), "calib_recall": round(r["calib"]["recall"], 3)},
    }
    header = "# Skill-lookup decision rule per text encoder; written by `python -m pipeline.agent.calibration --write`.\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(header + yaml.safe_dump(data, sort_keys=False))
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--encoder", default="minilm", choices=["minilm", "clip"])
    ap.add_argument("--clip-model", default=EncoderConfig.clip_model)
    ap.add_argument("--wrong-cost", type=float, default=5.0, help="cost of a wrong match, in unneeded questions")
    ap.add_argument("--write", action="store_true", help="store the rule in data/thresholds.yaml")
    args = ap.parse_args(argv)
    enc = make_encoder(EncoderConfig(name=args.encoder, clip_model=args.clip_model))
    report = calibrate(enc, args.wrong_cost)
    print(format_report(report, args.encoder))
    if args.write:
        write_thresholds(report, args.encoder)
        print(f"wrote {DATA_DIR / 'thresholds.yaml'} [{args.encoder}]")


if __name__ == "__main__":
    main()
