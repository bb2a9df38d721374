"""Whole-episode writer for LeRobot v3.0 datasets whose images are PNG bytes inside the parquet files.

Why not LeRobot's ``add_frame``/``save_episode`` for such datasets: that path saves every image as a PNG
file, decodes 100 of them per camera again for the episode statistics and sorts every pixel into a
5000-bin histogram, then embeds the files into the parquet table row by row. Converting 3 kitchen episodes
(348 frames, 3 cameras 96x96) that way took 3.7 s on a shared 2-core box: 1.9 s image statistics, 1.1 s
PNG encoding, 0.4 s embedding. A converted episode is complete in memory, so this module writes the same
dataset in one go:

- ``data/chunk-XXX/file-XXX.parquet``: the table LeRobot's writer produces, with the schema from LeRobot's
  ``get_hf_features_from_features``, PNG bytes from the PIL call of LeRobot's ``write_image`` (byte for byte
  the same images at the same zlib level) and LeRobot's file roll-over rule;
- ``meta/``: through LeRobot's own ``LeRobotDatasetMetadata`` (``create`` or load to append,
  ``save_episode_tasks``, ``save_episode``, ``finalize``), so info, tasks, episodes and aggregated stats are
  LeRobot's;
- statistics: LeRobot's ``compute_episode_stats`` for every non-image column; for images the frames
  LeRobot samples, with exact statistics from value counts (:func:`image_stats`).

Videos are not handled here: video datasets go through LeRobot's writer (``pipeline.convert``).
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
LEROBOT_PNG_LEVEL = 6  # the zlib level LeRobot's add_frame uses for "image" features


def is_rgb8_png(data: bytes) -> bool:
    """True for a PNG that decodes to 8-bit RGB exactly (IHDR bit depth 8, colour type 2): such bytes can be
    stored as they are, without decoding and re-encoding."""
    return len(data) > 26 and data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR" and data[24] == 8 and data[25] == 2


def encode_png(frames: np.ndarray, compress_level: int = LEROBOT_PNG_LEVEL) -> list[bytes]:
    """PNG bytes of each (H, W, 3) uint8 frame, made as LeRobot's ``write_image`` makes its files (PNG encoding
    is most of a raw recording's conversion time: ~0.3 ms per 96x96 image at level 1, ~0.7 ms at 6)."""
    from PIL import Image

    out = []
    for frame in frames:
        buf = io.BytesIO()
        Image.fromarray(frame).save(buf, format="PNG", compress_level=compress_level)
        out.append(buf.getvalue())
    return out


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics of one camera's (T, H, W, 3) uint8 episode frames in LeRobot's layout: per channel,
    (3, 1, 1) float32 arrays scaled to [0, 1], ``count`` = frames sampled.

    Same frames as LeRobot's ``compute_episode_stats`` (its ``sample_indices``), but exact, from 256-bin
    value counts per channel: LeRobot's ``RunningQuantileStats`` gives the same min, max, mean and std (up to
    float32 rounding) and quantiles within one of its 5000 histogram bins, at about 20x the cost (0.18 s per
    96x96 camera per episode) because it sorts every pixel.
    """
    from lerobot.datasets.compute_stats import DEFAULT_QUANTILES, sample_indices

    sample = frames[sample_indices(len(frames))]
    counts = np.stack([np.bincount(sample[..., c].ravel(), minlength=256) for c in range(3)]).astype(np.float64)
    values = np.arange(256, dtype=np.float64)
    n = counts.sum(axis=1)
    mean = counts @ values / n
    present = counts > 0
    cumulative = np.cumsum(counts, axis=1)
    stats = {
        "min": values[np.argmax(present, axis=1)],
        "max": values[255 - np.argmax(present[:, ::-1], axis=1)],
        "mean": mean,
        "std": np.sqrt(np.maximum(counts @ values**2 / n - mean**2, 0.0)),
    }
    out = {k: (v / 255.0).astype(np.float32).reshape(3, 1, 1) for k, v in stats.items()}
    out["count"] = np.array([len(sample)])  # LeRobot's key order: min, max, mean, std, count, quantiles
    for q in DEFAULT_QUANTILES:  # the smallest value with at least a fraction q of the pixels at or below it
        quantile = values[np.argmax(cumulative >= q * n[:, None], axis=1)]
        out[f"q{int(q * 100):02d}"] = (quantile / 255.0).astype(np.float32).reshape(3, 1, 1)
    return out


class PngEpisodeWriter:
    """Appends whole episodes to a LeRobot v3.0 dataset whose image features have dtype "image".

    ``meta`` is ``LeRobotDatasetMetadata.create(..., use_videos=False)`` for a new dataset or
    ``LeRobotDatasetMetadata(repo_id, root)`` to append; call :meth:`finalize` at the end (as LeRobot's).
    """

    def __init__(self, meta: LeRobotDatasetMetadata) -> None:
        from lerobot.datasets.feature_utils import get_hf_features_from_features
        from lerobot.datasets.utils import update_chunk_file_indices

        if meta.video_keys:
            raise ValueError(f"{meta.root}: video features {meta.video_keys} need LeRobot's video writer")
        self.meta = meta
        self.schema = get_hf_features_from_features(meta.features).arrow_schema
        self._writer = None
        self._chunk, self._file = 0, 0
        if meta.episodes is not None and len(meta.episodes) > 0:  # appending: new data file, as LeRobot's resume
            last = meta.episodes[-1]
            self._chunk, self._file = update_chunk_file_indices(
                last["data/chunk_index"], last["data/file_index"], meta.chunks_size)
        self._file_start = self._next_index = meta.total_frames

    def save_episode(self, data: dict[str, np.ndarray], images: dict[str, list[bytes]],
                     stats: dict[str, dict[str, np.ndarray]], task: str) -> None:
        """Write one episode: ``data`` holds every non-image feature as a (T, ...) array, ``images`` the PNG
        bytes of every frame per image feature, ``stats`` their :func:`image_stats`."""
        from lerobot.datasets.compute_stats import compute_episode_stats

        meta = self.meta
        n = len(next(iter(data.values())))
        wanted = {k for k, v in meta.features.items() if k not in ("timestamp", "frame_index", "episode_index",
                                                                   "index", "task_index")}
        given = set(data) | set(images)
        if given != wanted or set(stats) != set(images) or any(len(v) != n for v in (*data.values(), *images.values())):
            raise ValueError(f"episode does not fit {meta.root}: features {sorted(given)}, stats {sorted(stats)}, "
                             f"dataset has {sorted(wanted)}; all need {n} frames")
        episode_index = meta.total_episodes
        meta.save_episode_tasks([task])
        frame_index = np.arange(n)
        columns = {  # the columns and dtypes LeRobot's save_episode builds
            **data,
            "timestamp": frame_index / meta.fps,
            "frame_index": frame_index,
            "episode_index": np.full(n, episode_index),
            "index": np.arange(self._next_index, self._next_index + n),
            "task_index": np.full(n, meta.get_task_index(task)),
        }
        computed = compute_episode_stats(columns, meta.features) | stats
        ep_stats = {k: computed[k] for k in meta.features}  # LeRobot's order: the episodes table's columns
        self._open_data_file(n)
        self._writer.write_table(self._table(columns, images))
        meta.save_episode(episode_index, n, [task], ep_stats, {
            "data/chunk_index": self._chunk, "data/file_index": self._file,
            "dataset_from_index": self._next_index, "dataset_to_index": self._next_index + n,
        })
        self._next_index += n

    def _open_data_file(self, n: int) -> None:
        """Open the parquet file this episode goes to, rolling over to a new one with LeRobot's rule."""
        import pyarrow.parquet as pq
        from lerobot.datasets.utils import update_chunk_file_indices

        path = self.meta.root / self.meta.data_path.format(chunk_index=self._chunk, file_index=self._file)
        if self._writer is not None:
            size_mb = path.stat().st_size / 2**20
            frames = self._next_index - self._file_start
            if size_mb + (size_mb / frames if frames else 0.0) * n >= self.meta.data_files_size_in_mb:
                self._writer.close()
                self._writer = None
                self._chunk, self._file = update_chunk_file_indices(self._chunk, self._file, self.meta.chunks_size)
                self._file_start = self._next_index
                path = self.meta.root / self.meta.data_path.format(chunk_index=self._chunk, file_index=self._file)
        if self._writer is None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(path, schema=self.schema, compression="snappy", use_dictionary=True)

    def _table(self, columns: dict[str, np.ndarray], images: dict[str, list[bytes]]):
        import pyarrow as pa

        arrays = []
        for field in self.schema:
            if field.name in images:  # datasets.Image storage; path as LeRobot's embedding leaves it
                png = images[field.name]
                arrays.append(pa.StructArray.from_arrays(
                    [pa.array(png, pa.binary()), pa.array([f"frame-{i:06d}.png" for i in range(len(png))])],
                    fields=list(field.type)))
            elif pa.types.is_fixed_size_list(field.type):
                values = columns[field.name]
                flat = pa.array(np.ascontiguousarray(values).reshape(-1), field.type.value_type)
                arrays.append(pa.FixedSizeListArray.from_arrays(flat, type=field.type))
            else:
                arrays.append(pa.array(np.asarray(columns[field.name]).reshape(-1), field.type))
        return pa.Table.from_arrays(arrays, schema=self.schema)

    def finalize(self) -> None:
        """Close the data file and LeRobot's metadata writers (idempotent)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self.meta.finalize()
