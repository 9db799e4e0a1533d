"""MCAP for the recorder, replay and tests: protobuf schemas, a channel per key, reading, recovery.

Writing: `McapWriter` keeps one channel per topic (the Zenoh key) with the protobuf
schema of the key's registry type embedded as a FileDescriptorSet (the type and all its
imports), schema encoding "protobuf", message encoding "protobuf", zstd chunks. A key
the registry does not know goes on a schema-less channel (schema id 0, message encoding
RAW_ENCODING) so nothing on the wire is lost.

Reading: `McapScan` reads records front to back and stops at the last complete record,
so it reads finished files and files cut short by a crash (kill -9, power loss) alike:
every chunk written before the cut comes back. `recover()` rewrites such a file into a
complete one (summary and index) that every MCAP tool opens.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any

from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import DecodeError, Message
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Metadata, Schema
from mcap.records import Message as McapRecordMessage
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as _Writer

from ragno.msgs import MESSAGE_TYPES, keys
from ragno.msgs.keyspec import ROOT, KeySpec

PROTOBUF = "protobuf"
RAW_ENCODING = "application/octet-stream"  # bytes of a key the registry does not know
LIBRARY = "ragno-mcap/1"
MAGIC = b"\x89MCAP0\r\n"
DEFAULT_CHUNK_SIZE = 2 * 1024 * 1024

_FDS_CACHE: dict[str, bytes] = {}
_SCHEMA_CLASSES: dict[tuple[str, bytes], type[Message]] = {}


# ----------------------------------------------------------------------- schemas
def file_descriptor_set(type_: str | type[Message]) -> bytes:
    """Serialized FileDescriptorSet of a message type and every file it imports."""
    type_name = type_ if isinstance(type_, str) else type_.DESCRIPTOR.full_name
    data = _FDS_CACHE.get(type_name)
    if data is not None:
        return data
    cls = MESSAGE_TYPES[type_] if isinstance(type_, str) else type_
    fds = FileDescriptorSet()
    seen: set[str] = set()

    def add(fd) -> None:
        # Dependencies first: some decoders build the pool in file order.
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(cls.DESCRIPTOR.file)
    data = _FDS_CACHE[type_name] = fds.SerializeToString()
    return data


def class_from_schema(name: str, data: bytes) -> type[Message]:
    """A message class built from an embedded schema alone (no generated code needed)."""
    from google.protobuf import descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for fd in FileDescriptorSet.FromString(data).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


# --------------------------------------------------------------- key -> registry
_PUBLISHED = tuple(s for s in keys.ALL if s.type_name not in ("liveliness", "queryable"))
_EXACT = {s.template: s for s in _PUBLISHED if not s.per_service}
_PER_SERVICE = tuple((s.template.split("{service}")[0], s) for s in _PUBLISHED if s.per_service)


def split_key(key: str) -> tuple[str, str] | None:
    """'ragno/<robot>/<rest>' -> (robot, rest), or None for a key outside the stack."""
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != ROOT or not parts[1]:
        return None
    return parts[1], parts[2]


def spec_for_key(key: str) -> KeySpec | None:
    """The registry entry a concrete key belongs to (health/sim -> HEALTH), or None."""
    split = split_key(key)
    if split is None:
        return None
    rest = split[1]
    spec = _EXACT.get(rest)
    if spec is not None:
        return spec
    for prefix, spec in _PER_SERVICE:
        tail = rest[len(prefix) :]
        if rest.startswith(prefix) and tail and "/" not in tail:
            return spec
    return None


def rewrite_robot(key: str, robot: str) -> str:
    """The same key for another robot (ragno/<a>/x -> ragno/<robot>/x); others unchanged."""
    split = split_key(key)
    return key if split is None else f"{ROOT}/{robot}/{split[1]}"


def seq_of(msg: Message) -> int:
    if "header" in msg.DESCRIPTOR.fields_by_name:
        return msg.header.seq & 0xFFFFFFFF  # MCAP sequence is uint32
    return 0


# ------------------------------------------------------------------------- writer
class McapWriter:
    """An MCAP file with one channel per topic, protobuf schemas embedded, zstd chunks."""

    def __init__(
        self,
        output: str | os.PathLike | IO[bytes],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        library: str = LIBRARY,
    ):
        if isinstance(output, (str, os.PathLike)):
            self._f: IO[bytes] = open(output, "wb")
            self._own = True
        else:
            self._f, self._own = output, False
        comp = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }[compression]
        self._w = _Writer(self._f, chunk_size=chunk_size, compression=comp)
        self._w.start(profile="", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.types: dict[str, str | None] = {}  # topic -> schema name (None: raw)
        self.messages = 0
        self.finished = False
        self._size = 0

    def channel(
        self,
        topic: str,
        type_name: str | None,
        metadata: dict[str, str] | None = None,
        schema: Schema | None = None,
        message_encoding: str | None = None,
        cls: type[Message] | None = None,
    ) -> int:
        """Channel id of a topic, declaring it (and its schema) on first use.

        `schema` (a record read from another file) is copied as is instead of being built
        from the generated code: recovery keeps types this build does not know.
        """
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        if type_name is None:
            cid = self._w.register_channel(
                topic, message_encoding or RAW_ENCODING, 0, metadata or {}
            )
        else:
            sid = self._schemas.get(type_name)
            if sid is None:
                if schema is not None:
                    sid = self._w.register_schema(schema.name, schema.encoding, schema.data)
                else:
                    sid = self._w.register_schema(
                        type_name, PROTOBUF, file_descriptor_set(cls or type_name)
                    )
                self._schemas[type_name] = sid
            cid = self._w.register_channel(topic, message_encoding or PROTOBUF, sid, metadata or {})
        self._channels[topic] = cid
        self.types[topic] = type_name
        return cid

    def write(
        self, channel_id: int, data: bytes, log_time: int, publish_time: int, sequence: int = 0
    ) -> None:
        self._w.add_message(channel_id, log_time, data, publish_time, sequence)
        self.messages += 1

    def write_message(
        self, topic: str, msg: Message, log_time: int, publish_time: int | None = None
    ) -> None:
        """Write a protobuf message object (derived channels, tests, tools)."""
        cid = self.channel(topic, msg.DESCRIPTOR.full_name, cls=type(msg))
        self.write(
            cid,
            msg.SerializeToString(),
            log_time,
            log_time if publish_time is None else publish_time,
            seq_of(msg),
        )

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.add_metadata(name, {k: str(v) for k, v in data.items()})

    def flush(self) -> None:
        """Close the chunk in progress and hand the bytes to the OS (survives kill -9)."""
        self._w.flush()

    @property
    def bytes_written(self) -> int:
        if not self.finished:
            try:
                self._size = self._f.tell()
            except (OSError, ValueError):  # a failed or closed stream: the last known size
                pass
        return self._size

    def finish(self) -> None:
        """Summary, index and footer; closes the file if this writer opened it."""
        if self.finished:
            return
        self.finished = True
        try:
            self._w.finish()
            self._f.flush()
            self._size = self._f.tell()
        finally:
            if self._own:
                self._f.close()

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.finish()


# ------------------------------------------------------------------------- reader
@dataclass
class RecordedMessage:
    """One message of a recording, with its channel's topic and schema."""

    topic: str
    schema_name: str | None  # protobuf full name; None on a raw channel
    encoding: str
    log_time: int  # ns, receive time (wall clock)
    publish_time: int  # ns, the message's stamp (stack clock)
    sequence: int
    data: bytes
    schema_data: bytes | None = None

    def decode(self) -> Message | None:
        """The protobuf message (generated class, else built from the embedded schema)."""
        if self.schema_name is None or self.encoding != PROTOBUF:
            return None
        cls = MESSAGE_TYPES.get(self.schema_name)
        if cls is None and self.schema_data:
            key = (self.schema_name, self.schema_data)
            cls = _SCHEMA_CLASSES.get(key)
            if cls is None:
                cls = _SCHEMA_CLASSES[key] = class_from_schema(*key)
        if cls is None:
            return None
        msg = cls()
        try:
            msg.ParseFromString(self.data)
        except DecodeError:
            return None
        return msg


