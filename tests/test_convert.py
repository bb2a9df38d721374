"""MCAP -> LeRobot dataset: resampling, topic maps (incl. a real ros2msg bag), append, filters, bad input,
and the stock LeRobot tools (LeRobotDataset offline, lerobot-train ACT, lerobot-dataset-viz) on the result."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap_helpers import CAMERAS, write_episode

from pipeline.convert import ConversionError, ConvertConfig, convert, load_episode, resample_indices
from pipeline.topic_map import load_topic_map, shipped_maps

BIN = Path(sys.executable).parent
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"}


def _load(root: Path, skill: str):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"colada/{skill}", root=root / skill)


def _assert_nothing_written(datasets: Path, skill: str = "place_bread"):
    assert not (datasets / skill).exists()
    assert not datasets.exists() or not [p for p in datasets.iterdir() if ".tmp-" in p.name]


def test_resample_takes_latest_at_or_before():
    times = np.array([0, 40, 100, 160])
    grid = np.array([0, 50, 100, 150, 200])
    assert resample_indices(times, grid).tolist() == [0, 1, 2, 2, 3]
    assert resample_indices(times, np.array([-1])).tolist() == [-1]


def test_png_round_trip_is_exact_and_card_written(tmp_path):
    rec = tmp_path / "rec"
    written = [write_episode(rec / f"episode_{i:06d}.mcap", steps=25, seed=i, success=(i != 1)) for i in range(3)]
    report = convert("place_bread", rec, ConvertConfig(datasets_dir=tmp_path / "ds", video=False))
    assert len(report.added) == 3 and report.frames == 75
    ds = _load(tmp_path / "ds", "place_bread")
    assert ds.meta.total_episodes == 3 and ds.fps == 20
    for ep, data in enumerate(written):
        start = int(ds.meta.episodes["dataset_from_index"][ep])
        for t in (0, 7, 24):
            item = ds[start + t]
            np.testing.assert_array_equal(item["observation.state"].numpy(), data["state"][t])
            np.testing.assert_array_equal(item["action"].numpy(), data["action"][t])
            np.testing.assert_array_equal(item["observation.environment_state"].numpy(), data["env"][t])
            for cam in CAMERAS:
                img = (item[f"observation.images.{cam}"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
                np.testing.assert_array_equal(img, data["images"][cam][t])
            assert item["task"]  # the skill's description
    card = (tmp_path / "ds" / "place_bread" / "README.md").read_text()
    assert "**Demonstrations:** 3 episodes" in card and "67% (2/3" in card and "scripted (3)" in card
    assert (tmp_path / "ds" / "place_bread" / "meta" / "stats.json").exists()


def test_two_pass_reading_of_large_files_gives_the_same_frames(tmp_path, monkeypatch):
    import pipeline.convert as convert_mod

    path = tmp_path / "e.mcap"
    write_episode(path, steps=15)
    one = load_episode(path, load_topic_map("colada"))
    monkeypatch.setattr(convert_mod, "IN_MEMORY_BYTES", 0)  # every file counts as large
    two = load_episode(path, load_topic_map("colada"))
    assert one.frames.keys() == two.frames.keys()
    for key in one.frames:
        np.testing.assert_array_equal(one.frames[key], two.frames[key])


def test_video_round_trip_within_codec_tolerance(tmp_path):
    data = write_episode(tmp_path / "rec" / "episode_000000.mcap", steps=20)
    convert("place_bread", tmp_path / "rec", ConvertConfig(datasets_dir=tmp_path / "ds", video=True))
    ds = _load(tmp_path / "ds", "place_bread")
    assert ds.meta.video_keys == [f"observation.images.{c}" for c in CAMERAS]
    for t in (0, 10, 19):
        img = ds[t]["observation.images.front"].numpy().transpose(1, 2, 0) * 255
        err = np.abs(img - data["images"]["front"][t]).mean()
        assert err < 6.0, f"frame {t}: mean abs error {err:.1f} beyond codec tolerance"
        np.testing.assert_array_equal(ds[t]["action"].numpy(), data["action"][t])


def test_video_keeps_every_frame_when_the_encoder_lags(tmp_path, monkeypatch):
    """LeRobot's streaming encoder drops frames its full queue cannot take within 0.1 s (live recording);
    a conversion must wait instead. The encoder threads are slowed by a real delay before they start
    reading (as on a busy machine): with LeRobot's default queue of 30 frames, 57 of 60 frames remained."""
    import av
    from lerobot.datasets import video_utils

    run = video_utils._CameraEncoderThread.run

    def late_run(self):
        time.sleep(1.0)
        run(self)

    monkeypatch.setattr(video_utils._CameraEncoderThread, "run", late_run)
    write_episode(tmp_path / "rec" / "episode_000000.mcap", steps=60)
    convert("place_bread", tmp_path / "rec", ConvertConfig(datasets_dir=tmp_path / "ds", video=True))
    for cam in CAMERAS:
        (video,) = (tmp_path / "ds" / "place_bread" / "videos" / f"observation.images.{cam}").rglob("*.mp4")
        with av.open(str(video)) as container:
            frames = sum(1 for _ in container.decode(video=0))
        assert frames == 60, f"{cam}: {frames} of 60 frames in {video.name}"


