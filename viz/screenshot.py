"""PNG screenshots of .rrd files for the README, rendered by the real Rerun viewer without a display:
Xvfb (Debian `xvfb`) + Mesa's lavapipe Vulkan (`mesa-vulkan-drivers`) + `rerun --screenshot-to`.

    python -m viz.screenshot outputs/viz/x.rrd docs/images/x.png [--size 1600x1000]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from viz.rerun_compat import rerun_binary


def screenshot(rrd: str | Path, png: str | Path, size: str = "1600x1000", timeout_s: float = 180) -> Path:
    """Render `rrd` with its blueprint in the native viewer on a virtual display and save `png`."""
    if shutil.which("xvfb-run") is None:
        raise RuntimeError("xvfb-run not found: apt-get install xvfb mesa-vulkan-drivers")
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    w, h = size.split("x")
    cmd = ["xvfb-run", "-a", "-s", f"-screen 0 {w}x{h}x24", rerun_binary(), "--bind", "127.0.0.1", "--port", "0",
           "--renderer", "vulkan", "--window-size", size, "--screenshot-to", str(png), str(rrd)]
    # A fresh HOME: the viewer restores the blueprint it stored for an app id over the file's own.
    home = tempfile.mkdtemp(prefix="rerun-home-")
    env = {**os.environ, "WGPU_BACKEND": "vulkan", "HOME": home, "XDG_DATA_HOME": home, "XDG_CONFIG_HOME": home}
    # The 0.33 viewer writes the screenshot and then panics on exit; the PNG is what counts.
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
    finally:
        shutil.rmtree(home, ignore_errors=True)
    if not png.is_file():
        raise RuntimeError(f"no screenshot from the viewer (exit {proc.returncode}): {proc.stderr[-2000:]}")
    return png


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rrd")
    p.add_argument("png")
    p.add_argument("--size", default="1600x1000")
    a = p.parse_args()
    print(f"screenshot: {screenshot(a.rrd, a.png, a.size)}")
