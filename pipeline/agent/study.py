"""The paper's two-phase comparison in simulation, with a scripted participant.

Phase 1: the participant requests a sandwich, teaches the recipe and helps as asked. Phase 2:
the same request again. Run for COLADA and both baselines on fresh robots (one per agent and
trial, kept across the two phases). The table has the paper's columns: sandwich SR, pretrained-
and few-shot-skill SR, interruptions, time ratio.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import yaml
from rich.console import Console
from rich.table import Table

from pipeline.agent.configuration_agent import AGENT_KINDS, AgentConfig
from pipeline.agent.metrics import session_metrics
from pipeline.agent.robot import Robot
from pipeline.agent.session import make_robot, run_session
from pipeline.agent.session_log import read_log
from pipeline.agent.users import ScriptedUser

RobotFactory = Callable[[str, int], Robot]  # (agent kind, trial) -> a fresh robot


def score_phase(events: list[dict], ground_truth: dict[str, str], pretrained: set[str]) -> dict:
    """Per-session study figures. A step is right when the human or a demonstration did it, or
    the robot ran a skill that means the step's ground-truth skill and it succeeded."""
    start = next(e for e in events if e["event"] == "session_start")
    meaning = {n: n if n in pretrained else ground_truth.get(texts[0]) for n, texts in start["skills"].items()}
    steps_ok, pre, few = [], [0, 0], [0, 0]
    for e in (e for e in events if e["event"] == "exec"):
        gt = ground_truth.get(e["text"])
        if e["executor"] == "robot":
            right = bool(e["success"]) and meaning.get(e["skill"]) == gt
            bucket = pre if gt in pretrained else few
            bucket[0] += int(right)
            bucket[1] += 1
        else:
            right = bool(e["success"]) and e["executor"] in ("human", "demonstration")
        steps_ok.append(right)
    m = session_metrics(events)
    n_steps = len(ground_truth)
    return {"sandwich": bool(m["task_success"]) and len(steps_ok) == n_steps and all(steps_ok),
            "pretrain": pre, "few_shot": few, "interruptions": m["interruptions"], "time_ratio": m["time_ratio"]}


def _rate(pairs: list[list[int]]) -> str:
    ok, n = sum(p[0] for p in pairs), sum(p[1] for p in pairs)
    return f"{100 * ok / n:.1f}% ({ok}/{n})" if n else "N/A"


def _mean(xs: list[float | None], pct: bool = False) -> str:
    xs = [x for x in xs if x is not None]
    if not xs:
        return "N/A"
    return f"{100 * sum(xs) / len(xs):.1f}%" if pct else f"{sum(xs) / len(xs):.2f}"


def study(cfg: AgentConfig, robot_factory: RobotFactory | None = None, out_dir: Path | None = None,
          console: Console | None = None) -> list[dict]:
    """Run the study; prints the table and returns one row (dict of formatted cells) per agent."""
    spec = yaml.safe_load(Path(cfg.study_file).read_text())
    out_dir = Path(out_dir or cfg.log_dir.parent / "study")
    factory = robot_factory or (lambda agent, trial: make_robot(replace(cfg, agent=agent)))
    sandwiches = list(spec["sandwiches"])
    console = console or Console()
    rows, raw = [], {}
    for agent in AGENT_KINDS:
        phases: dict[int, list[dict]] = {1: [], 2: []}
        for trial in range(cfg.study_trials):
            name = sandwiches[trial % len(sandwiches)]
            sw = spec["sandwiches"][name]
            run_dir = out_dir / agent / f"trial{trial}"
            acfg = replace(cfg, agent=agent, memory_path=run_dir / "memory.json", log_dir=run_dir)
            # Each participant starts afresh: a previous study's memory, demonstrations and datasets in
            # this folder would otherwise carry over (phase 1 remembering the recipe, few-shot skills
            # trained on 5 + 5 + ... demonstrations).
            shutil.rmtree(run_dir, ignore_errors=True)
            robot = factory(agent, trial)
            pretrained = {s.name for s in robot.known_skills() if s.origin == "pretrained"}
            for phase in (1, 2):
                answers = {**spec["answers"], "request": [sw["request"]], "steps": [sw["recipe"]]}
                user = ScriptedUser(answers=answers, seconds_per_turn=cfg.scripted_turn_seconds)
                log = run_session(acfg, robot, user, tag=f"{agent}-phase{phase}")
                phases[phase].append(score_phase(read_log(log), sw["steps"], pretrained))
            console.print(f"[dim]{agent} trial {trial} ({name}): phase 1 sandwich {phases[1][-1]['sandwich']}, "
                          f"phase 2 sandwich {phases[2][-1]['sandwich']}[/dim]")
        p1, p2 = phases[1], phases[2]
        few = [r["few_shot"] for r in p2]
        row = {
            "agent": agent,
            "p1_sandwich_sr": _rate([[int(r["sandwich"]), 1] for r in p1]),
            "p1_pretrain_sr": _rate([r["pretrain"] for r in p1]),
            "p2_sandwich_sr": _rate([[int(r["sandwich"]), 1] for r in p2]),
            "p2_few_shot_sr": _rate(few),
            "p2_pretrain_sr": _rate([r["pretrain"] for r in p2]),
            "p1_interruptions": _mean([r["interruptions"] for r in p1]),
            "p2_interruptions": _mean([r["interruptions"] for r in p2]),
            "p1_time_ratio": _mean([r["time_ratio"] for r in p1], pct=True),
            "p2_time_ratio": _mean([r["time_ratio"] for r in p2], pct=True),
        }
        rows.append(row)
        raw[agent] = phases
    table = Table(title=f"Two-phase study, {cfg.study_trials} scripted participants per agent")
    for col in ("Agent", "P1 Sandwich SR", "P1 Pre-train SR", "P2 Sandwich SR", "P2 Few-shot SR", "P2 Pre-train SR",
                "Interruptions P1/P2", "Time ratio P1/P2"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["agent"], r["p1_sandwich_sr"], r["p1_pretrain_sr"], r["p2_sandwich_sr"], r["p2_few_shot_sr"],
                      r["p2_pretrain_sr"], f"{r['p1_interruptions']} / {r['p2_interruptions']}",
                      f"{r['p1_time_ratio']} / {r['p2_time_ratio']}")
    console.print(table)
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out_dir, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump({"rows": rows, "sessions": raw}, f, indent=1)
    os.replace(tmp, out_dir / "study.json")
    console.print(f"study: {len(AGENT_KINDS)} agents x {cfg.study_trials} trials x 2 phases; table in {out_dir / 'study.json'}")
    return rows