@pytest.mark.parametrize("video", [False, True], ids=["png", "video"])
def test_append_dedup_and_success_filter(tmp_path, video):
    rec, cfg = tmp_path / "rec", ConvertConfig(datasets_dir=tmp_path / "ds", video=video, only_success=True)
    write_episode(rec / "episode_000000.mcap", steps=10, seed=0, success=True)
    write_episode(rec / "episode_000001.mcap", steps=10, seed=1, success=False)
    first = convert("place_bread", rec, cfg)
    assert [p.name for p in first.added] == ["episode_000000.mcap"]
    appended = write_episode(rec / "episode_000002.mcap", steps=12, seed=2, success=True)
    second = convert("place_bread", rec, cfg)  # same folder again: only the new file is added
    assert [p.name for p in second.added] == ["episode_000002.mcap"]
    assert {p.name for p, _ in second.skipped} == {"episode_000000.mcap", "episode_000001.mcap"}
    ds = _load(tmp_path / "ds", "place_bread")
    assert ds.meta.total_episodes == 2 and ds.meta.total_frames == 22
    log = [json.loads(x) for x in (tmp_path / "ds/place_bread/meta/colada_episodes.jsonl").read_text().splitlines()]
    assert [e["source"] for e in log] == ["episode_000000.mcap", "episode_000002.mcap"]
    last = ds[ds.meta.total_frames - 1]  # the appended episode reads back (video: from the appended file)
    assert int(last["episode_index"]) == 1
    img = last["observation.images.front"].numpy().transpose(1, 2, 0) * 255
    assert np.abs(img - appended["images"]["front"][-1]).mean() < (6.0 if video else 0.5)


def _lerobot_files(root: Path) -> dict[str, Path]:
    return {str(p.relative_to(root)): p for p in sorted(root.rglob("*")) if p.is_file()}


def _assert_stats_close(ref: dict, got: dict, key: str, where: str):
    """Equal, except image statistics: exact ones here against LeRobot's float32 sums over ~10^6 pixels
    (mean, std: off by up to ~3e-4 relative) and its 5000-bin histogram quantiles (within one bin)."""
    for stat, value in ref.items():
        tol = 0.0 if "images" not in key else {"std": 3e-4, "mean": 1e-4, "min": 1e-6, "max": 1e-6}.get(stat, 2.5e-4)
        np.testing.assert_allclose(np.asarray(got[stat], float), np.asarray(value, float), rtol=1e-6 if tol == 0 else 0,
                                   atol=tol, err_msg=f"{where}: {key}/{stat}")


