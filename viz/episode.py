"""One episode in Rerun: the three cameras, joint states and actions as named time series, the 3D
scene re-created from the recorded state, skill progress and the episode's metadata.

Two sources give the same `EpisodeData`: a LeRobot dataset episode (``datasets/<skill>/``) and a raw
MCAP recording (``recordings/<skill>/episode_*.mcap``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from tqdm.auto import tqdm

from pipeline.video_backend import video_backend
from viz import rerun_compat as rc
from viz.scene3d import ProgressReplay, SceneLogger

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
STATE_COLOR, ACTION_COLOR, PREDICTED_COLOR = (31, 119, 180), (255, 127, 14), (44, 160, 44)


class VizInputError(ValueError):
    """Input the viewers cannot show; the message names the input and the problem."""


@dataclass
class Series:
    """A vector time series: frame indices (T,), values (T, D), one name per column."""

    frames: np.ndarray
    values: np.ndarray
    names: list[str]


@dataclass
class EpisodeData:
    """What an episode view shows, whatever the source."""

    title: str
    fps: float
    state: Series
    action: Series | None = None
    environment_state: Series | None = None
    images: dict[str, tuple[np.ndarray, list[np.ndarray]]] = field(default_factory=dict)  # cam -> (frames, images)
    metadata: dict[str, Any] = field(default_factory=dict)
    model_xml: str | None = None

    @property
    def n_frames(self) -> int:
        return int(self.state.frames.max()) + 1 if len(self.state.frames) else 0


@dataclass
class LogOptions:
    """How an episode is logged."""

    jpeg_quality: int | None = 90
    """Compress camera images to JPEG at this quality (None: raw pixels, bigger files)."""
    scene: bool = True
    """Draw the 3D scene (arm and objects from the MuJoCo model)."""


# -- logging ---------------------------------------------------------------------------------------------
def log_series(rec: rr.RecordingStream, entity: str, series: Series, fps: float, color, offset_s: float = 0.0,
               points: bool = False) -> None:
    """One scalar entity per named column, with the name as its series label (`points`: small dots, e.g.
    predicted chunks that overlap, over the executed lines)."""
    idx = rc.frame_indexes(series.frames, fps, offset_s)
    for j, name in enumerate(series.names):
        path = f"{entity}/{name}"
        if points:
            rc.series_points(rec, path, name, color, size=1.0)
        else:
            rc.series_style(rec, path, name, color)
        rc.send_scalars(rec, path, idx, series.values[:, j])


def log_image(rec: rr.RecordingStream, entity: str, image: np.ndarray, jpeg_quality: int | None) -> None:
    img = rr.Image(np.ascontiguousarray(image))
    rec.log(entity, img.compress(jpeg_quality=jpeg_quality) if jpeg_quality else img)


def metadata_markdown(title: str, metadata: dict[str, Any]) -> str:
    rows = "\n".join(f"| {k} | {json.dumps(v) if isinstance(v, (list, dict)) else v} |" for k, v in metadata.items())
    return f"# {title}\n\n| field | value |\n|---|---|\n{rows}\n"


def scene_for(model_xml: str | None) -> SceneLogger:
    """The 3D scene of `model_xml`, or of the current kitchen when the source carries no model."""
    if model_xml is None:
        from sim.kitchen import Kitchen

        return SceneLogger(Kitchen().model)
    return SceneLogger(mujoco.MjModel.from_xml_string(model_xml))


def log_episode(rec: rr.RecordingStream, root: str, ep: EpisodeData, options: LogOptions = LogOptions(),
                offset_s: float = 0.0) -> None:
    """Log `ep` under `root` (e.g. "episode", "demo"); `offset_s` shifts its `time` timeline."""
    log_series(rec, f"{root}/joints/state", ep.state, ep.fps, STATE_COLOR, offset_s)
    if ep.action is not None:
        log_series(rec, f"{root}/joints/action", ep.action, ep.fps, ACTION_COLOR, offset_s)
    env = ep.environment_state
    if env is not None:
        scalars = [j for j, n in enumerate(env.names) if "." not in n]  # skill progress, not object poses
        if scalars:
            log_series(rec, f"{root}/progress", Series(env.frames, env.values[:, scalars],
                                                       [env.names[j] for j in scalars]), ep.fps, None, offset_s)
    metadata = dict(ep.metadata)
    if options.scene:
        scene = scene_for(ep.model_xml)
        scene.log_static(rec, f"{root}/scene")
        env_vals = _align(env, ep.state.frames) if env is not None else None
        tracker = ProgressReplay() if env is not None else None
        scene.replay(rec, f"{root}/scene", ep.state.frames, ep.fps, offset_s, ep.state.names, ep.state.values,
                     env.names if env else None, env_vals, tracker)
        if tracker is not None:
            metadata |= _replay_check(tracker, env)
        tcp = scene.tcp_path(ep.state.values[:, : len(ARM_JOINTS)], ARM_JOINTS) if scene._tcp >= 0 else None
        if tcp is not None:
            rec.log(f"{root}/scene/tcp_path", rr.LineStrips3D([tcp], colors=[STATE_COLOR], radii=0.002), static=True)
    rec.log(f"{root}/metadata", rr.TextDocument(metadata_markdown(ep.title, metadata), media_type="text/markdown"),
            static=True)
    total = sum(len(imgs) for _, imgs in ep.images.values())
    with tqdm(total=total, desc=f"log {root} cameras", unit="img", leave=False, disable=total < 200) as bar:
        for cam, (frames, imgs) in ep.images.items():
            for f, img in zip(frames, imgs):
                rc.set_frame(rec, int(f), ep.fps, offset_s)
                log_image(rec, f"{root}/cameras/{cam}", img, options.jpeg_quality)
                bar.update()


def _replay_check(progress: ProgressReplay, env: Series) -> dict[str, str]:
    """What the 3D scene's replayed butter patches and cut show against what the recording says at its end
    (they differ when the recording started with butter or a cut already there)."""
    recorded = dict(zip(env.names, env.values[-1]))
    out = {}
    if recorded.get("butter_coverage", 0) > 0 or progress.butter_cells:
        from sim.scene import BUTTER_GRID

        out["3D scene butter cells"] = (f"{progress.butter_cells} replayed, "
                                        f"{round(recorded.get('butter_coverage', 0) * BUTTER_GRID**2)} recorded")
    if recorded.get("cut_depth", 0) > 0 or progress.cut_depth:
        out["3D scene cut depth"] = f"{progress.cut_depth:.2f} replayed, {recorded.get('cut_depth', 0):.2f} recorded"
    return out


def _align(series: Series, frames: np.ndarray) -> np.ndarray:
    """`series` values at `frames` (the latest sample at or before each frame)."""
    pos = np.searchsorted(series.frames, frames, side="right") - 1
    return series.values[np.clip(pos, 0, len(series.frames) - 1)]


def episode_column(root: str, cameras: Sequence[str], extra: Sequence[rrb.View] = (), name: str | None = None) -> rrb.Vertical:
    """Blueprint column of one episode: cameras, 3D scene, joint plots, progress and metadata."""
    cams = rrb.Horizontal(*[rrb.Spatial2DView(origin=f"{root}/cameras/{c}", name=c) for c in cameras])
    plots = rrb.Horizontal(
        rc.time_series(f"{root}/joints/state", name="joint states"),
        rc.time_series(f"{root}/joints", contents=[f"{root}/joints/action/**", f"{root}/joints/predicted/**"],
                           name="actions"),
    )
    bottom = rrb.Horizontal(rc.time_series(f"{root}/progress", name="progress"), *extra,
                            rrb.TextDocumentView(origin=f"{root}/metadata", name="metadata"))
    return rrb.Vertical(cams, rc.scene_view(f"{root}/scene", f"{name or root}: 3D scene"), plots,
                        bottom, row_shares=[2, 3, 2, 2])


def episode_blueprint(root: str, cameras: Sequence[str]) -> rrb.Blueprint:
    return rc.blueprint(episode_column(root, cameras))


# -- sources ---------------------------------------------------------------------------------------------
def load_dataset_episode(skill: str, episode: int, datasets_dir: str | Path = "datasets") -> EpisodeData:
    """Episode `episode` of the LeRobot dataset `datasets_dir/skill`."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    root = Path(datasets_dir) / skill
    if not (root / "meta" / "info.json").is_file():
        parent = Path(datasets_dir)
        have = sorted(p.name for p in parent.iterdir() if (p / "meta" / "info.json").is_file()) if parent.is_dir() else []
        raise VizInputError(f"no dataset for skill {skill!r}: {root} is not a LeRobot dataset; "
                            f"datasets in {parent}: {', '.join(have) or 'none'} (convert recordings first)")
    meta = LeRobotDatasetMetadata(f"local/{skill}", root=root)
    if not 0 <= episode < meta.total_episodes:
        raise VizInputError(f"dataset {root} has no episode {episode}: it has {meta.total_episodes} "
                            f"episode(s), indices 0..{meta.total_episodes - 1}")
    ds = LeRobotDataset(f"local/{skill}", root=root, episodes=[episode], video_backend=video_backend())
    feats = meta.features
    cams = [k for k in feats if k.startswith("observation.images.")]
    columns: dict[str, list] = {k: [] for k in ("frame_index", "observation.state", "action",
                                                 "observation.environment_state", *cams) if k in feats}
    for i in tqdm(range(len(ds)), desc=f"read {skill} episode {episode}", unit="frame", leave=False):
        item = ds[i]
        for k in columns:
            v = item[k].numpy()
            if k in cams:
                v = (np.clip(v.transpose(1, 2, 0), 0, 1) * 255).round().astype(np.uint8)
            columns[k].append(v)
    frames = np.asarray(columns.pop("frame_index"), dtype=np.int64).reshape(-1)

    def series(key: str) -> Series | None:
        if key not in columns:
            return None
        values, names = np.stack(columns[key]).astype(np.float64), list(feats[key]["names"])
        if key == "observation.environment_state" and names == [f"{key}_{j}" for j in range(len(names))]:
            from sim.kitchen import Kitchen  # converted without entry names: the kitchen's, when the width fits

            kitchen = Kitchen.environment_state_names()
            names = kitchen if len(kitchen) == len(names) else names
        return Series(frames, values, names)

    info = _colada_episode_info(root, episode)
    ep_meta = meta.episodes[episode]
    tasks = ep_meta.get("tasks")
    metadata = {"source": f"LeRobot dataset {root}", "skill": skill, "episode_index": episode,
                "frames": len(frames), "fps": meta.fps, "robot_type": meta.robot_type,
                "task": tasks[0] if isinstance(tasks, list) and tasks else tasks, **info}
    return EpisodeData(
        title=f"{skill} episode {episode} (dataset)", fps=meta.fps, state=series("observation.state"),
        action=series("action"), environment_state=series("observation.environment_state"),
        images={k.removeprefix("observation.images."): (frames, columns[k]) for k in cams}, metadata=metadata,
    )


