"""Reading MCAP episodes: file checks with clear errors, message decoding, topic-to-array extraction.

Decodes foxglove protobuf schemas (``foxglove.JointStates``, ``foxglove.RawImage``,
``foxglove.CompressedImage``), ROS 2 ``sensor_msgs/msg/{JointState,Image,CompressedImage}`` (through
mcap-ros2-support) and JSON channels.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Schema

MCAP_MAGIC = b"\x89MCAP0\r\n"

JOINT_STATE_SCHEMAS = ("foxglove.JointStates", "sensor_msgs/msg/JointState")
RAW_IMAGE_SCHEMAS = ("foxglove.RawImage", "sensor_msgs/msg/Image")
COMPRESSED_IMAGE_SCHEMAS = ("foxglove.CompressedImage", "sensor_msgs/msg/CompressedImage")
IMAGE_SCHEMAS = RAW_IMAGE_SCHEMAS + COMPRESSED_IMAGE_SCHEMAS


class McapInputError(ValueError):
    """A recording that cannot be used; the message names the file and the problem."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path, self.problem = Path(path), problem
        super().__init__(f"{path}: {problem}")


class ProtobufDecoderFactory(DecoderFactory):
    """Decodes protobuf messages from the FileDescriptorSet stored in each schema record.

    Hand-written (a dozen lines over google.protobuf) instead of adding mcap-protobuf-support as one more
    dependency: protobuf itself already comes with the foxglove SDK.
    """

    def decoder_for(self, message_encoding: str, schema: Schema | None):
        if message_encoding != "protobuf" or schema is None or schema.encoding != "protobuf":
            return None
        cls = _protobuf_class(schema.name, schema.data)
        return cls.FromString


@lru_cache(maxsize=64)
def _protobuf_class(name: str, data: bytes):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(data).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


class JsonDecoderFactory(DecoderFactory):
    """JSON channels (mcap ships no JSON decoder)."""

    def decoder_for(self, message_encoding: str, schema: Schema | None):
        return json.loads if message_encoding == "json" else None


def decoder_factories() -> list[DecoderFactory]:
    from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

    return [ProtobufDecoderFactory(), Ros2DecoderFactory(), JsonDecoderFactory()]


def check_file(path: str | Path) -> Path:
    """Raise :class:`McapInputError` unless ``path`` is a non-empty file starting with the MCAP magic."""
    path = Path(path)
    if not path.is_file():
        raise McapInputError(path, "no such file")
    size = path.stat().st_size
    if size == 0:
        raise McapInputError(path, "empty file")
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise McapInputError(path, "not an MCAP file (bad magic bytes)")
    return path


@dataclass
class TopicData:
    """All messages of one topic in file order: log times (ns) and the undecoded payloads that were kept."""

    topic: str
    schema_name: str
    message_encoding: str
    times: np.ndarray  # int64 ns, every message
    payloads: dict[int, bytes]  # message index -> payload, for the messages kept
    _decode: Any = field(repr=False, default=None)

    def decode(self, i: int) -> Any:
        return self._decode(self.payloads[i])


@dataclass
class Recording:
    """An indexed MCAP file read into memory (payloads stay encoded until asked for)."""

    path: Path
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    topics: dict[str, TopicData]  # the topics asked for (all when none were named)
    all_topics: list[str]  # every topic with a channel in the file


