"""Crash safety: a recorder killed with SIGKILL loses at most ~1 s of data and `recover` repairs the file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap_helpers import write_episode

from pipeline.mcap_io import McapInputError, read_recording
from pipeline.recover import recover
from recorders.mcap_rewrite import is_complete

ROOT = Path(__file__).resolve().parents[1]

# A recorder process: the real EpisodeWriter at its natural speed, printing each step once logged.
CHILD = textwrap.dedent("""
    import sys, numpy as np
    from recorders.mcap_writer import EpisodeInfo, EpisodeWriter
    names = [f"joint{i}" for i in range(1, 8)] + ["gripper"]
    info = EpisodeInfo(skill="place_bread", task="t", fps=20, joint_names=names, camera_names=["front", "top"])
    w = EpisodeWriter(sys.argv[1], info, scene=("scene.xml", "application/xml", b"<mujoco/>"))
    img = np.zeros((96, 96, 3), np.uint8)
    for k in range(10**9):
        t = k * 50_000_000
        img[:] = k % 256
        w.log_observation(t, np.full(8, k, np.float32), {"front": img, "top": img})
        w.log_action(t, np.full(8, k, np.float32))
        print(k, t, flush=True)
""")


def _kill_recorder_after(path: Path, steps: int) -> tuple[int, int]:
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    last = (-1, -1)
    try:
        for line in proc.stdout:
            last = tuple(map(int, line.split()))
            if last[0] >= steps:
                proc.send_signal(signal.SIGKILL)
                break
        proc.wait(timeout=30)
        for line in proc.stdout:  # lines printed before the kill landed; the kill may cut the last one short
            if line.endswith("\n"):
                last = tuple(map(int, line.split()))
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    return last


def test_sigkill_loses_at_most_one_second_and_recover_repairs(tmp_path):
    path = tmp_path / "episode_000000.mcap"
    last_step, last_t = _kill_recorder_after(path, steps=150)
    assert not is_complete(path)
    with pytest.raises(McapInputError, match="truncated.*colada recover"):
        read_recording(path)

    report = recover(path)
    assert report.truncated and report.output == path
    rec = read_recording(path)  # now a valid, indexed file
    actions = rec.topics["/action"]
    assert actions.times[-1] >= last_t - 1_000_000_000, "lost more than one second of episode time"
    # every kept message is intact and in order: step k carries value k
    values = [actions.decode(i)["position"][0] for i in range(len(actions.times))]
    assert values == list(range(len(values)))
    assert len(rec.topics["/camera/front"].times) >= len(values)
    assert rec.metadata["colada.episode"]["skill"] == "place_bread"
    assert "colada.recovered" in rec.metadata and "colada.outcome" not in rec.metadata
    assert rec.attachments["scene.xml"] == b"<mujoco/>"
    assert last_step >= 150


def test_recover_file_cut_at_any_point(tmp_path):
    full = tmp_path / "full.mcap"
    write_episode(full, steps=60)
    data = full.read_bytes()
    kept = []
    for frac in (0.3, 0.6, 0.95):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        out = tmp_path / f"fixed{frac}.mcap"
        recover(cut, out)
        rec = read_recording(out)
        kept.append(len(rec.topics["/action"].times) if "/action" in rec.topics else 0)
    assert kept == sorted(kept) and kept[-1] > 0  # more file, more messages
    assert cut.read_bytes() == data[: int(len(data) * 0.95)]  # output= leaves the input untouched


def test_recover_leaves_complete_files_alone(tmp_path):
    path = tmp_path / "ok.mcap"
    write_episode(path, steps=5)
    before = path.read_bytes()
    assert not recover(path).truncated
    assert path.read_bytes() == before


@pytest.mark.parametrize("content,problem", [(b"", "empty file"), (b"hello world, not mcap", "not an MCAP file"),
                                             (b"\x89MCAP0\r\n", "nothing recoverable")])
def test_recover_rejects_unusable_input(tmp_path, content, problem):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(McapInputError, match=problem) as err:
        recover(path)
    assert str(path) in str(err.value)
    assert path.read_bytes() == content
    assert np.all([p.name == "bad.mcap" for p in tmp_path.iterdir()])  # no staging file left
