"""Rerun views on real data: a scripted-expert MCAP recording, its LeRobot dataset, a tiny real ACT-LoRA
policy trained on it for two steps, and a real dialogue session (KitchenDouble stands in for the robot
side only; see test_agent_support.py). Every .rrd is read back with the installed rerun's reader.

Rerun's own MCAP reader on our recordings is tested in test_recorders.py
(test_recording_opens_in_rerun_with_native_images), not repeated here.
"""

from __future__ import annotations

import pytest

from pipeline.convert import ConvertConfig, convert
from pipeline.mcap_io import read_recording
from recorders.session import record
from sim.kitchen import Kitchen
from viz.episode import LogOptions, VizInputError
from viz.output import ViewerConfig
from viz.rerun_compat import read_rrd
from viz.views import view_dataset, view_mcap, view_rollout, view_session

SKILL = "place_bread"
JOINTS = list(Kitchen.joint_names)
CAMS = list(Kitchen.camera_names)
FAST = LogOptions(jpeg_quality=None)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / SKILL
    return record(SKILL, 1, out_dir=out, seed=3, image_format="raw")[0].path


@pytest.fixture(scope="module")
def datasets(recorded, tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets")
    convert(SKILL, recorded.parent, ConvertConfig(datasets_dir=root, video=False))
    return root


def assert_episode(summary, root: str, frames: int, actions: int) -> None:
    cams = {c: summary.rows(f"/{root}/cameras/{c}") for c in CAMS}
    assert cams == {c: frames for c in CAMS}
    assert {p.rsplit("/", 1)[1] for p in summary.under(f"/{root}/joints/state")} - {"state"} == set(JOINTS)
    assert {summary.rows(f"/{root}/joints/state/{j}") for j in JOINTS} == {frames}
    assert {summary.rows(f"/{root}/joints/action/{j}") for j in JOINTS} == {actions}
    for body in ("link1", "hand", "bread_bottom", "plate"):
        assert summary.rows(f"/{root}/scene/bodies/{body}") == frames
    shapes = {p.rsplit("/", 1)[1] for p, e in summary.under(f"/{root}/scene").items() if "static" in e.rows}
    assert {"box", "capsule", "cylinder", "sphere"} <= shapes
    assert "TextDocument:text" in summary.entities[f"/{root}/metadata"].columns
    assert {"frame_index", "time"} <= summary.timelines


def test_dataset_episode_view(datasets, tmp_path, capsys):
    path = view_dataset(SKILL, 0, datasets, ViewerConfig(save=str(tmp_path / "ds.rrd")), FAST)
    assert "open it with: " in capsys.readouterr().out
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    n = LeRobotDatasetMetadata(f"local/{SKILL}", root=datasets / SKILL).total_frames
    assert_episode(read_rrd(path), "episode", n, n)


def test_mcap_episode_view(recorded, tmp_path):
    rec = read_recording(recorded, topics=["/joint_states", "/action"])
    n_obs, n_act = len(rec.topics["/joint_states"].times), len(rec.topics["/action"].times)
    s = read_rrd(view_mcap(recorded, ViewerConfig(save=str(tmp_path / "m.rrd")), FAST))
    assert_episode(s, "episode", n_obs, n_act)
    assert s.rows("/episode/progress/butter_coverage") == n_obs


@pytest.fixture(scope="module")
def controller(datasets, tmp_path_factory):
    from fixtures_policy import TINY_POLICY_KWARGS

    from pipeline.evaluate import PolicyController
    from pipeline.skill_library import SkillLibrary
    from pipeline.train import PretrainConfig, pretrain

    lib = tmp_path_factory.mktemp("lib") / "skills"
    tiny = {**TINY_POLICY_KWARGS, "n_action_steps": 4}  # executes 4 of each 10-step chunk
    pretrain(PretrainConfig(dataset_roots=[datasets / SKILL], library=lib, policy=tiny, steps=2, batch_size=4))
    policy, pre, post = SkillLibrary(lib).load_policy([SKILL])
    return PolicyController(policy, pre, post, SKILL)


def test_rollout_beside_demonstration(controller, tmp_path):
    from viz.rollout import RolloutViewConfig

    steps = 12
    cfg = RolloutViewConfig(SKILL, seed=7, max_steps=steps)
    s = read_rrd(view_rollout(cfg, ViewerConfig(save=str(tmp_path / "r.rrd")), controller))
    assert s.rows("/rollout/cameras/front") == steps + 1
    inferences = steps // 4  # a new chunk every 4 executed steps
    assert s.rows("/rollout/scene/predicted_ee_path") == inferences
    assert {s.rows(f"/rollout/joints/predicted/{j}") for j in JOINTS} == {inferences * 10}
    assert {s.rows(f"/rollout/joints/action/{j}") for j in JOINTS} == {steps}
    assert s.rows("/rollout/progress/progress") == steps + 1
    assert s.rows("/rollout/adapter") == 1
    demo = s.rows("/demo/cameras/front")
    assert demo > steps and s.rows("/demo/progress/success") == demo  # the expert ran to success
    assert not s.under("/demo/joints/predicted")


def test_session_timeline(recorded, tmp_path):
    from test_agent_support import KitchenDouble, agent_config

    from pipeline.agent import run_session
    from pipeline.agent.session_log import read_log
    from pipeline.agent.users import ScriptedUser
    from viz.session import SessionExtras

    log = run_session(agent_config(tmp_path), KitchenDouble(), ScriptedUser([
        "make a sandwich: put the bread on the plate, then sprinkle pepper", "yes", "sure"], {}))
    events = read_log(log)
    # train.py does not return its per-step losses yet: the curve is given here as input data.
    losses = [1.0 / (k + 1) for k in range(20)]
    extras = SessionExtras(losses={"sprinkle_pepper": losses}, rollouts={SKILL: recorded})
    s = read_rrd(view_session(log, extras, ViewerConfig(save=str(tmp_path / "s.rrd"))))
    turns = sum(e["event"] in ("say", "utterance") for e in events)
    assert s.rows("/session/dialogue", "event") == turns > 4
    lookups = [e for e in events if e["event"] == "lookup"]
    assert s.rows("/session/lookups", "event") == len(lookups)
    assert s.rows("/session/lookups/scores/place_bread", "event") == len(lookups)
    stages = [e["stage"] for e in events if e["event"] == "stage_start"]
    assert {"demo", "train", "execute"} <= set(stages)
    assert s.rows("/session/stages", "event") == 2 * len(stages)
    assert s.rows("/session/train/sprinkle_pepper/loss", "train_step") == len(losses)
    step = next(e["step"] for e in events if e["event"] == "stage_end" and e.get("skill") == SKILL)
    n_obs = len(read_recording(recorded, topics=["/joint_states"]).topics["/joint_states"].times)
    assert s.rows(f"/session/rollouts/step{step}_{SKILL}/cameras/front") == n_obs


def test_bad_input_clear_errors_and_no_file(datasets, tmp_path):
    out = ViewerConfig(save=str(tmp_path / "bad.rrd"))
    with pytest.raises(VizInputError, match="no episode 5: it has 1 episode"):
        view_dataset(SKILL, 5, datasets, out)
    with pytest.raises(VizInputError, match=r"no dataset for skill 'apply_butter'.*datasets in .*place_bread"):
        view_dataset("apply_butter", 0, datasets, out)
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    with pytest.raises(VizInputError, match="not an MCAP file"):
        view_mcap(text, out)
    with pytest.raises(VizInputError, match="no such file"):
        view_mcap(tmp_path / "missing.mcap", out)
    with pytest.raises(VizInputError, match="not a session log"):
        view_session(text, viewer=out)
    with pytest.raises(ValueError, match="must end in .rrd"):
        view_dataset(SKILL, 0, datasets, ViewerConfig(save=str(tmp_path / "x.png")), FAST)
    assert not list(tmp_path.glob("*.rrd")) and not list(tmp_path.glob(".*partial"))
