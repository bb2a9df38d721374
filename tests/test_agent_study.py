"""The two-phase study, written against the Robot Protocol.

Robots are KitchenDouble instances (tests/test_agent_support.py, an in-test double; the lead's
sim-backed Robot is integration-tested elsewhere). Agents, lookup, language backend, logs and
scoring are real.
"""

from __future__ import annotations

import json

from rich.console import Console
from test_agent_support import KitchenDouble, agent_config

from pipeline.agent import study


def test_study_table_shows_learning_pays_off(tmp_path):
    cfg = agent_config(tmp_path, study_trials=2)
    console = Console(record=True, width=200)
    rows = {r["agent"]: r for r in study(cfg, lambda agent, trial: KitchenDouble(), tmp_path / "study", console)}
    text = console.export_text()
    assert "P2 Few-shot SR" in text and "Time ratio P1/P2" in text
    colada, inverse, inart = rows["colada"], rows["inverse_semantics"], rows["inarticulate"]
    assert colada["p1_sandwich_sr"].startswith("100.0%") and colada["p2_sandwich_sr"].startswith("100.0%")
    assert colada["p2_few_shot_sr"] == "100.0% (2/2)" and inverse["p2_few_shot_sr"] == "N/A"
    assert inart["p2_sandwich_sr"].startswith("0.0%") and inart["p2_few_shot_sr"].startswith("0.0%")
    assert colada["p2_interruptions"] == "0.00" and inverse["p2_interruptions"] == "1.00" and inart["p2_interruptions"] == "0.00"
    c1, c2, i2 = (float(x.rstrip("%")) for x in (colada["p1_time_ratio"], colada["p2_time_ratio"], inverse["p2_time_ratio"]))
    assert c2 > i2 and c2 > c1
    saved = json.loads((tmp_path / "study" / "study.json").read_text())
    assert saved["rows"] == list(rows.values())
    # A second study in the same folder starts from scratch: nothing remembered from the first.
    again = study(cfg, lambda agent, trial: KitchenDouble(), tmp_path / "study", Console(record=True, width=200))
    assert again == list(rows.values())
