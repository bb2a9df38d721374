"""PNG screenshots of .rrd files for the README, rendered by the real Rerun viewer without a display:
Xvfb (Debian `xvfb`) + Mesa's lavapipe Vulkan (`mesa-vulkan-drivers`) + `rerun --screenshot-to`.

    python -m viz.screenshot outputs/viz/x.rrd docs/images/x.png [--size 1600x1000]
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from PIL import Image

from viz.rerun_compat import rerun_binary


@contextmanager
def virtual_display(width: int, height: int) -> Iterator[str]:
    """An Xvfb screen of `width` x `height` on a free display number; yields its DISPLAY."""
    if shutil.which("Xvfb") is None:
        raise RuntimeError("Xvfb not found: apt-get install xvfb mesa-vulkan-drivers")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", f"{width}x{height}x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,), stderr=subprocess.DEVNULL)
    os.close(write_fd)
    try:
        with os.fdopen(read_fd) as ready:  # Xvfb writes its display number once it accepts clients
            number = ready.readline().strip()
        if not number:
            raise RuntimeError(f"Xvfb did not start (exit {proc.poll()})")
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def park_pointer(display: str, x: int, y: int) -> None:
    """Move the pointer of `display` to (x, y). The viewer opens its window centred, under the pointer
    that starts at the screen's centre, and draws hover tooltips into the screenshot otherwise.
    (libX11 through ctypes: one call, not worth a dependency such as xdotool or python-xlib.)"""
    x11 = ctypes.CDLL(ctypes.util.find_library("X11") or "libX11.so.6")
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XDefaultRootWindow.restype = ctypes.c_ulong
    x11.XDefaultRootWindow.argtypes = [ctypes.c_void_p]
    x11.XWarpPointer.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_int, ctypes.c_int,
                                 ctypes.c_uint, ctypes.c_uint, ctypes.c_int, ctypes.c_int]
    x11.XFlush.argtypes = x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    dpy = x11.XOpenDisplay(display.encode())
    if not dpy:
        raise RuntimeError(f"cannot open X display {display}")
    try:
        x11.XWarpPointer(dpy, 0, x11.XDefaultRootWindow(dpy), 0, 0, 0, 0, x, y)
        x11.XFlush(dpy)
    finally:
        x11.XCloseDisplay(dpy)


def screenshot(rrd: str | Path, png: str | Path, size: str = "1600x1000", timeout_s: float = 180) -> Path:
    """Render `rrd` with its blueprint in the native viewer on a virtual display and save `png`."""
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    w, h = (int(v) for v in size.split("x"))
    cmd = [rerun_binary(), "--bind", "127.0.0.1", "--port", "0", "--renderer", "vulkan", "--window-size", size,
           "--screenshot-to", str(png), str(rrd)]
    # A fresh HOME: the viewer restores the blueprint it stored for an app id over the file's own.
    home = tempfile.mkdtemp(prefix="rerun-home-")
    try:
        with virtual_display(w, h) as display:
            park_pointer(display, w - 1, h - 1)
            env = {**os.environ, "DISPLAY": display, "WGPU_BACKEND": "vulkan", "HOME": home, "XDG_DATA_HOME": home,
                   "XDG_CONFIG_HOME": home}
            env.pop("WAYLAND_DISPLAY", None)
            # The 0.33 viewer writes the screenshot and then panics on exit; the PNG is what counts.
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
    finally:
        shutil.rmtree(home, ignore_errors=True)
    if not png.is_file():
        raise RuntimeError(f"no screenshot from the viewer (exit {proc.returncode}): {proc.stderr[-2000:]}")
    # The 0.33 viewer saves at twice the window size (RGBA); keep README images at `size`, RGB.
    with Image.open(png) as shot:
        if shot.size != (w, h) or shot.mode != "RGB":
            shot.convert("RGB").resize((w, h), Image.LANCZOS).save(png, optimize=True)
    return png


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rrd")
    p.add_argument("png")
    p.add_argument("--size", default="1600x1000")
    a = p.parse_args()
    print(f"screenshot: {screenshot(a.rrd, a.png, a.size)}")
