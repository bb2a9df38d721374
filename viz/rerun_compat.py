"""Every rerun-sdk call that changes between versions, in one place (lerobot pins rerun-sdk < 0.34;
this is written against 0.33.x).

What moves between versions: the time API (``set_time`` since 0.23), columnar logging
(``send_columns`` + ``Archetype.columns``), how an .rrd is read back (``rerun.experimental.RrdReader``
in 0.33, ``rr.dataframe`` up to 0.27, ``rerun.chunk`` from 0.34) and how the viewer binary is started.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

SUPPORTED = ((0, 33), (0, 34))  # [min, max) of the rerun-sdk versions this module was written for


def check_version() -> None:
    """Fail early with a clear message under a rerun-sdk this module does not know."""
    version = tuple(int(p) for p in rr.__version__.split(".")[:2])
    if not SUPPORTED[0] <= version < SUPPORTED[1]:
        raise RuntimeError(f"viz was written for rerun-sdk {SUPPORTED[0]} <= version < {SUPPORTED[1]}, "
                           f"found {rr.__version__}; update viz/rerun_compat.py")


def new_recording(app_id: str) -> rr.RecordingStream:
    """A recording stream that buffers in memory until saved (nothing is sent anywhere)."""
    check_version()
    return rr.RecordingStream(app_id)


def set_frame(rec: rr.RecordingStream, frame: int, fps: float, offset_s: float = 0.0) -> None:
    """Put the next logs at `frame` on the `frame_index` timeline and at its time on the `time` timeline."""
    rec.set_time("frame_index", sequence=frame)
    rec.set_time("time", duration=offset_s + frame / fps)


def clear_time(rec: rr.RecordingStream) -> None:
    """Forget every timeline's current value (the next logs carry only the times set after this)."""
    rec.reset_time()


def set_clock(rec: rr.RecordingStream, timeline: str, seconds: float) -> None:
    rec.set_time(timeline, duration=seconds)


def set_sequence(rec: rr.RecordingStream, timeline: str, value: int) -> None:
    rec.set_time(timeline, sequence=value)


def frame_indexes(frames: np.ndarray, fps: float, offset_s: float = 0.0) -> list:
    """Index columns of `frames` for `send_columns`: frame_index and time, as `set_frame` sets them."""
    frames = np.asarray(frames, dtype=np.int64)
    return [rr.TimeColumn("frame_index", sequence=frames),
            rr.TimeColumn("time", duration=offset_s + frames / fps)]


def send_scalars(rec: rr.RecordingStream, entity: str, indexes: list, values: np.ndarray) -> None:
    """One scalar per index row (columnar: one call for a whole episode)."""
    rec.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))


def send_poses(rec: rr.RecordingStream, entity: str, indexes: list, translations: np.ndarray,
               quats_xyzw: np.ndarray) -> None:
    """One rigid pose per index row."""
    rec.send_columns(entity, indexes=indexes,
                     columns=rr.Transform3D.columns(translation=translations, quaternion=quats_xyzw))


def series_style(rec: rr.RecordingStream, entity: str, name: str, color: Sequence[int] | None = None,
                 step: bool = False) -> None:
    """Static name (and colour) of a time series line; `step`: hold each value until the next one
    (a state such as "stage running", not a quantity to interpolate)."""
    kwargs: dict = {"names": [name]}
    if color is not None:
        kwargs["colors"] = [list(color)]
    if step:
        kwargs["interpolation_mode"] = "StepAfter"
    rec.log(entity, rr.SeriesLines(**kwargs), static=True)


def series_points(rec: rr.RecordingStream, entity: str, name: str, color: Sequence[int], size: float = 2.0) -> None:
    rec.log(entity, rr.SeriesPoints(names=[name], colors=[list(color)], marker_sizes=[size]), static=True)


