"""Demonstration recorders: sources (scripted expert, teleop devices, LeRobot robot+teleop pairs) -> one
MCAP file per episode (see recorders/mcap_writer.py for the layout)."""

from recorders.mcap_writer import EpisodeInfo, EpisodeWriter
from recorders.sources import Control, ScriptedExpertSource, Source

__all__ = ["Control", "EpisodeInfo", "EpisodeWriter", "ScriptedExpertSource", "Source"]