def test_png_writer_writes_what_lerobots_writer_writes(tmp_path):
    """pipeline.lerobot_writer against LeRobot's add_frame/save_episode on the same episodes, with 1 MB data
    files (so files roll over), two tasks and an append after finalize: the same files, equal tables (PNG
    bytes included) and metadata; image statistics within LeRobot's own resolution."""
    import pyarrow.parquet as pq
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.io_utils import load_stats
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from pipeline.lerobot_writer import PngEpisodeWriter, encode_png, image_stats

    rng = np.random.default_rng(0)
    image = {"dtype": "image", "shape": (96, 96, 3), "names": ["height", "width", "channels"]}
    features = {"observation.state": {"dtype": "float32", "shape": (3,), "names": ["a", "b", "c"]},
                "action": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]},
                "observation.images.front": image, "observation.images.wrist": image}
    episodes = []
    for n, task in ((30, "stack"), (25, "wipe"), (20, "stack")):  # noise images: ~28 kB each as PNG
        frames = {"observation.state": rng.normal(size=(n, 3)).astype(np.float32),
                  "action": rng.normal(size=(n, 2)).astype(np.float32)}
        for cam in ("front", "wrist"):
            frames[f"observation.images.{cam}"] = rng.integers(0, 256, (n, 96, 96, 3), dtype=np.uint8)
        episodes.append((frames, task))
    common = {"fps": 10, "features": features, "robot_type": "arm"}

    ref = LeRobotDataset.create("t/ref", root=tmp_path / "ref", use_videos=False, data_files_size_in_mb=1, **common)
    for i, (frames, task) in enumerate(episodes):
        if i == 2:  # append to the finalized dataset
            ref.finalize()
            ref = LeRobotDataset.resume("t/ref", root=tmp_path / "ref")
        for t in range(len(frames["action"])):
            ref.add_frame({**{k: v[t] for k, v in frames.items()}, "task": task})
        ref.save_episode()
    ref.finalize()

    writer = PngEpisodeWriter(LeRobotDatasetMetadata.create("t/ref", root=tmp_path / "new", use_videos=False,
                                                            data_files_size_in_mb=1, **common))
    for i, (frames, task) in enumerate(episodes):
        if i == 2:
            writer.finalize()
            writer = PngEpisodeWriter(LeRobotDatasetMetadata("t/ref", root=tmp_path / "new"))
        images = {k: v for k, v in frames.items() if "images" in k}
        png = {k: encode_png(v) for k, v in images.items()}
        writer.save_episode({k: v for k, v in frames.items() if k not in images}, png,
                            {k: image_stats(v) for k, v in images.items()}, task)
    writer.finalize()

    ref_files, new_files = _lerobot_files(tmp_path / "ref"), _lerobot_files(tmp_path / "new")
    assert list(new_files) == list(ref_files)
    assert sum(f.startswith("data/") for f in ref_files) == 3  # rolled over once, new file on append
    for name, path in ref_files.items():
        if name.startswith(("data/", "meta/tasks")):
            assert pq.read_table(new_files[name]).equals(pq.read_table(path)), name
        elif name.startswith("meta/episodes/"):
            want, got = pq.read_table(path).to_pylist(), pq.read_table(new_files[name]).to_pylist()
            assert [list(r) for r in got] == [list(r) for r in want], name  # same columns, same order
            for w_row, g_row in zip(want, got, strict=True):
                plain = [k for k in w_row if not k.startswith("stats/")]
                assert {k: g_row[k] for k in plain} == {k: w_row[k] for k in plain}
                for k in set(w_row) - set(plain):
                    _assert_stats_close({"v": w_row[k]}, {"v": g_row[k]}, k, name)
        elif name != "meta/stats.json":
            assert new_files[name].read_bytes() == path.read_bytes(), name
    ref_stats, new_stats = load_stats(tmp_path / "ref"), load_stats(tmp_path / "new")
    assert ref_stats.keys() == new_stats.keys()
    for key in ref_stats:
        _assert_stats_close(ref_stats[key], new_stats[key], key, "stats.json")
    ds = LeRobotDataset("t/ref", root=tmp_path / "new")
    assert len(ds) == 75 and ds[74]["task"] == "stack" and ds[40]["task"] == "wipe"


