"""Recorders on the real kitchen: scripted expert -> MCAP (layout, metadata, sim time), round trip through
convert (dataset = what the sim executed), episode controls, resume, LeRobot Robot+Teleoperator pair,
teleop devices through scripted input, and a real SIGKILL of a sim recorder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sim  # noqa: F401 - registers colada/Kitchen-v0
from pipeline.convert import ConvertConfig, convert
from pipeline.mcap_io import McapInputError, read_recording
from pipeline.recover import recover
from recorders.mcap_writer import camera_topic
from recorders.session import RecordingSession, record
from recorders.sources import Control, ScriptedExpertSource, Source
from recorders.teleop import GamepadDevice, KeyboardDevice, ScriptedDevice, SpaceMouseDevice

ROOT = Path(__file__).resolve().parents[1]
SKILL = "place_bread"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / SKILL
    results = record(SKILL, 2, out_dir=out, seed=3, image_format="raw")
    return out, results


def test_record_writes_one_foxglove_mcap_per_episode(recorded, capsys):
    out, results = recorded
    assert [r.path.name for r in results] == ["episode_000000.mcap", "episode_000001.mcap"]
    assert all(r.success for r in results)  # the expert solves place_bread
    rec = read_recording(results[0].path)
    schemas = {t: d.schema_name for t, d in rec.topics.items()}
    assert schemas["/joint_states"] == "foxglove.JointStates"
    assert {schemas[camera_topic(c)] for c in ("front", "top", "wrist")} == {"foxglove.RawImage"}
    assert schemas["/action"] == "colada.JointPositionAction" and schemas["/ee_target"] == "colada.EndEffectorTarget"
    ep, outcome = rec.metadata["colada.episode"], rec.metadata["colada.outcome"]
    assert (ep["skill"], ep["seed"], ep["fps"], ep["device"], ep["clock"]) == (SKILL, "3", "20", "scripted", "sim")
    assert ep["task"] and ep["robot"] and outcome["success"] == "true" and outcome["steps"] == str(results[0].steps)
    from sim.kitchen import Kitchen

    assert rec.attachments["scene.xml"].decode().startswith("<") and len(rec.attachments["scene.xml"]) > 1000
    assert json.loads(ep["joint_names"]) == list(Kitchen.joint_names)
    # sim-time stamps: one step per 1/20 s, actions and observations on the same grid
    t = rec.topics["/action"].times
    assert np.all(np.diff(t) == 50_000_000)
    assert len(rec.topics["/joint_states"].times) == len(t) + 1  # plus the final observation


def test_recording_opens_in_rerun_with_native_images(recorded):
    """Rerun's own MCAP reader decodes our foxglove.RawImage cameras to images and sees the metadata
    (Foxglove itself cannot run here; it keys on the exact foxglove.* schema names checked above)."""
    from rerun.experimental import McapReader

    out, results = recorded
    columns: dict[str, set[str]] = {}
    for chunk in McapReader(results[0].path, timeline_type="duration").stream().to_chunks():
        columns.setdefault(str(chunk.entity_path), set()).update(chunk.to_record_batch().schema.names)
    for cam in ("front", "top", "wrist"):
        assert {"Image:buffer", "Image:format"} <= columns[camera_topic(cam)]
    assert "foxglove.JointStates:message" in columns["/joint_states"]
    assert {"colada.episode", "colada.outcome"} <= columns["/__mcap_metadata"]


def _replay(skill: str, seed: int, actions: np.ndarray):
    """Reset a fresh env with the episode's seed and execute the dataset's actions."""
    env = gym.make("colada/Kitchen-v0", skill=skill, obs_type="pixels_agent_pos", image_size=(96, 96))
    obs, _ = env.reset(seed=seed)
    states, images = [obs["agent_pos"]], [obs["pixels"]]
    for a in actions[:-1]:
        obs, *_ = env.step(a)
        states.append(obs["agent_pos"])
        images.append(obs["pixels"])
    env.close()
    return np.stack(states), images


@pytest.mark.parametrize("video", [False, True], ids=["png", "video"])
def test_round_trip_dataset_equals_what_the_sim_executed(recorded, tmp_path, video):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out, results = recorded
    convert(SKILL, out, ConvertConfig(datasets_dir=tmp_path, video=video))
    ds = LeRobotDataset(f"colada/{SKILL}", root=tmp_path / SKILL)
    assert ds.meta.total_episodes == 2
    ep = 1
    lo, hi = int(ds.meta.episodes["dataset_from_index"][ep]), int(ds.meta.episodes["dataset_to_index"][ep])
    assert hi - lo == results[ep].steps
    frames = [ds[i] for i in range(lo, hi)]
    actions = np.stack([f["action"].numpy() for f in frames])
    states, images = _replay(SKILL, results[ep].seed, actions)
    np.testing.assert_allclose(np.stack([f["observation.state"].numpy() for f in frames]), states, atol=1e-6)
    for t in range(0, hi - lo, 9):
        for cam in ("front", "top", "wrist"):
            got = (frames[t][f"observation.images.{cam}"].numpy().transpose(1, 2, 0) * 255).round()
            if video:
                assert np.abs(got - images[t][cam]).mean() < 6.0, f"frame {t} {cam} beyond codec tolerance"
            else:
                np.testing.assert_array_equal(got.astype(np.uint8), images[t][cam])


def test_recording_goes_on_past_first_success_so_the_release_is_in_the_data(recorded):
    """A pick-and-place succeeds as the fingers begin to open: the recording keeps going 1 s (or to the
    demonstrator's end), so the opening and the lift away are recorded, and the outcome is the final state."""
    from sim.scene import GRIPPER_MAX

    out, results = recorded
    rec = read_recording(results[0].path, topics=["/action"])
    actions = np.stack([rec.topics["/action"].decode(i)["position"] for i in range(len(rec.topics["/action"].times))])
    env = gym.make("colada/Kitchen-v0", skill=SKILL, obs_type="state")
    env.reset(seed=results[0].seed)
    success = [bool(env.step(a)[4]["is_success"]) for a in actions]
    env.close()
    first = success.index(True)
    fps = 20
    assert len(actions) - 1 - first >= fps // 2, "less than half a second recorded after the first success"
    assert len(actions) - 1 - first <= fps, "recorded more than 1 s past the first success"
    assert success[-1] and results[0].success
    gripper = actions[:, -1]
    assert gripper[first:].max() > 0.9 * GRIPPER_MAX > gripper[: first - 10].min(), "the release is not in the data"


class _WithControls(Source):
    """Wraps a source and sends operator controls at given steps of each successive episode."""

    def __init__(self, inner: Source, per_episode: list[dict[int, Control]]):
        self.inner, self.per_episode, self.device = inner, list(per_episode), inner.device
        self._step, self._now = 0, {}

    def reset(self, kitchen, skill, seed):
        self.inner.reset(kitchen, skill, seed)
        self._step, self._now = 0, (self.per_episode.pop(0) if self.per_episode else {})

    def act(self, observation):
        self._step += 1
        return self.inner.act(observation)

    ee_target = property(lambda self: self.inner.ee_target)
    done = property(lambda self: self.inner.done)

    def poll_controls(self):
        c = self._now.pop(self._step, None)
        return [c] if c else []


def test_episode_controls_discard_rerecord_mark_and_resume(tmp_path, capsys):
    out = tmp_path / SKILL
    source = _WithControls(ScriptedExpertSource(), [
        {5: Control.DISCARD},  # thrown away, next episode
        {4: Control.RERECORD}, {},  # re-recorded with the same seed, then kept in full
        {10: Control.FAILURE},  # operator says failed
    ])
    results = record(SKILL, 2, device=source, out_dir=out, seed=100)
    lines = capsys.readouterr().out
    assert [r.path is None for r in results] == [True, False, False]
    assert results[1].seed == 101 and results[1].success is True and "re-recording" in lines
    assert results[2].success is False and results[2].steps == 10 and results[2].control is Control.FAILURE
    assert sorted(p.name for p in out.iterdir()) == ["episode_000000.mcap", "episode_000001.mcap"]

    session = RecordingSession(SKILL, out)  # resume: numbering continues, new episodes append
    assert session.next_index() == 2
    session.mark(out / "episode_000001.mcap", success=True, notes="operator re-checked")
    session.close()
    meta = read_recording(out / "episode_000001.mcap").metadata["colada.outcome"]
    assert meta["success"] == "true" and meta["notes"] == "operator re-checked"
    more = record(SKILL, 1, out_dir=out)
    assert more[0].path.name == "episode_000002.mcap" and more[0].seed == 2


def test_teleop_path_with_scripted_device_moves_the_arm(tmp_path, capsys):
    from recorders.teleop import TeleopSource

    device = ScriptedDevice([((0.1, 0.0, 0.0), (0, 0, 0), 0.08)] * 20 + [((0.0, 0.0, 0.1), (0, 0, 0), 0.0)] * 20,
                            controls={39: Control.SUCCESS})
    results = record(SKILL, 1, device=TeleopSource(device), out_dir=tmp_path)
    assert results[0].steps == 39 and results[0].success is True
    rec = read_recording(results[0].path)
    assert rec.metadata["colada.episode"]["device"] == "scripted-teleop"
    poses = rec.topics["/ee_pose"]
    p = np.array([poses.decode(i)["position"] for i in range(len(poses.times))])
    assert p[20, 0] - p[0, 0] > 0.05 and p[-1, 2] - p[20, 2] > 0.05  # +x, then +z, as commanded
    targets = rec.topics["/ee_target"]
    assert len(targets.times) == 39


def test_teleop_devices_map_input_and_explain_missing_libraries():
    kb = KeyboardDevice(listen=False)
    for key in ("w", "w", "r", "space", "y"):  # repeated press counted once (pynput repeats)
        kb.press(key)
    lin, ang, grip = kb.ee_velocity_command()
    assert lin.tolist() == [0.15, 0.0, 0.15] and grip == 0.0 and kb.poll_controls() == [Control.SUCCESS]
    kb.release("w")
    assert kb.ee_velocity_command()[0].tolist() == [0.0, 0.0, 0.15]

    sm = SpaceMouseDevice(open_device=False)
    state = type("S", (), {"x": 1.0, "y": -0.5, "z": 0.01, "roll": 0.0, "pitch": 0.0, "yaw": 1.0, "buttons": [1, 0]})
    lin, ang, grip = sm.from_state(state)
    assert np.allclose(lin, [0.15, -0.075, 0.0]) and np.isclose(ang[2], 0.8) and grip == 0.0

    gp = GamepadDevice(open_device=False)
    lin, ang, grip = gp.from_state([0.0, -1.0, -1.0, 0.0, 0.0, 1.0], {0, 1})
    assert np.allclose(lin, [0.15, 0.0, 0.15]) and grip == 0.0 and gp.poll_controls() == [Control.SUCCESS]

    for cls, lib in ((KeyboardDevice, "pynput"), (SpaceMouseDevice, "pyspacemouse"), (GamepadDevice, "pygame")):
        try:
            __import__(lib)
        except ImportError:
            with pytest.raises(ImportError, match=rf"optional package '{lib}.*colada\[teleop\]"):
                cls()


def test_lerobot_robot_and_teleoperator_pair_records_same_format(tmp_path):
    """A LeRobot Robot (the kitchen behind LeRobot's Robot interface) driven by a LeRobot Teleoperator
    (the scripted expert) records through recorders.lerobot_pair into the same MCAP layout."""
    from dataclasses import dataclass

    from lerobot.robots.config import RobotConfig
    from lerobot.robots.robot import Robot
    from lerobot.teleoperators.config import TeleoperatorConfig
    from lerobot.teleoperators.teleoperator import Teleoperator
    from sim.experts import make_expert

    from recorders.lerobot_pair import record_lerobot

    @dataclass
    class KitchenRobotConfig(RobotConfig):
        pass

    @dataclass
    class ExpertTeleopConfig(TeleoperatorConfig):
        pass

    env = gym.make("colada/Kitchen-v0", skill=SKILL, obs_type="pixels_agent_pos", image_size=(96, 96))
    kitchen = env.unwrapped.kitchen
    names = [f"{j}.pos" for j in kitchen.joint_names]

    class KitchenRobot(Robot):
        config_class, name = KitchenRobotConfig, "kitchen_sim"
        observation_features = {**{n: float for n in names}, "front": (96, 96, 3), "wrist": (96, 96, 3)}
        action_features = {n: float for n in names}
        is_connected = is_calibrated = True

        def connect(self, calibrate=True): env.reset(seed=5)
        def calibrate(self): pass
        def configure(self): pass
        def disconnect(self): pass

        def get_observation(self):
            return {**dict(zip(names, kitchen.joint_state().tolist())),
                    "front": kitchen.render("front"), "wrist": kitchen.render("wrist")}

        def send_action(self, action):
            env.step(np.array([action[n] for n in names], np.float32))
            return action

    class ExpertTeleop(Teleoperator):
        config_class, name = ExpertTeleopConfig, "scripted_expert"
        action_features, feedback_features = {n: float for n in names}, {}
        is_connected = is_calibrated = True

        def connect(self, calibrate=True): self.expert = make_expert(SKILL, kitchen, seed=5)
        def calibrate(self): pass
        def configure(self): pass
        def send_feedback(self, feedback): pass
        def disconnect(self): pass

        def get_action(self):
            return dict(zip(names, self.expert.act().tolist()))

    robot = KitchenRobot(KitchenRobotConfig(id="test", calibration_dir=tmp_path / "calib"))
    teleop = ExpertTeleop(ExpertTeleopConfig(id="test", calibration_dir=tmp_path / "calib"))
    robot.connect(), teleop.connect()
    results = record_lerobot(robot, teleop, SKILL, 1, tmp_path / "rec", fps=10, episode_time_s=1.5,
                             success=lambda: bool(env.unwrapped.skill.success(kitchen)))
    env.close()
    rec = read_recording(results[0].path)
    ep = rec.metadata["colada.episode"]
    assert (ep["clock"], ep["robot"], ep["device"]) == ("monotonic", "kitchen_sim", "lerobot:scripted_expert")
    assert rec.topics["/joint_states"].schema_name == "foxglove.JointStates"
    assert len(rec.topics["/action"].times) == 15
    period = np.diff(rec.topics["/action"].times) / 1e9
    assert np.median(period) > 0.095  # paced at 10 Hz on the monotonic clock: never faster (slower on a busy box)
    assert abs(rec.topics["/action"].times[-1] - time.monotonic_ns()) < 60e9
    # it converts with the shipped map restricted to what this robot has
    (tmp_path / "map.yaml").write_text(textwrap.dedent("""
        name: kitchen_sim
        features:
          observation.state: {topic: /joint_states, schema: foxglove.JointStates, field: position}
          action: {topic: /action, schema: colada.JointPositionAction, field: position, names_field: names}
          observation.images.front: {topic: /camera/front, schema: foxglove.RawImage}
          observation.images.wrist: {topic: /camera/wrist, schema: foxglove.RawImage}
    """))
    report = convert(SKILL, tmp_path / "rec", ConvertConfig(datasets_dir=tmp_path / "ds", topic_map=tmp_path / "map.yaml",
                                                            video=False, max_age_s=1.0))  # loaded CI box
    assert report.frames >= 10


KILL_CHILD = textwrap.dedent("""
    import sys
    from recorders.session import RecordingSession
    from recorders.sources import ScriptedExpertSource

    class Announcing(ScriptedExpertSource):  # prints the sim time of each commanded step
        def act(self, obs):
            action = super().act(obs)
            print(f"{self._kitchen.time:.6f}", flush=True)
            return action
        def reset(self, kitchen, skill, seed):
            super().reset(kitchen, skill, seed)
            self._kitchen = kitchen

    session = RecordingSession("place_bread", sys.argv[1])
    session.record_episode(Announcing(), seed=1, max_steps=10**6)
""")


def test_sim_recorder_killed_with_sigkill_loses_at_most_one_second(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", KILL_CHILD, str(tmp_path)], stdout=subprocess.PIPE, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    times = []
    try:
        for line in proc.stdout:
            times.append(float(line))
            if len(times) == 70:  # 3.5 s of episode time
                proc.send_signal(signal.SIGKILL)
                break
        proc.wait(timeout=60)
        times += [float(x) for x in proc.stdout]
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    path = tmp_path / "episode_000000.mcap"
    with pytest.raises(McapInputError, match="truncated"):
        read_recording(path)
    resumed = RecordingSession(SKILL, tmp_path)  # resuming the session points at the broken file
    assert resumed.truncated_files == [path] and resumed.next_index() == 1
    resumed.close()
    recover(path)
    rec = read_recording(path)
    kept = rec.topics["/action"].times
    # the last printed step may not have reached the writer yet: allow one step (0.05 s) beyond the second
    assert kept[-1] / 1e9 >= times[-1] - 1.05, f"kept up to {kept[-1] / 1e9:.2f} s of {times[-1]:.2f} s"
    assert len(rec.topics[camera_topic("front")].times) >= len(kept)
    assert "scene.xml" in rec.attachments
