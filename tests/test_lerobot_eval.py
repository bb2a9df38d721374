"""Stock `lerobot-eval` runs an ACT-LoRA skill from the shipped library in the kitchen env plugin
(`--env.type=colada`): LeRobot's own CLI on our outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from pipeline.skill_library import SHIPPED_LIBRARY, SkillLibrary


def test_lerobot_eval_runs_an_act_lora_skill_in_the_kitchen(tmp_path: Path) -> None:
    checkpoint = SkillLibrary(SHIPPED_LIBRARY).export_checkpoint("push_plate", tmp_path / "checkpoint")
    out = tmp_path / "eval"
    cli = Path(sys.executable).parent / "lerobot-eval"
    proc = subprocess.run(
        [str(cli), f"--policy.path={checkpoint}", "--env.type=colada", "--env.task=push_plate",
         "--eval.n_episodes=1", "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={out}"],
        capture_output=True, text=True, timeout=600, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    overall = info["overall"]
    assert overall["n_episodes"] == 1
    assert 0.0 <= overall["pc_success"] <= 100.0
