"""Data-pipeline benchmark: recording overhead per step, MCAP bytes per minute, conversion speed.

    python -m pipeline.bench_data [--skill place_bread] [--episodes 3] [--image-size 96] [--repeats 3]

Records scripted-expert episodes of the kitchen (3 cameras, 96x96 by default) with raw and with PNG
images in the MCAP, reporting the writer's share of each step, then converts them into LeRobot datasets:
raw MCAP to PNG images (at the default PNG level and at LeRobot's), PNG MCAP to PNG images (the recorded
bytes are kept) and raw MCAP to video, as frames/s and as a multiple of real time. The machine's load average is printed with each figure: on a
shared box, other jobs slow every number down.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from recorders.session import RecordingSession
from recorders.sources import ScriptedExpertSource


def _speed(frames: int, fps: int, wall: float) -> str:
    return f"{wall:.2f} s = {frames / wall:.0f} frames/s = {frames / fps / wall:.1f}x real time"


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skill", default="place_bread")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--image-size", type=int, default=96)
    parser.add_argument("--repeats", type=int, default=3,
                        help="conversions per case: fastest, median and first (with one-time setup) are reported")
    args = parser.parse_args(argv)

    # keep import time out of the timings
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: F401

    import pipeline.dataset_card  # noqa: F401
    from pipeline.convert import ConvertConfig, convert
    from pipeline.lerobot_writer import LEROBOT_PNG_LEVEL

    size = args.image_size
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for image_format in ("raw", "png"):
            out = tmp / image_format / args.skill
            session = RecordingSession(args.skill, out, image_size=(size, size), image_format=image_format)
            results = [session.record_episode(ScriptedExpertSource(), seed=i) for i in range(args.episodes)]
            fps = session.kitchen.fps
            session.close()
            steps = sum(r.steps for r in results)
            wall = sum(r.seconds for r in results)
            written = sum(r.write_seconds for r in results)
            mib = sum(p.stat().st_size for p in out.glob("*.mcap")) / 2**20
            print(f"record [{image_format} images]: {steps} steps, {wall / steps * 1e3:.1f} ms/step, of which MCAP "
                  f"writing {written / steps * 1e3:.2f} ms/step ({written / wall:.1%}); {_load()}")
            print(f"mcap size [{image_format} images, 3 x {size}x{size}]: {mib / (steps / fps) * 60:.1f} MiB per "
                  f"minute of episode")
        cases = [("raw MCAP -> PNG images", "raw", {"video": False}),
                 (f"raw MCAP -> PNG images, LeRobot's level {LEROBOT_PNG_LEVEL}", "raw",
                  {"video": False, "png_compress_level": LEROBOT_PNG_LEVEL}),
                 ("PNG MCAP -> PNG images (bytes kept)", "png", {"video": False}),
                 ("raw MCAP -> video (LeRobot default codec)", "raw", {"video": True})]
        for n, (label, source, options) in enumerate(cases):
            walls = []
            for r in range(args.repeats):
                t0 = time.perf_counter()
                report = convert(args.skill, tmp / source / args.skill,
                                 ConvertConfig(datasets_dir=tmp / f"ds-{n}-{r}", **options))
                walls.append(time.perf_counter() - t0)
            fast, median = _speed(report.frames, report.fps, min(walls)), _speed(report.frames, report.fps,
                                                                                  statistics.median(walls))
            more = f" (fastest of {len(walls)}; median {median}; first {walls[0]:.2f} s)" if len(walls) > 1 else ""
            print(f"convert [{label}]: {report.frames} frames, {fast}{more}; {_load()}")


if __name__ == "__main__":
    main()
