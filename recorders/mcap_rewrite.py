"""Stream-copy an MCAP file record by record into a new indexed file, tolerating a truncated end.

Used to mark an episode's outcome after it was closed (MCAP cannot be appended to once finished) and
by ``pipeline.recover`` to rebuild files a killed recorder left without footer. The official
``mcap recover`` CLI is not on PyPI, hence this small copier over mcap's StreamReader and Writer.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer


def is_complete(path: str | Path) -> bool:
    """True when ``path`` is an MCAP file whose summary (index) reads, i.e. it was finished properly."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:  # noqa: BLE001 - any failure to read the index means not complete
        return False


@dataclass
class RewriteStats:
    messages: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0
    error: str = ""  # why reading stopped early ("" when the input was read to its end)


def rewrite(
    src: str | Path,
    dst: str | Path,
    *,
    replace_metadata: dict[str, dict[str, str]] | None = None,
    add_metadata: dict[str, dict[str, str]] | None = None,
) -> RewriteStats:
    """Copy ``src`` to ``dst`` (atomically; ``dst`` may equal ``src``).

    ``replace_metadata`` drops metadata records of those names and writes the given ones instead;
    ``add_metadata`` writes extra records. Reading stops at the first incomplete or corrupt record.
    """
    src, dst = Path(src), Path(dst)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".tmp", dir=dst.parent)
    tmp = Path(tmp_name)
    stats = RewriteStats()
    replace = replace_metadata or {}
    try:
        with os.fdopen(fd, "wb") as out, open(src, "rb") as f:
            writer = Writer(out, compression=CompressionType.ZSTD)
            writer.start(profile="", library="colada-rewrite")
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            try:
                # Every record, including those inside chunks, in file order; CRCs checked.
                for record in StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records:
                    if isinstance(record, Schema) and record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                    elif isinstance(record, Channel) and record.id not in channel_ids:
                        channel_ids[record.id] = writer.register_channel(
                            record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0),
                            dict(record.metadata),
                        )
                    elif isinstance(record, Message) and record.channel_id in channel_ids:
                        writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                           record.publish_time, record.sequence)
                        stats.messages += 1
                    elif isinstance(record, Metadata) and record.name not in replace:
                        writer.add_metadata(record.name, dict(record.metadata))
                        stats.metadata += 1
                    elif isinstance(record, Attachment):
                        writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type,
                                              record.data)
                        stats.attachments += 1
            except (McapError, EOFError, ValueError, OSError) as exc:  # truncation or corruption point
                stats.error = f"{type(exc).__name__}: {exc}".strip()
            for name, values in {**replace, **(add_metadata or {})}.items():
                writer.add_metadata(name, values)
                stats.metadata += 1
            writer.finish()
        stats.channels = len(channel_ids)
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)
    return stats
