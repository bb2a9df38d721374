"""A learning session (the dialogue agent's JSONL log) as a Rerun timeline: utterances as text logs,
skill lookups with their similarity scores, the demo / train / execute stages, the training loss
curve of each skill learned, and the rollout of each executed skill at the time it ran.

The session log holds what the agent saw; loss curves and rollout recordings come from the robot
side: as `losses` / `recording` fields of a stage_end event when the robot reports them, or passed
in by the caller (`SessionExtras`).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from viz import rerun_compat as rc
from viz.episode import LogOptions, VizInputError, load_mcap_episode, log_episode

STAGE_LEVEL = {"demo": "DEBUG", "train": "WARN", "execute": "INFO", "assist": "DEBUG"}
STAGE_ROW = {"demo": 1, "train": 2, "execute": 3, "assist": 4}  # height of a running stage in the stages plot


@dataclass
class SessionExtras:
    """What the session log does not hold, by skill name."""

    losses: dict[str, list[float]] = field(default_factory=dict)
    """Per-step training loss of each skill trained in the session."""
    rollouts: dict[str, Path] = field(default_factory=dict)
    """An MCAP recording of each executed skill's rollout."""


def read_session(path: str | Path) -> list[dict]:
    """The events of a session log, with clear errors for a missing or non-JSONL file."""
    from pipeline.agent.session_log import read_log

    path = Path(path)
    if not path.is_file():
        raise VizInputError(f"{path}: no such session log")
    try:
        events = read_log(path)
    except (ValueError, UnicodeDecodeError) as e:
        raise VizInputError(f"{path}: not a session log: {e}") from e
    if not events or not all(isinstance(e, dict) and "event" in e and "t" in e for e in events):
        raise VizInputError(f"{path}: not a session log (every line must be a JSON object with 't' and 'event')")
    return events


def _at(rec: rr.RecordingStream, i: int, t: float) -> None:
    rc.clear_time(rec)  # a rollout logged before leaves its frame_index set
    rc.set_sequence(rec, "event", i)
    rc.set_clock(rec, "time", t)


def log_session(rec: rr.RecordingStream, events: list[dict], extras: SessionExtras = SessionExtras(),
                options: LogOptions = LogOptions(jpeg_quality=80)) -> dict[str, int]:
    """Log a session under `session/`; returns counts of what was logged (turns, lookups, stages, ...)."""
    counts: dict[str, int] = defaultdict(int)
    open_stage: dict[str, dict] = {}
    skills: set[str] = set()
    stages_seen: set[str] = set()
    for i, e in enumerate(events):
        kind, t = e["event"], float(e["t"])
        _at(rec, i, t)
        if kind in ("say", "utterance"):
            who = "robot" if kind == "say" else "user"
            rec.log("session/dialogue", rr.TextLog(f"{who}: {e.get('text', '')}", level=who.upper()))
            counts["turns"] += 1
        elif kind == "lookup":
            scores = e.get("scores", {})
            best = f"{e.get('best')} ({e.get('score', 0):.2f})" if e.get("match") else f"no match: {e.get('reason')}"
            rec.log("session/lookups", rr.TextLog(f"[{e.get('phase')} step {e.get('step')}] '{e.get('query')}' -> "
                                                  f"{best}; closest {e.get('closest')} {e.get('closest_score', 0):.2f}"))
            for skill, score in scores.items():
                if skill not in skills:
                    rc.series_points(rec, f"session/lookups/scores/{skill}", skill, _color(skill))
                    skills.add(skill)
                rec.log(f"session/lookups/scores/{skill}", rr.Scalars(score))
            counts["lookups"] += 1
        elif kind == "stage_start":
            stage = e.get("stage", "?")
            open_stage[stage] = e
            rec.log("session/stages", rr.TextLog(f"start {stage} {_stage_args(e)}", level=STAGE_LEVEL.get(stage, "INFO")))
            if stage not in stages_seen:
                rc.series_style(rec, f"session/stages/{stage}", stage, _color(stage), step=True)
                stages_seen.add(stage)
            rec.log(f"session/stages/{stage}", rr.Scalars(STAGE_ROW.get(stage, len(STAGE_ROW) + 1)))
            counts["stages"] += 1
        elif kind == "stage_end":
            stage = e.get("stage", "?")
            start = open_stage.pop(stage, e)
            rec.log("session/stages", rr.TextLog(f"end {stage} {_stage_args(e)} ok={e.get('ok')} "
                                                 f"({e.get('seconds', 0)} s robot time) {e.get('error', '')}".rstrip(),
                                                 level="ERROR" if e.get("ok") is False else STAGE_LEVEL.get(stage, "INFO")))
            rec.log(f"session/stages/{stage}", rr.Scalars(0.0))
            skill = e.get("skill")
            losses = e.get("losses") or (extras.losses.get(skill) if stage == "train" else None)
            if stage == "train" and losses:
                _log_losses(rec, skill, losses, float(start["t"]), t)
                _at(rec, i, t)
                counts["loss_curves"] += 1
            recording = e.get("recording") or (extras.rollouts.get(skill) if stage == "execute" else None)
            if stage == "execute" and recording:
                ep = load_mcap_episode(recording)
                log_episode(rec, f"session/rollouts/step{e.get('step')}_{skill}", ep, options, offset_s=float(start["t"]))
                _at(rec, i, t)
                counts["rollouts"] += 1
        elif kind == "plan":
            steps = "\n".join(f"{n}. {s}" for n, s in enumerate(e.get("steps") or [], 1))
            rec.log("session/plan", rr.TextDocument(f"# plan: {e.get('task')}\n\nsource: {e.get('source')}\n\n{steps}",
                                                    media_type="text/markdown"))
            counts["plans"] += 1
        elif kind in ("decision", "exec", "task_result", "intent", "session_start", "session_end", "session_over"):
            rec.log("session/events", rr.TextLog(f"{kind}: {_brief(e)}", level="ERROR" if e.get("success") is False else "INFO"))
            counts["events"] += 1
    return dict(counts)


