"""The paper's objective measures, computed from a session log.

- task success: the robot's judgment of the task (or, when it cannot judge, every step done);
- per-skill success: executions by the robot's policies, per skill and per origin
  (pretrained / learned = few-shot);
- interruptions: questions the agent asked after the plan was agreed;
- human time: the user's answers plus demonstrating plus doing steps for the robot;
- autonomous time: the robot executing skills; time ratio = autonomous / (autonomous + human),
  the paper's share of time the user can spend on other work. Training runs unattended and is
  reported apart.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from pipeline.agent.session_log import read_log


def session_metrics(events: list[dict]) -> dict:
    per_skill: dict[str, dict] = defaultdict(lambda: {"ok": 0, "n": 0, "origin": None})
    human = autonomous = training = 0.0
    for e in events:
        if e["event"] == "utterance":
            human += e.get("seconds", 0.0)
        elif e["event"] == "stage_end":
            s = e.get("seconds", 0.0)
            if e["stage"] in ("demo", "assist"):
                human += s
            elif e["stage"] == "execute":
                autonomous += s
            elif e["stage"] == "train":
                training += s
        elif e["event"] == "exec" and e.get("executor") == "robot":
            p = per_skill[e["skill"]]
            p["n"] += 1
            p["ok"] += int(bool(e["success"]))
            p["origin"] = e.get("origin")
    results = [e for e in events if e["event"] == "task_result"]
    total = human + autonomous
    return {
        "task": results[-1]["task"] if results else None,
        "task_success": results[-1]["success"] if results else None,
        "per_skill": dict(per_skill),
        "interruptions": sum(1 for e in events if e["event"] == "say" and e.get("ask") and e.get("interrupt")),
        "human_seconds": round(human, 3),
        "autonomous_seconds": round(autonomous, 3),
        "training_seconds": round(training, 3),
        "time_ratio": round(autonomous / total, 4) if total > 0 else None,
    }


def log_metrics(path: Path) -> dict:
    return session_metrics(read_log(path))


def format_metrics(m: dict) -> str:
    skills = ", ".join(f"{k} {v['ok']}/{v['n']}" for k, v in m["per_skill"].items()) or "none executed"
    ratio = f"{100 * m['time_ratio']:.1f}%" if m["time_ratio"] is not None else "n/a"
    task = {True: "succeeded", False: "failed", None: "not attempted"}[m["task_success"]]
    return (f"task {m['task'] or '-'} {task}; skills: {skills}; interruptions {m['interruptions']}; "
            f"human {m['human_seconds']:.0f} s, autonomous {m['autonomous_seconds']:.0f} s "
            f"(time ratio {ratio}); training {m['training_seconds']:.0f} s")