def test_png_recordings_keep_their_bytes_jpeg_becomes_png(tmp_path):
    """8-bit RGB PNG in the MCAP goes into the dataset unchanged (not re-encoded at the configured level);
    JPEG is decoded and stored as PNG."""
    import io

    import pyarrow.parquet as pq
    from PIL import Image

    from pipeline.lerobot_writer import PNG_SIGNATURE, encode_png

    cfg = ConvertConfig(datasets_dir=tmp_path / "ds", video=False, png_compress_level=1)
    written = write_episode(tmp_path / "png" / "e.mcap", steps=8, image_format="png")
    convert("place_bread", tmp_path / "png", cfg)
    table = pq.read_table(tmp_path / "ds/place_bread/data/chunk-000/file-000.parquet")
    stored = [im["bytes"] for im in table["observation.images.top"].to_pylist()]
    recorded = []
    for frame in written["images"]["top"]:  # what the recorder wrote (PIL's default PNG level)
        buf = io.BytesIO()
        Image.fromarray(frame).save(buf, format="PNG")
        recorded.append(buf.getvalue())
    assert stored == recorded and stored != encode_png(written["images"]["top"], 1)

    write_episode(tmp_path / "jpeg" / "e.mcap", steps=8, image_format="jpeg")
    convert("place_bread", tmp_path / "jpeg", ConvertConfig(datasets_dir=tmp_path / "ds2", video=False))
    ds = _load(tmp_path / "ds2", "place_bread")
    table = pq.read_table(tmp_path / "ds2/place_bread/data/chunk-000/file-000.parquet")
    first = table["observation.images.front"][0].as_py()["bytes"]
    assert first.startswith(PNG_SIGNATURE)
    jpeg = load_episode(tmp_path / "jpeg" / "e.mcap", load_topic_map("colada")).frames["observation.images.front"][0]
    img = (ds[0]["observation.images.front"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(img, jpeg)  # PNG stores the decoded JPEG exactly


def test_episode_with_a_gap_is_rejected_with_reason(tmp_path):
    times = [int(k * 50e6) for k in range(10)] + [int(1e9 + k * 50e6) for k in range(10)]  # 0.55 s hole
    path = tmp_path / "gap.mcap"
    write_episode(path, steps=20, times=times)
    with pytest.raises(Exception, match=r"gap.mcap: topic /joint_states .*max age 0.075 s before frame 11 .*0.100 s old"):
        load_episode(path, load_topic_map("colada"))
    ep = load_episode(path, load_topic_map("colada"), max_age_s=0.6)  # a larger tolerance accepts it
    assert ep.length == 30  # 0 .. 1.45 s at 20 fps


def _write_vectors(path: Path, times_ms=(0, 50, 100, 75, 150)):
    """JSON-only episode for the ORDER_MAP topic map below (default times go backwards once)."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("my.Vector", "jsonschema", b"{}")
        chans = {t: w.register_channel(t, "json", sid) for t in ("/state", "/cmd")}
        for t in times_ms:
            for c in chans.values():
                w.add_message(c, t * 1_000_000, json.dumps({"v": [1.0, 2.0]}).encode(), t * 1_000_000)
        w.finish()


def _write_wrong_schema(path: Path):
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("my.JointState", "jsonschema", b"{}")
        cid = w.register_channel("/joint_states", "json", sid)
        w.add_message(cid, 0, b'{"position": [0.0]}', 0)
        w.finish()


def _bad_cases(tmp: Path) -> dict[str, tuple[Path, str]]:
    d = tmp / "bad"
    d.mkdir()
    (d / "empty.mcap").write_bytes(b"")
    (d / "text.mcap").write_text("this is not an mcap file")
    good = d / "good.mcap"
    write_episode(good, steps=20)
    raw = good.read_bytes()
    (d / "truncated.mcap").write_bytes(raw[: len(raw) // 2])
    corrupt = bytearray(raw)
    corrupt[len(raw) // 3: len(raw) // 3 + 64] = os.urandom(64)
    (d / "corrupt.mcap").write_bytes(bytes(corrupt))
    write_episode(d / "missing.mcap", steps=10, cameras=["front", "top"])
    _write_wrong_schema(d / "schema.mcap")
    write_episode(d / "sizes.mcap", steps=10, sizes={"front": (96, 96), "top": (64, 64), "wrist": (96, 96)})
    _write_vectors(d / "order.mcap")
    good.unlink()
    return {
        "empty": (d / "empty.mcap", "empty file"),
        "non-mcap": (d / "text.mcap", "not an MCAP file"),
        "truncated": (d / "truncated.mcap", "truncated or unfinished.*colada recover"),
        "corrupt": (d / "corrupt.mcap", "corrupt MCAP|cannot read messages"),
        "missing topic": (d / "missing.mcap", "missing topic /camera/wrist"),
        "wrong schema": (d / "schema.mcap", "topic /joint_states .*has schema 'my.JointState'"),
        "camera sizes": (d / "sizes.mcap", "cameras of different sizes.*top 64x64"),
        "non-monotonic": (d / "order.mcap", "non-monotonic timestamps on /state"),
    }


ORDER_MAP = """
name: vectors
fps: 20
features:
  observation.state: {topic: /state, schema: my.Vector, field: v}
  action: {topic: /cmd, schema: my.Vector, field: v}
"""


@pytest.mark.parametrize("case", ["empty", "non-mcap", "truncated", "corrupt", "missing topic", "wrong schema",
                                  "camera sizes", "non-monotonic"])
def test_bad_input_names_file_and_problem_and_writes_nothing(tmp_path, case):
    path, problem = _bad_cases(tmp_path)[case]
    topic_map, ok = "colada", tmp_path / "bad" / "ok.mcap"
    # a good episode next to the bad one: strict mode still writes nothing
    if case == "non-monotonic":
        (tmp_path / "vectors.yaml").write_text(ORDER_MAP)
        topic_map = tmp_path / "vectors.yaml"
        _write_vectors(ok, times_ms=(0, 50, 100, 150))
    else:
        write_episode(ok, steps=10)
    datasets = tmp_path / "ds"
    with pytest.raises(ConversionError, match=problem) as err:
        convert("place_bread", [ok, path],
                ConvertConfig(datasets_dir=datasets, video=False, topic_map=topic_map))
    assert str(path) in str(err.value)
    assert [p for p, _ in err.value.rejected] == [path]
    _assert_nothing_written(datasets)


def test_many_bad_files_are_named_in_a_short_message(tmp_path):
    """A folder of recordings that all fail alike (here 7 empty files) gives a message naming the first
    five and counting the rest; the error's `rejected` still lists every file."""
    from pipeline.convert import MAX_LISTED_REJECTIONS

    folder = tmp_path / "bad"
    folder.mkdir()
    for i in range(MAX_LISTED_REJECTIONS + 2):
        (folder / f"episode_{i:06d}.mcap").write_bytes(b"")
    with pytest.raises(ConversionError, match=r"^7 bad recording\(s\), nothing written: .*; and 2 more") as err:
        convert("place_bread", folder, ConvertConfig(datasets_dir=tmp_path / "ds", video=False))
    assert str(err.value).count("episode_") == MAX_LISTED_REJECTIONS and len(err.value.rejected) == 7
    _assert_nothing_written(tmp_path / "ds")


def test_skip_invalid_converts_the_rest(tmp_path):
    cases = _bad_cases(tmp_path)
    write_episode(tmp_path / "bad" / "ok.mcap", steps=10)
    report = convert("place_bread", tmp_path / "bad", ConvertConfig(datasets_dir=tmp_path / "ds", video=False,
                                                                     skip_invalid=True))
    assert [p.name for p in report.added] == ["ok.mcap"]
    assert len(report.rejected) == len(cases)  # the vector-map file fails the colada map too (missing topic)
    assert _load(tmp_path / "ds", "place_bread").meta.total_episodes == 1


@pytest.mark.parametrize("skill", ["../x", "a/b", "", "x y", ".hidden"])
def test_skill_names_with_path_characters_are_refused(tmp_path, skill):
    write_episode(tmp_path / "e.mcap", steps=5)
    with pytest.raises(ValueError, match="invalid skill name"):
        convert(skill, tmp_path / "e.mcap", ConvertConfig(datasets_dir=tmp_path / "ds"))
    assert not (tmp_path / "ds").exists() and not (tmp_path / "x").exists()


def test_failed_append_keeps_existing_dataset(tmp_path):
    cfg = ConvertConfig(datasets_dir=tmp_path / "ds", video=False)
    write_episode(tmp_path / "a" / "e0.mcap", steps=10)
    convert("place_bread", tmp_path / "a", cfg)
    before = sorted(p.relative_to(tmp_path) for p in (tmp_path / "ds").rglob("*"))
    write_episode(tmp_path / "b" / "e1.mcap", steps=10, sizes={c: (64, 64) for c in CAMERAS}, seed=3)
    with pytest.raises(ConversionError, match="cannot append.*observation.images.front"):
        convert("place_bread", tmp_path / "b", cfg)
    assert sorted(p.relative_to(tmp_path) for p in (tmp_path / "ds").rglob("*")) == before
    assert _load(tmp_path / "ds", "place_bread").meta.total_episodes == 1


# -- ROS 2 -----------------------------------------------------------------------------------------------
HEADER = """
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
JOINT_STATE = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
IMAGE = ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\n"
         "uint8[] data\n")
COMPRESSED = "std_msgs/Header header\nstring format\nuint8[] data\n"
ROS_JOINTS = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "gripper"]


def _write_ros2_bag(path: Path, seconds: float = 2.0) -> dict:
    """A rosbag2-style MCAP (ros2msg/cdr) as `ros2 bag record` writes it: joint states at 100 Hz with an
    extra joint, leader joint states at 50 Hz, a raw bgr8 camera at 30 Hz and a PNG camera at 15 Hz."""
    import io

    from mcap_ros2.writer import Writer
    from PIL import Image

    truth = {"state": [], "action": [], "front": [], "wrist": []}
    with open(path, "wb") as f:
        w = Writer(f)
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE + HEADER)
        im = w.register_msgdef("sensor_msgs/msg/Image", IMAGE + HEADER)
        ci = w.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED + HEADER)
        t0 = 1_700_000_000_000_000_000  # wall-clock epoch ns, as ROS stamps are
        events = []
        for rate, kind in ((100, "state"), (50, "action"), (30, "front"), (15, "wrist")):
            events += [(t0 + int(round(i * 1e9 / rate)), kind) for i in range(int(seconds * rate) + 1)]
        for t, kind in sorted(events):
            hdr = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": kind}
            phase = (t - t0) / 1e9
            if kind in ("state", "action"):
                pos = [np.sin(phase + j) + (0.1 if kind == "action" else 0.0) for j in range(7)]
                names = (["extra_joint"] if kind == "state" else []) + ROS_JOINTS
                pos = ([9.9] if kind == "state" else []) + pos
                topic = "/joint_states" if kind == "state" else "/leader/joint_states"
                w.write_message(topic, js, {"header": hdr, "name": names, "position": pos, "velocity": [],
                                            "effort": []}, log_time=t, publish_time=t)
                truth[kind].append((t, np.asarray(pos[-7:], np.float32)))
            else:
                rgb = np.full((48, 64, 3), int(phase * 100) % 256, np.uint8)
                rgb[..., 1] = np.arange(64, dtype=np.uint8)[None, :] * 3
                rgb[..., 2] = 7
                if kind == "front":
                    bgr = rgb[:, :, ::-1].copy()
                    w.write_message("/front_camera/image_raw", im, {"header": hdr, "height": 48, "width": 64,
                                    "encoding": "bgr8", "is_bigendian": 0, "step": 64 * 3, "data": bgr.tobytes()},
                                    log_time=t, publish_time=t)
                else:
                    buf = io.BytesIO()
                    Image.fromarray(rgb).save(buf, format="PNG")
                    w.write_message("/wrist_camera/image_raw/compressed", ci,
                                    {"header": hdr, "format": "png", "data": buf.getvalue()}, log_time=t, publish_time=t)
                truth[kind].append((t, rgb))
        w.finish()
    return truth


def _latest(series, t):
    return [v for ts, v in series if ts <= t][-1]


def test_ros2_bag_converts_with_shipped_example_map(tmp_path):
    assert {"colada", "ros2_arm"} <= set(shipped_maps())
    bag = tmp_path / "bag" / "rosbag2_0.mcap"
    bag.parent.mkdir()
    truth = _write_ros2_bag(bag)
    cfg = ConvertConfig(datasets_dir=tmp_path / "ds", topic_map="ros2_arm", video=False, task="pick up the cube")
    report = convert("ros2_pick", bag.parent, cfg)
    assert report.added == [bag] and report.fps == 10
    ds = _load(tmp_path / "ds", "ros2_pick")
    assert ds.meta.features["observation.state"]["names"] == ROS_JOINTS  # picked by name, extra joint dropped
    assert ds.meta.robot_type == "ros2_arm"
    t_start = max(series[0][0] for series in truth.values())
    assert len(ds) == int((2e9 - (t_start - truth["state"][0][0])) // 1e8) + 1
    for i in (0, 5, len(ds) - 1):
        t = t_start + int(round(i * 1e8))
        item = ds[i]
        np.testing.assert_array_equal(item["observation.state"].numpy(), _latest(truth["state"], t))
        np.testing.assert_array_equal(item["action"].numpy(), _latest(truth["action"], t))
        for cam in ("front", "wrist"):  # bgr8 decoded to RGB; PNG decoded exactly
            img = (item[f"observation.images.{cam}"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
            np.testing.assert_array_equal(img, _latest(truth[cam], t))
        assert item["task"] == "pick up the cube"


# -- stock LeRobot tools on converted datasets: ds/ video (LeRobot's writer), ds_png/ PNG (pipeline.lerobot_writer)
@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lerobot")
    for i in range(2):
        write_episode(tmp / "rec" / f"episode_{i:06d}.mcap", steps=30, seed=i, cameras=["front", "wrist"])
    # only two cameras were recorded: a map for them (topic maps are how foreign layouts convert)
    cmap = load_topic_map("colada")
    lines = [f"name: two_cams\nfeatures:"]
    for key, src in cmap.features.items():
        if key.endswith(".top"):
            continue
        extra = f", field: {src.field}" if src.field else ""
        extra += f", names_field: {src.names_field}" if src.names_field else ""
        lines.append(f"  {key}: {{topic: {src.topic}, schema: [{', '.join(src.schemas)}]{extra}}}")
    (tmp / "two.yaml").write_text("\n".join(lines) + "\n")
    convert("place_bread", tmp / "rec", ConvertConfig(datasets_dir=tmp / "ds", topic_map=tmp / "two.yaml"))
    convert("place_bread", tmp / "rec", ConvertConfig(datasets_dir=tmp / "ds_png", topic_map=tmp / "two.yaml",
                                                      video=False))
    return tmp


@pytest.mark.parametrize("datasets", ["ds", "ds_png"], ids=["video", "png"])
def test_lerobot_train_act_on_converted_dataset(converted, datasets):
    out = converted / f"train_{datasets}"
    cmd = [str(BIN / "lerobot-train"), "--dataset.repo_id=colada/place_bread",
           f"--dataset.root={converted}/{datasets}/place_bread",
           "--policy.type=act", "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null",
           "--policy.dim_model=32", "--policy.n_heads=2", "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1",
           "--policy.n_decoder_layers=1", "--policy.n_vae_encoder_layers=1", "--policy.chunk_size=5",
           "--policy.n_action_steps=5", "--policy.device=cpu", "--steps=2", "--batch_size=2", "--num_workers=0",
           "--save_freq=2", "--log_freq=1", "--wandb.enable=false", f"--output_dir={out}"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert (out / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").exists()


def test_lerobot_dataset_viz_saves_rrd(converted):
    out = converted / "viz"
    cmd = [str(BIN / "lerobot-dataset-viz"), "--repo-id", "colada/place_bread", "--root",
           f"{converted}/ds_png/place_bread", "--episode-index", "1", "--save", "1", "--output-dir", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    rrd = list(out.glob("*.rrd"))
    assert rrd and rrd[0].stat().st_size > 10_000


def test_converted_dataset_loads_offline_in_fresh_process(converted):
    code = ("from lerobot.datasets.lerobot_dataset import LeRobotDataset as D\n"
            "for ds in ('ds', 'ds_png'):\n"
            f"    d = D('colada/place_bread', root='{converted}/' + ds + '/place_bread')\n"
            "    print(d.meta.total_episodes, len(d), sorted(d.meta.camera_keys), d[5]['observation.images.front'].shape)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.split("\n")[-3:-1] == ["2 60 ['observation.images.front', 'observation.images.wrist'] "
                                             "torch.Size([3, 96, 96])"] * 2