def _colada_episode_info(root: Path, episode: int) -> dict[str, Any]:
    """The converter's per-episode record (source MCAP, seed, device, success), when there is one."""
    from pipeline.convert import EPISODES_FILE, read_episode_log

    if not (root / EPISODES_FILE).exists():
        return {}
    for rec in read_episode_log(root):
        if rec.get("episode_index") == episode:
            return {k: v for k, v in rec.items() if k not in ("episode_index", "task", "frames")}
    return {}


def load_mcap_episode(path: str | Path) -> EpisodeData:
    """A colada MCAP recording (or any MCAP with joint-state and image topics)."""
    from pipeline.mcap_io import (IMAGE_SCHEMAS, JOINT_STATE_SCHEMAS, McapInputError, image_array, joint_vector,
                                  json_vector, read_recording)
    from recorders.mcap_writer import META_EPISODE, META_OUTCOME, TOPIC_ACTION, TOPIC_ENV_STATE

    try:
        rec = read_recording(path)
    except McapInputError as e:
        raise VizInputError(str(e)) from e
    info, outcome = rec.metadata.get(META_EPISODE, {}), rec.metadata.get(META_OUTCOME, {})
    joints = [t for t, d in rec.topics.items() if d.schema_name in JOINT_STATE_SCHEMAS and len(d.times)]
    if not joints:
        raise VizInputError(f"{path}: no joint-state topic ({', '.join(JOINT_STATE_SCHEMAS)}) with messages; "
                            f"topics: {', '.join(rec.all_topics) or 'none'}")
    fps = float(info.get("fps") or 0) or _rate(rec.topics[joints[0]].times)
    t0 = min(int(d.times[0]) for d in rec.topics.values() if len(d.times))

    def frames_of(times: np.ndarray) -> np.ndarray:
        return np.round((times - t0) * fps / 1e9).astype(np.int64)

    js = rec.topics[joints[0]]
    decoded = [joint_vector(js.decode(i), js.schema_name, "position", None) for i in range(len(js.times))]
    state = Series(frames_of(js.times), np.stack([v for _, v in decoded]).astype(np.float64), decoded[0][0])
    action = env = None
    if TOPIC_ACTION in rec.topics and len(rec.topics[TOPIC_ACTION].times):
        td = rec.topics[TOPIC_ACTION]
        msgs = [td.decode(i) for i in range(len(td.times))]
        action = Series(frames_of(td.times), np.stack([json_vector(m, "position") for m in msgs]).astype(np.float64),
                        list(msgs[0].get("names") or [f"action_{j}" for j in range(len(msgs[0]["position"]))]))
    if TOPIC_ENV_STATE in rec.topics and len(rec.topics[TOPIC_ENV_STATE].times):
        td = rec.topics[TOPIC_ENV_STATE]
        values = np.stack([json_vector(td.decode(i), "values") for i in range(len(td.times))]).astype(np.float64)
        env = Series(frames_of(td.times), values, _env_names(values.shape[1]))
    images = {}
    for topic, td in rec.topics.items():
        if td.schema_name in IMAGE_SCHEMAS and len(td.times):
            images[topic.rstrip("/").split("/")[-1]] = (
                frames_of(td.times), [image_array(td.decode(i), td.schema_name) for i in range(len(td.times))])
    xml = rec.attachments.get("scene.xml")
    metadata = {"source": f"MCAP {Path(path)}", **info, **{f"outcome.{k}": v for k, v in outcome.items()},
                "topics": rec.all_topics}
    return EpisodeData(title=f"{info.get('skill', Path(path).stem)} {Path(path).name} (MCAP)", fps=fps, state=state,
                       action=action, environment_state=env, images=images, metadata=metadata,
                       model_xml=_usable_model(xml))


def _rate(times: np.ndarray) -> float:
    if len(times) < 2:
        raise VizInputError("cannot tell the frame rate: no fps in the episode metadata and fewer than two messages")
    return float(round(1e9 / np.median(np.diff(times))))


def _env_names(n: int) -> list[str]:
    from sim.kitchen import Kitchen

    names = Kitchen.environment_state_names()
    return names if len(names) == n else [f"env_{j}" for j in range(n)]


def _usable_model(xml: bytes | None) -> str | None:
    """The recording's attached MuJoCo scene if it compiles to something with bodies (else: the kitchen)."""
    if not xml:
        return None
    try:
        model = mujoco.MjModel.from_xml_string(xml.decode())
    except (ValueError, UnicodeDecodeError):
        return None
    return xml.decode() if model.nbody > 1 else None
