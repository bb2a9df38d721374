"""Dataset card (README.md) of a per-skill dataset: skill, demos, success rate, source devices."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from pipeline.convert import read_episode_log


def card_summary(root: Path, skill: str) -> str:
    """Markdown summary of the dataset at ``root`` (also used as the Hub card's description)."""
    info = json.loads((root / "meta" / "info.json").read_text())
    episodes = read_episode_log(root)
    known = [e["success"] for e in episodes if e.get("success") is not None]
    rate = f"{sum(known) / len(known):.0%} ({sum(known)}/{len(known)} with a recorded outcome)" if known else "unknown"
    devices = ", ".join(f"{d} ({n})" for d, n in Counter(e.get("device", "unknown") for e in episodes).items())
    tasks = sorted({e["task"] for e in episodes if e.get("task")})
    cams = [k.removeprefix("observation.images.") for k, v in info["features"].items() if v["dtype"] in ("video", "image")]
    return "\n".join([
        f"colada skill dataset **{skill}**: demonstrations recorded as MCAP and converted with `colada convert`.",
        "",
        f"- **Skill:** {skill}",
        f"- **Task:** {'; '.join(tasks) or 'n/a'}",
        f"- **Demonstrations:** {info['total_episodes']} episodes, {info['total_frames']} frames at {info['fps']} fps",
        f"- **Success rate:** {rate}",
        f"- **Source devices:** {devices or 'n/a'}",
        f"- **Robot:** {info.get('robot_type') or 'n/a'}; cameras: {', '.join(cams) or 'none'}",
        f"- **Per-episode provenance:** `{'meta/colada_episodes.jsonl'}` (source file, sha256, success, device, seed)",
    ])


def write_card(root: Path, skill: str) -> Path:
    """Write README.md with Hub card metadata (LeRobot tag, robotics task) and the summary."""
    front = "---\nlicense: apache-2.0\ntask_categories:\n- robotics\ntags:\n- LeRobot\n- colada\n- " + skill + "\n---\n\n"
    path = root / "README.md"
    path.write_text(front + f"# {skill}\n\n" + card_summary(root, skill) + "\n")
    return path
