"""Data-pipeline benchmark: recording overhead per step, MCAP bytes per minute, conversion speed.

    python -m pipeline.bench_data [--skill place_bread] [--episodes 2] [--image-size 96]

Records scripted-expert episodes of the kitchen (3 cameras, 96x96 by default) with raw and with PNG
images in the MCAP, reporting the writer's share of each step, then converts the raw recordings into a
LeRobot dataset with PNG images and with video, as frames/s and as a multiple of real time.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from recorders.session import RecordingSession
from recorders.sources import ScriptedExpertSource


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--skill", default="place_bread")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--image-size", type=int, default=96)
    args = parser.parse_args(argv)

    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: F401 - keep import time out of timings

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
                  f"writing {written / steps * 1e3:.2f} ms/step ({written / wall:.1%})")
            print(f"mcap size [{image_format} images, 3 x {size}x{size}]: {mib / (steps / fps) * 60:.1f} MiB per "
                  f"minute of episode")
        for video in (False, True):
            t0 = time.perf_counter()
            report = convert(args.skill, tmp / "raw" / args.skill,
                             ConvertConfig(datasets_dir=tmp / f"ds-{video}", video=video))
            wall = time.perf_counter() - t0
            label = "video (LeRobot default codec)" if video else "PNG images"
            print(f"convert [{label}]: {report.frames} frames in {wall:.1f} s = {report.frames / wall:.0f} frames/s "
                  f"= {report.frames / report.fps / wall:.1f}x real time")


if __name__ == "__main__":
    main()
