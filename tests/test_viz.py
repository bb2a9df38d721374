"""Rerun views on real data: a scripted-expert MCAP recording, its LeRobot dataset, a tiny real ACT-LoRA
policy trained on it for two steps, the shipped pretrained library, scripted experts that spread
butter, cut cheese and pour pepper, and a real dialogue session (KitchenDouble stands in for the robot
side only; see test_agent_support.py). Every .rrd is read back with the installed rerun's reader;
--spawn and --serve run the real CLI and the real viewer binary.

Rerun's own MCAP reader on our recordings is tested in test_recorders.py
(test_recording_opens_in_rerun_with_native_images), not repeated here.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import psutil
import pytest

from pipeline.convert import ConvertConfig, convert
from pipeline.mcap_io import read_recording
from recorders.session import record
from sim.kitchen import Kitchen
from viz import rerun_compat as rc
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
    s = read_rrd(path)
    assert_episode(s, "episode", n, n)
    assert s.rows("/episode/progress/butter_coverage") == n  # environment_state entries named, objects placed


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


# -- what the sim changes at run time: butter patches, the cheese cut, pepper flakes ---------------------
BOXES = "Boxes3D:half_sizes"
BUTTER = "scene/bodies/bread_bottom/butter"
CUT = "scene/bodies/cheese_block/cheese_cut"
PEPPER = "scene/pepper"


def _expert_history(skill: str, seed: int) -> np.ndarray:
    """Per frame (reset + each step) of the scripted expert: butter cells, cut depth, pepper released,
    from the sim itself (no cameras, no viz)."""
    from sim.env import KitchenEnv
    from sim.experts import make_expert

    env = KitchenEnv(skill, obs_type="state")
    env.reset(seed=seed)
    env.begin_skill(skill)  # what rollout(reset=False) does before the first step
    k, expert = env.kitchen, make_expert(skill, env.kitchen, seed=seed)

    def now():
        return k.progress.butter.sum(), k.progress.cut_depth, k.progress.pepper_released

    rows = [now()]
    while True:
        *_, terminated, truncated, _ = env.step(expert.act())
        rows.append(now())
        if terminated or truncated:
            return np.array(rows, dtype=float)


def test_live_scene_shows_butter_cut_and_pepper_as_the_sim_does(tmp_path):
    from viz.rollout import ExpertController, log_sim_run

    rec = rc.new_recording("colada_test")
    skills = ("apply_butter", "slice_cheese", "pour_pepper")
    runs = {s: log_sim_run(rec, s, ExpertController(None, 3), s, 3, image_size=32) for s in skills}
    s = read_rrd(rc.save_rrd(rec, tmp_path / "live.rrd", None))
    hist = {k: _expert_history(k, 3) for k in skills}
    assert all(r.success and r.steps + 1 == len(hist[k]) for k, r in runs.items())

    butter = hist["apply_butter"][:, 0]
    cells = s.instances(f"/apply_butter/{BUTTER}", BOXES)  # one row each time more bread is covered
    assert len(cells) == np.count_nonzero(np.diff(butter)) > 1 and cells[-1] == butter[-1] > 0
    assert cells == sorted(cells)
    assert s.rows("/apply_butter/scene/bodies/spatula/spatula_butter") >= 1  # loaded at the dish

    cut = hist["slice_cheese"][:, 1]
    assert s.instances(f"/slice_cheese/{CUT}", BOXES) == [1] * np.count_nonzero(np.diff(cut))
    assert cut[-1] > 0.9

    released = hist["pour_pepper"][:, 2]
    flakes = s.instances(f"/pour_pepper/{PEPPER}", BOXES)  # every frame from the first release on
    assert flakes == [int(n) for n in released if n > 0] and flakes[-1] >= 12

    for skill in skills:  # nothing drawn that the skill does not change
        for other, path in (("apply_butter", BUTTER), ("slice_cheese", CUT), ("pour_pepper", PEPPER)):
            assert (f"/{skill}/{path}" in s.entities) == (skill == other)


def test_recorded_episode_replays_butter_patches(tmp_path):
    from pipeline.mcap_io import json_vector
    from sim.scene import BUTTER_GRID

    path = record("apply_butter", 1, out_dir=tmp_path / "apply_butter", seed=4, image_size=(32, 32))[0].path
    env = read_recording(path, topics=["/environment_state"]).topics["/environment_state"]
    coverage = json_vector(env.decode(len(env.times) - 1), "values")[Kitchen.environment_state_names().index(
        "butter_coverage")]
    s = read_rrd(view_mcap(path, ViewerConfig(save=str(tmp_path / "b.rrd")), FAST))
    cells = s.instances(f"/episode/{BUTTER}", BOXES)
    assert len(cells) > 1 and cells == sorted(cells) and cells[-1] == round(coverage * BUTTER_GRID**2) > 0
    assert s.rows("/episode/scene/bodies/spatula/spatula_butter") >= 1
    assert f"/episode/{PEPPER}" not in s.entities  # flake poses are not recorded: not drawn


def test_rollout_defaults_to_the_shipped_library(tmp_path):
    from viz.rollout import SHIPPED_LIBRARY, RolloutViewConfig

    cfg = RolloutViewConfig(SKILL, max_steps=3, demo=False)
    assert cfg.library == SHIPPED_LIBRARY and (Path(SHIPPED_LIBRARY) / SKILL).is_dir()
    s = read_rrd(view_rollout(cfg, ViewerConfig(save=str(tmp_path / "r.rrd"))))
    assert s.rows("/rollout/cameras/front") == 4 and s.rows("/rollout/scene/predicted_ee_path") >= 1
    assert not s.under("/demo")


# -- viewers: the real CLI, the real rerun binary ----------------------------------------------------------
def _cli(*args: str, env: dict | None = None, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pipeline.cli", "viz", *args], env=env or os.environ.copy(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_spawn_without_display_says_so_and_still_writes(recorded, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = tmp_path / "spawn.rrd"
    proc = _cli("mcap", str(recorded), "--save", str(out), "--spawn", env=env)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert "--spawn: no display" in stderr and "Traceback" not in stderr
    assert f"wrote {out}" in stdout
    assert read_rrd(out).rows("/episode/cameras/front") > 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(proc: psutil.Process) -> set[tuple[str, int]]:
    found = set()
    for p in [proc, *proc.children(recursive=True)]:
        try:
            found |= {(c.laddr.ip, c.laddr.port) for c in p.net_connections("inet") if c.status == psutil.CONN_LISTEN}
        except psutil.NoSuchProcess:
            pass
    return found


def test_serve_listens_on_loopback_only_and_stops(recorded, tmp_path):
    web, grpc = _free_port(), _free_port()
    proc = _cli("mcap", str(recorded), "--save", str(tmp_path / "serve.rrd"), "--serve", "--web-port", str(web),
                "--grpc-port", str(grpc))
    parent = psutil.Process(proc.pid)
    try:
        deadline = time.monotonic() + 120
        while {web, grpc} - {port for _, port in _listening(parent)}:
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.5)
        viewer = parent.children(recursive=True)
        listening = _listening(parent)
        assert viewer and {ip for ip, _ in listening} == {"127.0.0.1"}, listening
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as page:
            assert page.status == 200 and b"rerun" in page.read().lower()
        proc.send_signal(signal.SIGINT)  # what Ctrl-C sends
        stdout, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0 and f"http://127.0.0.1:{web}/?url=" in stdout and "web viewer stopped" in stdout
        psutil.wait_procs(viewer, timeout=10)
        assert not any(v.is_running() and v.status() != psutil.STATUS_ZOMBIE for v in viewer)
    finally:
        for p in [*parent.children(recursive=True), parent] if parent.is_running() else []:
            p.kill()
