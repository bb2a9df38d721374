"""Data-pipeline benchmark: recording overhead per step, MCAP bytes per minute, conversion speed.

    python -m pipeline.bench_data [--skill place_bread] [--episodes 3] [--image-size 96] [--repeats 1]

Records scripted-expert episodes of the kitchen (3 cameras, 96x96 by default) with raw and with PNG
images in the MCAP, reporting the writer's share of each step, then converts them into LeRobot datasets:
raw MCAP to PNG images, PNG MCAP to PNG images (the recorded bytes are kept) and raw MCAP to video, as
frames/s and as a multiple of real time. The machine's load average is printed with each figure: on a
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


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skill", default="place_bread")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--image-size", type=int, default=96)
    parser.add_argument("--repeats", type=int, default=1, help="conversions per case; the fastest is reported")
    args = parser.parse_args(argv)

    # keep import time out of the timings
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: F401

    import pipeline.dataset_card  # noqa: F401
    from pipeline.convert import ConvertConfig, convert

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
        cases = [("raw MCAP -> PNG images", "raw", False), ("PNG MCAP -> PNG images (bytes kept)", "png", False),
                 ("raw MCAP -> video (LeRobot default codec)", "raw", True)]
        for label, source, video in cases:
            walls = []
            for r in range(args.repeats):
                t0 = time.perf_counter()
                report = convert(args.skill, tmp / source / args.skill,
                                 ConvertConfig(datasets_dir=tmp / f"ds-{source}-{video}-{r}", video=video))
                walls.append(time.perf_counter() - t0)
            wall = min(walls)
            spread = f", median {statistics.median(walls):.2f} s of {len(walls)}" if len(walls) > 1 else ""
            print(f"convert [{label}]: {report.frames} frames in {wall:.2f} s{spread} = {report.frames / wall:.0f} "
                  f"frames/s = {report.frames / report.fps / wall:.1f}x real time; {_load()}")


if __name__ == "__main__":
    main()