def _log_losses(rec: rr.RecordingStream, skill: str, losses: list[float], t0: float, t1: float) -> None:
    """The loss curve on its own `train_step` timeline, spread over the stage's span of session time."""
    n = len(losses)
    steps = np.arange(n)
    indexes = [rr.TimeColumn("train_step", sequence=steps), rr.TimeColumn("time", duration=t0 + (t1 - t0) * steps / max(n - 1, 1))]
    rc.series_style(rec, f"session/train/{skill}/loss", f"{skill} loss", _color(skill))
    rc.send_scalars(rec, f"session/train/{skill}/loss", indexes, np.asarray(losses, np.float64))


def _stage_args(e: dict) -> str:
    return " ".join(f"{k}={e[k]}" for k in ("step", "skill", "n") if k in e)


def _brief(e: dict, limit: int = 300) -> str:
    text = ", ".join(f"{k}={v}" for k, v in e.items() if k not in ("t", "event", "skills", "rule", "metrics"))
    if "metrics" in e:
        m: dict[str, Any] = e["metrics"] or {}
        text += ", " + ", ".join(f"{k}={v}" for k, v in m.items() if not isinstance(v, dict))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _color(name: str) -> tuple[int, int, int]:
    """A stable colour per name (same skill, same colour in every view)."""
    h = sum(ord(c) * 131 ** i for i, c in enumerate(name)) % 360
    import colorsys

    r, g, b = colorsys.hsv_to_rgb(h / 360, 0.65, 0.95)
    return int(r * 255), int(g * 255), int(b * 255)


def session_blueprint(rollout_roots: list[str]) -> rrb.Blueprint:
    """Dialogue and stages on the left; scores, loss and the rollouts' cameras and 3D scene on the right."""
    left = rrb.Vertical(
        rrb.TextLogView(origin="session/dialogue", name="dialogue"),
        rrb.TextLogView(origin="session/stages", name="stages"),
        rrb.TextLogView(origin="session/lookups", contents=["session/lookups"], name="lookups"),
        rrb.TextDocumentView(origin="session/plan", name="plan"),
        row_shares=[3, 2, 2, 1],
    )
    plots = rrb.Vertical(
        rc.time_series("session/lookups/scores", name="lookup similarity per skill"),
        rc.time_series("session/stages", name="stages running (demo 1, train 2, execute 3)"),
        rc.time_series("session/train", name="training loss"),
    )
    right = [plots]
    if rollout_roots:
        right.append(rrb.Tabs(*[rrb.Vertical(rrb.Spatial2DView(origin=f"{r}/cameras/front", name="front"),
                                             rc.scene_view(f"{r}/scene", "3D scene"), name=r.split("/")[-1])
                                for r in rollout_roots]))
    return rc.blueprint(rrb.Horizontal(left, *right))
