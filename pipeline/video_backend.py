"""Video in LeRobot datasets: the decoder (torchcodec when its FFmpeg libraries load, else PyAV), and
FFmpeg's log level when LeRobot encodes.

The decoder is LeRobot's own choice (`get_safe_default_video_backend`), made once per process: LeRobot
makes it for every dataset it opens and, on a machine without system FFmpeg libraries, logs torchcodec's
whole load error each time (about 110 lines, one traceback per FFmpeg version it tried)."""

from __future__ import annotations

import functools
import logging


@functools.cache
def video_backend() -> str:
    """"torchcodec" or "pyav", for `LeRobotDataset(..., video_backend=...)`."""
    try:
        import torchcodec.decoders  # noqa: F401 - loads libtorchcodec and FFmpeg's libraries
    except (ImportError, OSError, RuntimeError) as exc:
        message = str(exc).strip()
        first = message.splitlines()[0] if message else type(exc).__name__
        logging.getLogger(__name__).info("torchcodec cannot be used (%s): decoding videos with PyAV", first)
        return "pyav"
    return "torchcodec"


def quiet_ffmpeg() -> None:
    """FFmpeg prints warnings and errors only, for the rest of the process.

    LeRobot's video encoders end by handing FFmpeg's log back to FFmpeg's own printer
    (`av.logging.restore_default_callback`), which prints at FFmpeg's level, INFO unless set: every later
    encode then prints the muxer's "moving the moov atom" lines and the encoder's statistics. The level
    is FFmpeg's global setting, so it holds across those hand-backs."""
    import av.logging

    av.logging.set_libav_level(av.logging.WARNING)