@dataclass
class ScanResult:
    """What a scan found: counts per topic, time range, and whether the file was cut short."""

    messages: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    types: dict[str, str | None] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    truncated: bool = False
    complete_bytes: int = 0  # bytes up to the last complete record
    bad_chunks: int = 0


class McapScan:
    """Front-to-back reader of a complete or truncated MCAP file (see the module doc)."""

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.result = ScanResult()

    def _records(self, f: IO[bytes], size: int) -> Iterator[tuple[int, bytes]]:
        if f.read(8) != MAGIC:
            raise McapError(f"{self.path}: not an MCAP file (bad magic)")
        pos = 8
        self.result.complete_bytes = pos
        while True:
            head = f.read(9)
            if len(head) < 9:
                self.result.truncated = True  # no footer: the writer never finished
                return
            opcode, length = struct.unpack("<BQ", head)
            if pos + 9 + length > size:
                self.result.truncated = True  # the last record was cut
                return
            body = f.read(length)
            pos += 9 + length
            self.result.complete_bytes = pos
            yield opcode, body
            if opcode == Opcode.FOOTER:
                return

    def _inner(self, opcode: int, body: bytes) -> Iterable[Any]:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.CHUNK:
            try:
                return breakup_chunk(Chunk.read(stream), validate_crc=True)
            except Exception:  # noqa: BLE001 - a damaged chunk is skipped, the rest is read
                self.result.bad_chunks += 1
                return ()
        if opcode == Opcode.SCHEMA:
            return (Schema.read(stream),)
        if opcode == Opcode.CHANNEL:
            return (Channel.read(stream),)
        if opcode == Opcode.MESSAGE:
            return (McapRecordMessage.read(stream, len(body)),)
        if opcode == Opcode.METADATA:
            return (Metadata.read(stream),)
        return ()

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RecordedMessage]:
        """Every message in file order (= receive order for the recorder's files)."""
        wanted = set(topics) if topics is not None else None
        res = self.result = ScanResult()
        with open(self.path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            for opcode, body in self._records(f, size):
                for rec in self._inner(opcode, body):
                    if isinstance(rec, McapRecordMessage):
                        ch = self.channels.get(rec.channel_id)
                        if ch is None or (wanted is not None and ch.topic not in wanted):
                            continue
                        sc = self.schemas.get(ch.schema_id)
                        res.messages += 1
                        res.per_topic[ch.topic] = res.per_topic.get(ch.topic, 0) + 1
                        res.start_ns = (
                            rec.log_time
                            if res.start_ns is None
                            else min(res.start_ns, rec.log_time)
                        )
                        res.end_ns = (
                            rec.log_time if res.end_ns is None else max(res.end_ns, rec.log_time)
                        )
                        yield RecordedMessage(
                            ch.topic,
                            sc.name if sc else None,
                            ch.message_encoding,
                            rec.log_time,
                            rec.publish_time,
                            rec.sequence,
                            rec.data,
                            sc.data if sc else None,
                        )
                    elif isinstance(rec, Schema):
                        self.schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        self.channels[rec.id] = rec
                        res.types[rec.topic] = (
                            self.schemas[rec.schema_id].name
                            if rec.schema_id in self.schemas
                            else None
                        )
                    elif isinstance(rec, Metadata):
                        self.metadata[rec.name] = dict(rec.metadata)

    def scan(self) -> ScanResult:
        """Read the whole file once for its counts (see ScanResult)."""
        for _ in self.messages():
            pass
        return self.result


def recover(path: str | os.PathLike, out: str | os.PathLike) -> ScanResult:
    """Rewrite a (possibly truncated) recording into a complete file with summary and index."""
    scan = McapScan(path)
    with McapWriter(out) as w:
        ids: dict[str, int] = {}
        for m in scan.messages():
            cid = ids.get(m.topic)
            if cid is None:
                ch = next(c for c in scan.channels.values() if c.topic == m.topic)
                cid = ids[m.topic] = w.channel(
                    m.topic,
                    m.schema_name,
                    dict(ch.metadata),
                    schema=scan.schemas.get(ch.schema_id),
                    message_encoding=ch.message_encoding,
                )
            w.write(cid, m.data, m.log_time, m.publish_time, m.sequence)
        for name, data in scan.metadata.items():
            w.add_metadata(name, data)
        w.add_metadata(
            "recovery",
            {
                "source": os.fspath(path),
                "truncated": str(scan.result.truncated).lower(),
                "complete_bytes": str(scan.result.complete_bytes),
            },
        )
    return scan.result


@dataclass
class FileSummary:
    """The statistics of a finished file, from its summary section (no full read)."""

    messages: int
    start_ns: int
    end_ns: int
    per_topic: dict[str, int]
    metadata: dict[str, dict[str, str]]


def summary(path: str | os.PathLike) -> FileSummary | None:
    """Counts and time range of a complete file; None if it has no summary (truncated)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            s = reader.get_summary()
            if s is None or s.statistics is None:
                return None
            per_topic = {
                s.channels[cid].topic: n for cid, n in s.statistics.channel_message_counts.items()
            }
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            st = s.statistics
            return FileSummary(
                st.message_count, st.message_start_time, st.message_end_time, per_topic, meta
            )
    except (McapError, struct.error, OSError, ValueError):
        return None