def read_recording(
    path: str | Path, topics: Iterable[str] | None = None, keep: Callable[[str, int], bool] | None = None
) -> Recording:
    """Read an indexed (finished) MCAP file; truncated, corrupt or non-MCAP input raises McapInputError.

    All log times are read; ``keep(topic, index)`` says which payloads to hold in memory (default: all),
    so a large recording can be read in two passes: times first, then only the messages a frame uses.
    """
    path = check_file(path)
    factories = decoder_factories()
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=factories)
            try:
                summary = reader.get_summary()
            except Exception as exc:  # noqa: BLE001 - mcap raises several types for a missing footer
                raise McapInputError(
                    path, f"truncated or unfinished MCAP (no valid footer/summary: {exc}); run `colada recover {path}`"
                ) from exc
            if summary is None:
                raise McapInputError(path, f"truncated or unfinished MCAP (no summary); run `colada recover {path}`")
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
            wanted = None if topics is None else set(topics)
            acc: dict[str, tuple[Schema | None, Any, list[int], dict[int, bytes]]] = {}
            for schema, channel, message in reader.iter_messages(topics=wanted, log_time_order=False):
                entry = acc.get(channel.topic)
                if entry is None:
                    entry = acc[channel.topic] = (schema, channel, [], {})
                elif entry[1].id != channel.id and (entry[0] and entry[0].name) != (schema and schema.name):
                    raise McapInputError(path, f"topic {channel.topic} has channels with different schemas "
                                               f"({entry[0] and entry[0].name}, {schema and schema.name})")
                if keep is None or keep(channel.topic, len(entry[2])):
                    entry[3][len(entry[2])] = message.data
                entry[2].append(message.log_time)
    except McapInputError:
        raise
    except Exception as exc:  # noqa: BLE001 - mcap, zstd/lz4 and struct errors all mean a corrupt file
        raise McapInputError(path, f"corrupt MCAP: {type(exc).__name__}: {exc}") from exc
    out: dict[str, TopicData] = {}
    for topic, (schema, channel, times, payloads) in acc.items():
        decode = _decoder(factories, channel.message_encoding, schema)
        out[topic] = TopicData(
            topic=topic,
            schema_name=schema.name if schema is not None else "",
            message_encoding=channel.message_encoding,
            times=np.asarray(times, dtype=np.int64),
            payloads=payloads,
            _decode=decode,
        )
    # Topics with channels but no messages still tell which schema a topic has.
    for channel in summary.channels.values():
        if channel.topic not in out and (wanted is None or channel.topic in wanted):
            schema = summary.schemas.get(channel.schema_id)
            out[channel.topic] = TopicData(
                channel.topic, schema.name if schema else "", channel.message_encoding, np.zeros(0, np.int64), {},
                _decoder(factories, channel.message_encoding, schema),
            )
    all_topics = sorted({c.topic for c in summary.channels.values()})
    return Recording(path=path, metadata=metadata, attachments=attachments, topics=out, all_topics=all_topics)


def _decoder(factories: list[DecoderFactory], encoding: str, schema: Schema | None):
    for factory in factories:
        dec = factory.decoder_for(encoding, schema)
        if dec is not None:
            return dec
    return None


# -- message -> array ---------------------------------------------------------------------------------------
def joint_vector(msg: Any, schema_name: str, field_name: str, names: list[str] | None) -> tuple[list[str], np.ndarray]:
    """(joint names, values of ``field_name``) from foxglove.JointStates or sensor_msgs/msg/JointState."""
    if schema_name == "foxglove.JointStates":
        all_names = [j.name for j in msg.joints]
        values = [float(getattr(j, field_name)) for j in msg.joints]
    else:  # ROS 2 JointState: parallel arrays name/position/velocity/effort
        all_names = list(msg.name)
        values = [float(v) for v in getattr(msg, field_name)]
    if names is None:
        return all_names, np.asarray(values, dtype=np.float32)
    index = {n: i for i, n in enumerate(all_names)}
    missing = [n for n in names if n not in index]
    if missing:
        raise KeyError(f"joints {missing} not in message (has {all_names})")
    return list(names), np.asarray([values[index[n]] for n in names], dtype=np.float32)


def json_vector(msg: dict, field_path: str) -> np.ndarray:
    """Values at a dotted ``field_path`` of a JSON message as a float32 vector."""
    value: Any = msg
    for part in field_path.split("."):
        value = value[part]
    return np.asarray(value, dtype=np.float32).reshape(-1)


def image_array(msg: Any, schema_name: str) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image from a raw or compressed image message."""
    if schema_name in COMPRESSED_IMAGE_SCHEMAS:
        from PIL import Image

        with Image.open(io.BytesIO(bytes(msg.data))) as im:
            return np.asarray(im if im.mode == "RGB" else im.convert("RGB"))
    h, w, step, enc = int(msg.height), int(msg.width), int(msg.step), str(msg.encoding).lower()
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "8uc3": 3}.get(enc)
    if channels is None:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}")
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if buf.size < h * step:
        raise ValueError(f"image data has {buf.size} bytes, expected {h * step} ({h} rows of {step})")
    img = buf[: h * step].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
    if channels == 1:
        img = np.repeat(img, 3, axis=2)
    elif enc.startswith("bgr"):
        img = img[:, :, 2::-1]
    return np.ascontiguousarray(img[:, :, :3])
