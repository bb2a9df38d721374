"""MCAP episodes -> one LeRobot v3.0 dataset per skill at datasets/<skill>/.

Each episode is resampled onto an exact fps grid without future leakage: frame k at time
``t0 + k / fps`` takes, for every feature, the latest message logged at or before that time, and the
episode is rejected (with the reason) when that message is older than ``max_age_s``. The grid runs from
the first time every feature has a message to the last time every feature still has one.

Writing is all-or-nothing: a new dataset is built in a temporary folder beside the target and renamed
into place; appending copies the existing dataset, resumes it there and swaps the folders at the end.

Video datasets are written with LeRobot's ``add_frame``/``save_episode`` (streaming encoder). PNG datasets
go through :mod:`pipeline.lerobot_writer` (LeRobot's metadata and statistics code, whole episodes at once);
cameras recorded as 8-bit RGB PNG keep their bytes as they are.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.mcap_io import (
    COMPRESSED_IMAGE_SCHEMAS,
    IMAGE_SCHEMAS,
    JOINT_STATE_SCHEMAS,
    McapInputError,
    Recording,
    check_file,
    image_array,
    joint_vector,
    json_vector,
    read_recording,
)
from pipeline.lerobot_writer import PngEpisodeWriter, encode_png, image_stats, is_rgb8_png
from pipeline.topic_map import IMAGE_PREFIX, TopicMap, load_topic_map
from pipeline.video_backend import quiet_ffmpeg, video_backend
from recorders.mcap_writer import META_EPISODE, META_OUTCOME
from recorders.session import check_skill

IN_MEMORY_BYTES = 512 * 2**20  # files larger than this are read in two passes (see load_episode)
EPISODES_FILE = "meta/colada_episodes.jsonl"


class ConversionError(ValueError):
    """Conversion refused; nothing was written. ``rejected`` lists (file, reason) pairs."""

    def __init__(self, message: str, rejected: Sequence[tuple[Path, str]] = ()) -> None:
        self.rejected = list(rejected)
        super().__init__(message)


@dataclass
class ConvertConfig:
    """Options of :func:`convert` (defaults in brackets)."""

    datasets_dir: Path = Path("datasets")  # datasets/<skill>/ is written here
    topic_map: str | Path = "colada"  # shipped map name or YAML path
    fps: int | None = None  # dataset fps [topic map's, else the recording's colada.episode fps]
    max_age_s: float | None = None  # oldest acceptable message for a frame [1.5 frame periods]
    video: bool = True  # images as video (LeRobot's default codec); False: PNG images in the parquet files
    only_success: bool = False  # keep only episodes whose outcome is success
    skip_invalid: bool = False  # False: any bad file aborts the whole conversion; True: reject it and go on
    task: str | None = None  # task text [the skill's description from sim.skills, else the recording's]
    repo_id: str | None = None  # dataset repo id stored in metadata [colada/<skill>]
    robot_type: str | None = None  # [topic map's, else the recording's robot]
    # PNG datasets: zlib level. 1 is LeRobot's write_image default; its add_frame uses 6 for image features, which
    # makes files ~20% smaller and conversion ~1.7x slower (kitchen images, 2-core box).
    png_compress_level: int = 1
    image_writer_threads: int = 2  # video datasets without streaming: LeRobot's async frame writers
    streaming_encoding: bool = True  # video: encode while frames are added, no PNG round trip (~2.4x faster)


@dataclass
class EpisodeFrames:
    """One episode resampled onto the fps grid, ready for ``add_frame``."""

    path: Path
    fps: int
    frames: dict[str, np.ndarray]  # feature -> (T, ...) array
    names: dict[str, list[str]]  # vector feature -> entry names
    info: dict[str, str]  # colada.episode metadata (may be empty for foreign files)
    success: bool | None
    sha256: str
    # PNG datasets: image key -> PNG bytes per frame (kept from 8-bit RGB PNG recordings, else encoded) and
    # statistics; the raw frames leave ``frames`` once these are made.
    png: dict[str, list[bytes]] = field(default_factory=dict)
    image_stats: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return len(self.frames["action"])


@dataclass
class ConvertReport:
    skill: str
    root: Path
    added: list[Path] = field(default_factory=list)
    rejected: list[tuple[Path, str]] = field(default_factory=list)
    skipped: list[tuple[Path, str]] = field(default_factory=list)  # failed episodes, already converted ones
    frames: int = 0
    seconds: float = 0.0
    fps: int = 0

    def summary(self) -> str:
        realtime = self.frames / self.fps / self.seconds if self.seconds and self.fps else 0.0
        return (
            f"{self.skill}: +{len(self.added)} episodes ({self.frames} frames) -> {self.root}; "
            f"{len(self.skipped)} skipped, {len(self.rejected)} rejected; {self.seconds:.1f} s "
            f"({realtime:.0f}x real time)"
        )


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _parse_success(value: str | None) -> bool | None:
    return {"true": True, "false": False}.get((value or "").strip().lower())


def resample_indices(times: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Index of the latest message at or before each grid time (-1 where there is none)."""
    return np.searchsorted(times, grid, side="right") - 1