def save_rrd(rec: rr.RecordingStream, path: str | Path, blueprint: rrb.Blueprint | None) -> Path:
    """Write everything logged so far (and the blueprint) to `path`, atomically (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    try:
        rec.save(tmp, default_blueprint=blueprint)
        rec.flush()
        rec.disconnect()
        os.chmod(tmp, 0o644)  # mkstemp makes it private; an .rrd is meant to be shared
        Path(tmp).replace(path)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path


def scene_view(origin: str, name: str, eye=(0.82, -0.48, 0.42), target=(0.42, 0.0, 0.03)) -> rrb.Spatial3DView:
    """A 3D view looking at the kitchen table from the front right, z up."""
    return rrb.Spatial3DView(
        origin=origin, name=name, background=rrb.Background(kind="SolidColor", color=[40, 40, 48]),
        eye_controls=rrb.EyeControls3D(kind="Orbital", position=eye, look_target=target, eye_up=(0, 0, 1)))


# -- reading back ------------------------------------------------------------------------------------------
@dataclass
class EntitySummary:
    """What one entity holds in an .rrd: its columns, rows per timeline, instances per row."""

    columns: set[str] = field(default_factory=set)
    rows: dict[str, int] = field(default_factory=dict)  # timeline -> rows; "static" for static rows
    instances: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    """column -> (frame_index, instances) of each row on the frame_index timeline."""


@dataclass
class RrdSummary:
    entities: dict[str, EntitySummary]
    timelines: set[str]

    def under(self, prefix: str) -> dict[str, EntitySummary]:
        """Entities at or below `prefix`."""
        prefix = prefix.rstrip("/")
        return {p: e for p, e in self.entities.items() if p == prefix or p.startswith(prefix + "/")}

    def rows(self, entity: str, timeline: str = "frame_index") -> int:
        return self.entities[entity].rows.get(timeline, 0)

    def instances(self, entity: str, column: str) -> list[int]:
        """How many instances (boxes, points, ...) `column` has in each row of `entity`, in frame order."""
        return [n for _, n in sorted(self.entities[entity].instances.get(column, []))]


def _summarise(chunks) -> RrdSummary:
    entities: dict[str, EntitySummary] = {}
    timelines: set[str] = set()
    for chunk in chunks:
        batch = chunk.to_record_batch()
        path = str(chunk.entity_path)
        ent = entities.setdefault(path, EntitySummary())
        names = list(batch.schema.names)
        index = [n for n in names if _is_index(batch.schema.field(n))]
        data = [n for n in names if n not in index and not n.startswith("rerun.") and n != "RowId"]
        ent.columns.update(data)
        if not index:
            ent.rows["static"] = ent.rows.get("static", 0) + batch.num_rows
        for name in index:
            timelines.add(name)
            ent.rows[name] = ent.rows.get(name, 0) + batch.num_rows
        if "frame_index" in index:
            frames = batch.column("frame_index").to_pylist()
            for name in data:
                col = batch.column(name)
                lengths = col.value_lengths().to_pylist() if hasattr(col, "value_lengths") else [1] * len(col)
                ent.instances.setdefault(name, []).extend((f, n or 0) for f, n in zip(frames, lengths))
    return RrdSummary(entities, timelines)


def _is_index(f) -> bool:
    meta = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
    return meta.get("rerun:kind") == "index" and f.name not in ("rerun.controls.RowId", "RowId")


def read_rrd(path: str | Path) -> RrdSummary:
    """Entities, timelines and row counts of an .rrd, read with the installed rerun's own reader."""
    from rerun.experimental import RrdReader

    return _summarise(RrdReader(str(path)).store().stream().to_chunks())


# -- viewers -----------------------------------------------------------------------------------------------
class NoDisplayError(RuntimeError):
    """A native viewer was asked for on a machine without a display."""


def rerun_binary() -> str:
    """The viewer executable shipped inside the rerun-sdk wheel. Not the `rerun` console script: that is
    a Python wrapper whose child would outlive a terminate() sent to it."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.exists():
            return str(exe)
    except ImportError:
        pass
    script = Path(sys.executable).with_name("rerun")
    return str(script) if script.exists() else (shutil.which("rerun") or "rerun")


def open_command(path: str | Path) -> str:
    """What a user types to open `path` (the environment's `rerun` script)."""
    script = Path(sys.executable).with_name("rerun")
    return f"{script if script.exists() else 'rerun'} {path}"


def serve_command(path: str | Path, web_port: int, grpc_port: int) -> list[str]:
    """The web viewer and its data server on loopback only (127.0.0.1), serving `path`."""
    return [rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web_port),
            "--port", str(grpc_port), str(path)]


def serve_url(web_port: int, grpc_port: int) -> str:
    """The web viewer's address, pointed at its data server."""
    return f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy"


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def spawn_viewer(path: str | Path) -> subprocess.Popen:
    """Open the native viewer on `path` (its SDK port on loopback, a free one); refuses without a display."""
    if not has_display():
        raise NoDisplayError(f"--spawn: no display (DISPLAY and WAYLAND_DISPLAY are unset), not opening a viewer. "
                             f"Open {path} on a machine with a display (`rerun {path}`) or use --serve")
    return subprocess.Popen([rerun_binary(), "--bind", "127.0.0.1", "--port", "0", str(path)])


def serve(path: str | Path, web_port: int = 9090, grpc_port: int = 9876) -> subprocess.Popen:
    """Serve `path` in the web viewer at http://127.0.0.1:<web_port> (the caller stops the process)."""
    return subprocess.Popen(serve_command(path, web_port, grpc_port))


# -- blueprints --------------------------------------------------------------------------------------------
def blueprint(*parts: rrb.BlueprintPart, timeline: str = "time") -> rrb.Blueprint:
    """Side panels collapsed, the time cursor on the last frame (the whole run is on screen; press play
    to replay it)."""
    return rrb.Blueprint(*parts, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="collapsed", timeline=timeline, play_state="following"))


def time_series(origin: str, name: str, contents: list[str] | None = None) -> rrb.TimeSeriesView:
    """A plot whose x axis spans the whole timeline (without it, the 0.33 viewer opened some plots on a
    window of a few seconds)."""
    whole = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    return rrb.TimeSeriesView(origin=origin, name=name, contents=contents or "$origin/**",
                              axis_x=rrb.TimeAxis(view_range=whole))
