"""Where a view goes: headless by default (an .rrd file and the command that opens it); a native viewer
only when asked and when a display exists; the web viewer on loopback (127.0.0.1) on request."""

from __future__ import annotations

import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from viz import rerun_compat as rc


@dataclass
class ViewerConfig:
    """Output of a view."""

    save: str | None = None
    """The .rrd to write (default: outputs/viz/<name>.rrd)."""
    spawn: bool = False
    """Also open the native Rerun viewer (needs a display)."""
    serve: bool = False
    """Also serve the web viewer at http://127.0.0.1:<web_port> until interrupted."""
    web_port: int = 9090
    grpc_port: int = 9876


def finish(rec: rr.RecordingStream, blueprint: rrb.Blueprint, name: str, cfg: ViewerConfig) -> Path:
    """Write the .rrd, print how to open it, then spawn or serve if asked. Returns the .rrd path.
    Without a display, --spawn says so and carries on: the .rrd is the result either way."""
    path = Path(cfg.save) if cfg.save else Path("outputs/viz") / f"{name}.rrd"
    if path.suffix != ".rrd":
        raise ValueError(f"--save {path}: the file must end in .rrd")
    rc.save_rrd(rec, path, blueprint)
    print(f"viz: wrote {path} ({path.stat().st_size / 1e6:.1f} MB); open it with: {rc.open_command(path)}", flush=True)
    if cfg.spawn:
        try:
            rc.spawn_viewer(path)
        except rc.NoDisplayError as e:
            print(f"viz: {e}", file=sys.stderr, flush=True)
    if cfg.serve:
        # Ctrl-C stops it even when this process inherited SIGINT ignored (a job started in the
        # background by a non-interactive shell does), which would leave Python without its handler.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        proc = rc.serve(path, cfg.web_port, cfg.grpc_port)
        print(f"viz: web viewer on {rc.serve_url(cfg.web_port, cfg.grpc_port)} (loopback only); Ctrl-C stops it",
              flush=True)
        try:
            proc.wait()
        except KeyboardInterrupt:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            print("viz: web viewer stopped", flush=True)
    return path