def load_episode(
    path: str | Path, topic_map: TopicMap, fps: int | None = None, max_age_s: float | None = None
) -> EpisodeFrames:
    """Read one MCAP episode and resample it; raises McapInputError naming the file and the problem."""
    path = Path(path)
    feature_topics = {s.topic for s in topic_map.features.values()}
    image_topics = {s.topic for s in topic_map.features.values() if s.is_image}
    # Large files (long or high-resolution recordings): hold no image payloads in the first pass and
    # fetch only the frames the grid uses in a second one.
    two_pass = check_file(path).stat().st_size > IN_MEMORY_BYTES
    rec = read_recording(path, topics=feature_topics, keep=(lambda t, i: t not in image_topics) if two_pass else None)
    _check_topics(rec, topic_map)
    info = rec.metadata.get(META_EPISODE, {})
    fps = fps or topic_map.fps or (int(info["fps"]) if info.get("fps") else None)
    if not fps or fps <= 0:
        raise McapInputError(path, "no fps: give one (config or topic map), the file has no colada.episode fps")
    max_age_ns = int((1.5 / fps if max_age_s is None else max_age_s) * 1e9)

    starts = [rec.topics[t].times[0] for t in feature_topics]
    ends = [rec.topics[t].times[-1] for t in feature_topics]
    t0, t1 = int(max(starts)), int(min(ends))
    period_ns = 1e9 / fps
    n = int(np.floor((t1 - t0) / period_ns)) + 1 if t1 >= t0 else 0
    if n < 2:
        raise McapInputError(path, f"too short: {max(n, 0)} frame(s) at {fps} fps where all topics overlap")
    grid = t0 + np.round(np.arange(n) * period_ns).astype(np.int64)

    selected: dict[str, np.ndarray] = {}
    for key, src in topic_map.features.items():
        td = rec.topics[src.topic]
        idx = resample_indices(td.times, grid)
        age = grid - td.times[np.maximum(idx, 0)]
        bad = np.flatnonzero((idx < 0) | (age > max_age_ns))
        if bad.size:
            k = int(bad[0])
            raise McapInputError(
                path,
                f"topic {src.topic} ({key}): no message within max age {max_age_ns / 1e9:.3f} s before frame {k} "
                f"(t={grid[k] / 1e9:.3f} s; latest is {age[k] / 1e9:.3f} s old)" if idx[k] >= 0 else
                f"topic {src.topic} ({key}): no message before frame {k} (t={grid[k] / 1e9:.3f} s)",
            )
        selected[key] = idx
    if two_pass and image_topics:
        needed = {t: set() for t in image_topics}
        for key, src in topic_map.features.items():
            if src.is_image:
                needed[src.topic].update(selected[key].tolist())
        second = read_recording(path, topics=image_topics, keep=lambda t, i: i in needed[t])
        for t in image_topics:
            rec.topics[t].payloads = second.topics[t].payloads

    frames: dict[str, np.ndarray] = {}
    names: dict[str, list[str]] = {}
    png: dict[str, list[bytes]] = {}
    for key, src in topic_map.features.items():
        try:
            frames[key], entry_names, encoded = _extract(rec.topics[src.topic], src, selected[key], key)
        except Exception as exc:  # noqa: BLE001 - any decode failure is this file's problem, reported as such
            raise McapInputError(path, f"topic {src.topic} ({key}): cannot read messages: {exc}") from exc
        if entry_names is not None:
            names[key] = entry_names
        if encoded is not None:
            png[key] = encoded
    _check_image_sizes(path, frames, topic_map)
    outcome = rec.metadata.get(META_OUTCOME, {})
    return EpisodeFrames(path, fps, frames, names, info, _parse_success(outcome.get("success")), _file_sha256(path),
                         png=png)


