"""Session log: one JSON object per line, flushed as it happens (a crash keeps what came before).

Events: session_start, say (agent lines; `ask` when it waits for the user, `interrupt` when the
question comes after the plan was agreed), utterance (user lines with human seconds), intent,
plan, lookup (similarity scores), decision, stage_start/stage_end (demo, train, execute, assist,
with the robot-reported seconds), exec (per executed step), task_result, session_end (metrics).
"""

from __future__ import annotations

import json
import time
from datetime import datetime
from pathlib import Path
from typing import Any


class SessionLog:
    def __init__(self, log_dir: Path, tag: str) -> None:
        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
        self.path = log_dir / f"{stamp}-{tag}.jsonl"
        self._f = self.path.open("x")
        self._t0 = time.monotonic()

    def write(self, event: str, **fields: Any) -> None:
        rec = {"t": round(time.monotonic() - self._t0, 4), "event": event, **fields}
        self._f.write(json.dumps(rec, default=str) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def read_log(path: Path) -> list[dict]:
    events = []
    for i, line in enumerate(Path(path).read_text().splitlines(), 1):
        if line.strip():
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise ValueError(f"session log {path}, line {i}: not JSON ({e})") from e
    return events