def _check_topics(rec: Recording, topic_map: TopicMap) -> None:
    for key, src in topic_map.features.items():
        td = rec.topics.get(src.topic)
        if td is None:
            present = ", ".join(rec.all_topics) or "none"
            raise McapInputError(rec.path, f"missing topic {src.topic} (for {key}); topics in file: {present}")
        if td.schema_name not in src.schemas:
            raise McapInputError(
                rec.path, f"topic {src.topic} ({key}) has schema {td.schema_name!r}, expected one of {list(src.schemas)}"
            )
        if td._decode is None:
            raise McapInputError(rec.path, f"topic {src.topic}: no decoder for encoding {td.message_encoding!r}")
        if len(td.times) == 0:
            raise McapInputError(rec.path, f"topic {src.topic} ({key}) has no messages")
        back = np.flatnonzero(np.diff(td.times) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise McapInputError(
                rec.path,
                f"non-monotonic timestamps on {src.topic}: message {i} at {td.times[i]} ns comes after "
                f"{td.times[i - 1]} ns",
            )


def _extract(td, src, idx: np.ndarray, key: str) -> tuple[np.ndarray, list[str] | None, list[bytes] | None]:
    """Decode only the messages the grid uses (each once) and stack them; for images also the PNG bytes per
    frame when every message used is an 8-bit RGB PNG (else None)."""
    cache: dict[int, tuple[list[str] | None, np.ndarray]] = {}
    encoded: dict[int, bytes] | None = {} if td.schema_name in COMPRESSED_IMAGE_SCHEMAS else None
    for i in np.unique(idx):
        msg = td.decode(int(i))
        if src.is_image:
            if td.schema_name not in IMAGE_SCHEMAS:
                raise ValueError(f"schema {td.schema_name} is not an image schema")
            cache[int(i)] = (None, image_array(msg, td.schema_name))
            if encoded is not None:
                data = bytes(msg.data)
                if is_rgb8_png(data):
                    encoded[int(i)] = data
                else:
                    encoded = None
        elif td.schema_name in JOINT_STATE_SCHEMAS:
            cache[int(i)] = joint_vector(msg, td.schema_name, src.field, list(src.names) if src.names else None)
        else:
            vec = json_vector(msg, src.field)
            entry = list(src.names) if src.names else (list(msg[src.names_field]) if src.names_field else None)
            cache[int(i)] = (entry, vec)
    shapes = {v.shape for _, v in cache.values()}
    if len(shapes) > 1:
        what = "image size" if src.is_image else "vector length"
        raise ValueError(f"{what} changes within the episode: {sorted(shapes)}")
    arr = np.stack([cache[int(i)][1] for i in idx])
    entry_names = None if src.is_image else (cache[int(idx[0])][0] or [f"{key}_{j}" for j in range(arr.shape[1])])
    if entry_names is not None and len(entry_names) != arr.shape[1]:
        raise ValueError(f"{len(entry_names)} names for {arr.shape[1]} values")
    return arr, entry_names, None if encoded is None else [encoded[int(i)] for i in idx]


def _check_image_sizes(path: Path, frames: dict[str, np.ndarray], topic_map: TopicMap) -> None:
    sizes = {k.removeprefix("observation.images."): frames[k].shape[1:3] for k in topic_map.image_keys}
    if len(set(sizes.values())) > 1:
        listing = ", ".join(f"{cam} {h}x{w}" for cam, (h, w) in sizes.items())
        raise McapInputError(path, f"cameras of different sizes ({listing}); ACT needs one size for all cameras")


def dataset_features(ep: EpisodeFrames, video: bool) -> dict[str, dict]:
    """LeRobot feature spec for an episode's arrays."""
    feats: dict[str, dict] = {}
    for key, arr in ep.frames.items():
        if key.startswith(IMAGE_PREFIX):
            feats[key] = {"dtype": "video" if video else "image", "shape": tuple(arr.shape[1:]),
                          "names": ["height", "width", "channels"]}
        else:
            feats[key] = {"dtype": "float32", "shape": (arr.shape[1],), "names": ep.names[key]}
    return feats


def _same_features(existing: dict, wanted: dict) -> str | None:
    """Why ``wanted`` cannot be appended to a dataset with ``existing`` features (None if it can)."""
    for key, spec in wanted.items():
        have = existing.get(key)
        if have is None:
            return f"feature {key} is not in the existing dataset"
        if have["dtype"] != spec["dtype"] or tuple(have["shape"]) != tuple(spec["shape"]):
            return f"feature {key} is {have['dtype']} {tuple(have['shape'])} there, {spec['dtype']} {spec['shape']} here"
    missing = [k for k, v in existing.items() if v["dtype"] in ("float32", "image", "video") and k not in wanted
               and k not in ("timestamp",)]
    return f"features {missing} of the existing dataset are missing here" if missing else None


def expand_recordings(recordings: str | Path | Iterable[str | Path]) -> list[Path]:
    """MCAP files from a file, a folder (``*.mcap`` inside, sorted) or a list of either."""
    items = [recordings] if isinstance(recordings, (str, Path)) else list(recordings)
    out: list[Path] = []
    for item in items:
        p = Path(item)
        out.extend(sorted(p.glob("*.mcap")) if p.is_dir() else [p])
    return out


def skill_task(skill: str, override: str | None, info: dict[str, str]) -> str:
    """Task text: explicit override, else the kitchen skill's description, else the recording's task."""
    if override:
        return override
    try:
        from sim.skills import SKILLS

        if skill in SKILLS:
            return SKILLS[skill].description
    except ImportError:  # sim not importable (foreign data on a machine without the kitchen)
        pass
    if info.get("task"):
        return info["task"]
    raise ValueError(f"no task text for skill {skill!r}: not a kitchen skill and the recording has none; pass task=")


def read_episode_log(root: Path) -> list[dict]:
    path = root / EPISODES_FILE
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


MAX_LISTED_REJECTIONS = 5  # bad files a ConversionError's message names (its `rejected` holds all)


def convert(
    skill: str, recordings: str | Path | Iterable[str | Path] | None = None, config: ConvertConfig | None = None
) -> ConvertReport:
    """Convert MCAP episodes of ``skill`` (files or folders; default ``recordings/<skill>``) into, or append
    them to, ``datasets_dir/<skill>``. Raises ConversionError (nothing written) on bad input unless
    ``skip_invalid``; already converted files (same sha256) are skipped."""
    cfg = config or ConvertConfig()
    check_skill(skill)
    if not 0 <= cfg.png_compress_level <= 9:
        raise ValueError(f"png_compress_level must be a zlib level 0..9, got {cfg.png_compress_level}")
    t_start = time.perf_counter()
    topic_map = load_topic_map(cfg.topic_map)
    datasets_dir = Path(cfg.datasets_dir)
    target = datasets_dir / skill
    report = ConvertReport(skill=skill, root=target)
    files = expand_recordings(Path("recordings") / skill if recordings is None else recordings)
    if not files:
        raise ConversionError(f"no MCAP recordings found in {recordings}")
    known = {e["sha256"] for e in read_episode_log(target)}

    from tqdm import tqdm

    episodes: list[tuple[EpisodeFrames, dict]] = []  # (episode, its LeRobot features)
    for path in tqdm(files, desc=f"read {skill}", unit="file", leave=False):
        try:
            ep = load_episode(path, topic_map, cfg.fps, cfg.max_age_s)
        except McapInputError as exc:
            report.rejected.append((path, exc.problem))
            print(f"  rejected {path}: {exc.problem}")
            continue
        if ep.sha256 in known:
            report.skipped.append((path, "already in the dataset"))
            continue
        if cfg.only_success and ep.success is not True:
            report.skipped.append((path, f"success={ep.success}"))
            continue
        features = dataset_features(ep, cfg.video)
        if not cfg.video:
            _stage_png(ep, cfg.png_compress_level)
        episodes.append((ep, features))
    if report.rejected and not cfg.skip_invalid:
        listing = "; ".join(f"{p}: {why}" for p, why in report.rejected[:MAX_LISTED_REJECTIONS])
        more = len(report.rejected) - MAX_LISTED_REJECTIONS
        if more > 0:  # a folder of 100 alike files would make a 30 kB message
            listing += f"; and {more} more (ConversionError.rejected lists every one)"
        raise ConversionError(f"{len(report.rejected)} bad recording(s), nothing written: {listing}", report.rejected)
    if episodes:
        first, features = episodes[0]
        fps_set = {ep.fps for ep, _ in episodes}
        if len(fps_set) > 1:
            raise ConversionError(f"episodes have different fps {sorted(fps_set)}; pass fps= to resample all alike")
        for ep, feats in episodes[1:]:
            why = _same_features(features, feats)
            if why:
                raise ConversionError(f"{ep.path}: does not match {first.path}: {why}")
        if cfg.video:
            # LeRobot encodes with SVT-AV1, whose library prints ~60 lines of its configuration per video
            # to stderr; its own SVT_LOG variable keeps it to errors unless the user set it.
            os.environ.setdefault("SVT_LOG", "1")
            quiet_ffmpeg()
        _write(skill, target, [ep for ep, _ in episodes], features, topic_map, cfg, report)
    report.seconds = time.perf_counter() - t_start
    report.fps = episodes[0][0].fps if episodes else 0
    print(report.summary())
    return report


# LeRobot's streaming encoder was made for live recording: when its queue of frames for a camera is full
# (the encoder lags, e.g. on a busy machine) it drops the frame with a warning, and the video then has
# fewer frames than the episode. A conversion has the whole episode in memory already and may wait, so
# its queues are unbounded (0, `queue.Queue`'s "no limit"): no frame is dropped.
ENCODER_QUEUE_UNBOUNDED = 0


def _stage_png(ep: EpisodeFrames, compress_level: int) -> None:
    """PNG datasets: image statistics and PNG bytes (kept from the recording, else encoded) now, then drop the
    raw frames so that many episodes fit in memory until they are written."""
    for key in [k for k in ep.frames if k.startswith(IMAGE_PREFIX)]:
        frames = ep.frames.pop(key)
        ep.image_stats[key] = image_stats(frames)
        if key not in ep.png:
            ep.png[key] = encode_png(frames, compress_level)


def _write(
    skill: str, target: Path, episodes: list[EpisodeFrames], features: dict, topic_map: TopicMap,
    cfg: ConvertConfig, report: ConvertReport,
) -> None:
    """Build the dataset in a temp folder beside ``target`` and swap it in only when complete."""
    from datasets.utils import logging as hf_logging  # heavy imports, only when writing
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tqdm import tqdm

    from pipeline.dataset_card import write_card

    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{skill}.tmp-", dir=target.parent))
    try:
        work = tmp / skill
        repo_id = cfg.repo_id or f"colada/{skill}"
        if target.exists():
            shutil.copytree(target, work)
            meta = LeRobotDatasetMetadata(repo_id, root=work)
            why = _same_features(meta.features, features)
            if why is None and meta.fps != episodes[0].fps:
                why = f"fps {episodes[0].fps} here, {meta.fps} in the dataset"
            if why:
                raise ConversionError(f"cannot append to {target}: {why}")
            writer = (LeRobotDataset.resume(repo_id, root=work, image_writer_threads=cfg.image_writer_threads,
                                            streaming_encoding=cfg.streaming_encoding,
                                            encoder_queue_maxsize=ENCODER_QUEUE_UNBOUNDED,
                                            video_backend=video_backend())
                      if cfg.video else PngEpisodeWriter(meta))
        else:
            robot_type = cfg.robot_type or topic_map.robot_type or episodes[0].info.get("robot") or None
            writer = (LeRobotDataset.create(repo_id, fps=episodes[0].fps, features=features, root=work,
                                            robot_type=robot_type, use_videos=True,
                                            image_writer_threads=cfg.image_writer_threads,
                                            streaming_encoding=cfg.streaming_encoding,
                                            encoder_queue_maxsize=ENCODER_QUEUE_UNBOUNDED,
                                            video_backend=video_backend())
                      if cfg.video else PngEpisodeWriter(LeRobotDatasetMetadata.create(
                          repo_id, fps=episodes[0].fps, features=features, root=work, robot_type=robot_type,
                          use_videos=False)))
        log = read_episode_log(work)
        start_index = writer.meta.total_episodes
        # LeRobot embeds each episode's images with a `datasets` map, one progress bar per episode under
        # ours; they are switched off while writing and back on after, if they were on.
        bars_were_on = hf_logging.is_progress_bar_enabled()
        hf_logging.disable_progress_bar()
        try:
            for n, ep in enumerate(tqdm(episodes, desc=f"convert {skill}", unit="ep", leave=False)):
                task = skill_task(skill, cfg.task, ep.info)
                if cfg.video:
                    for t in range(ep.length):
                        frame = {key: arr[t] for key, arr in ep.frames.items()}
                        frame["task"] = task
                        writer.add_frame(frame)
                    writer.save_episode()
                else:
                    writer.save_episode(ep.frames, ep.png, ep.image_stats, task)
                    ep.png.clear()
                report.added.append(ep.path)
                report.frames += ep.length
                log.append({"episode_index": start_index + n, "source": ep.path.name, "sha256": ep.sha256,
                            "success": ep.success, "device": ep.info.get("device", "unknown"),
                            "seed": ep.info.get("seed", ""), "operator": ep.info.get("operator", ""),
                            "notes": ep.info.get("notes", ""), "frames": ep.length, "task": task})
        finally:
            writer.finalize()
            if bars_were_on:
                hf_logging.enable_progress_bar()
        (work / EPISODES_FILE).write_text("".join(json.dumps(e) + "\n" for e in log))
        write_card(work, skill)
        if target.exists():
            old = tmp / f"{skill}.old"
            target.rename(old)
        work.rename(target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
