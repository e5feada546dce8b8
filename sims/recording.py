"""MCAP recordings: JSON and Foxglove messages, written by a thread of their own.

MCAP (the format Foxglove, ROS 2 and most robotics log tools read) holds *channels* (a topic, a
message encoding, a schema) and time-stamped *messages*. A channel is either ``json`` with a
``jsonschema`` schema (:meth:`McapRecorder.add_channel`: Foxglove plots any numeric field) or one
of Foxglove's own message types (:meth:`McapRecorder.add_foxglove_channel`: ``protobuf`` with the
schema Foxglove's SDK registers, e.g. ``foxglove.FrameTransforms``, which its 3D panel draws).

Besides messages a file holds *attachments* (:meth:`McapRecorder.add_attachment`, e.g. the
robot's URDF) and *latched* messages (``log(..., latched=True)``): both written again at the
start of every file of a split recording. *Derivations* (:meth:`McapRecorder.derive`) turn each
message of one topic into messages of others on the writer thread, so whoever logs (a control
loop) pays nothing for them.

:class:`McapRecorder` never blocks its callers: :meth:`McapRecorder.log` puts the message on a
bounded queue (a full queue drops it and counts the drop) and a writer thread encodes, chunks
(zstd), writes and flushes. Every ``flush_s`` the chunk in progress is closed and written and the
file fsync'ed, so a process killed with SIGKILL loses at most the last ``flush_s`` (plus what was
still queued). A file cut off that way has no summary section: :func:`recover` rewrites it as a
complete MCAP with every message the cut file held whole, and :func:`read_messages` reads either.

Times: ``log_time`` in ns, on whatever clock the caller names (the service: Unix time; the runner:
simulated time from 0).
"""

from __future__ import annotations

import json
import logging
import math
import os
import queue
import struct
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel
from zstandard import ZstdError

log = logging.getLogger(__name__)

#: The 8 bytes every MCAP file starts and (when finished) ends with.
MCAP_MAGIC = b"\x89MCAP0\r\n"
PROFILE = ""  # no ROS profile: plain JSON channels
_STOP = object()

Payload = bytes | str | BaseModel | Mapping[str, Any] | Callable[[], Any]


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays as lists and non-finite floats as ``None`` (strict JSON)."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return value


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """A JSON schema with every local ``$ref`` to ``#/$defs/...`` replaced by its definition and
    the ``$defs`` removed (pydantic writes ``$ref``\\ s; a flat schema is what every MCAP viewer
    understands)."""
    defs = schema.get("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                merged = dict(walk(defs[ref.removeprefix("#/$defs/")]))
                merged.update({k: walk(v) for k, v in node.items() if k != "$ref"})
                return merged
            return {k: walk(v) for k, v in node.items() if k != "$defs"}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    return walk(schema)


def model_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The flat JSON schema of a pydantic model (serialisation mode: what it dumps)."""
    return inline_refs(model.model_json_schema(mode="serialization"))


def _encode(message: Payload) -> bytes:
    if callable(message) and not isinstance(message, BaseModel | Mapping):
        message = message()  # deferred: built here, on the writer thread
    if isinstance(message, bytes):
        return message
    if isinstance(message, str):
        return message.encode()
    if isinstance(message, BaseModel):
        return message.model_dump_json().encode()
    if not isinstance(message, Mapping) and callable(getattr(message, "encode", None)):
        return message.encode()  # a Foxglove SDK message: its protobuf encoding
    return json.dumps(jsonable(message), separators=(",", ":"), allow_nan=False).encode()


@dataclass
class RecorderStats:
    """What a recorder has done so far.

    Attributes:
        written: messages written.
        dropped: messages dropped (queue full, size limit reached, or after close).
        files: the files written to, in order.
        bytes: bytes in the files written so far (as of the last flush).
        error: the writer's error, if it stopped on one.
    """

    written: int = 0
    dropped: int = 0
    files: list[Path] = field(default_factory=list)
    bytes: int = 0
    error: str = ""


@dataclass(frozen=True)
class _Channel:
    topic: str
    schema_name: str
    schema: bytes
    message_encoding: str = "json"
    schema_encoding: str = "jsonschema"


@dataclass(frozen=True)
class _Attachment:
    name: str
    media_type: str
    data: bytes
    log_time_ns: int


#: A derivation: the encoded message and its log time (ns) -> ``(topic, message)`` pairs.
Derivation = Callable[[bytes, int], "list[tuple[str, Any]]"]


class McapRecorder:
    """Records JSON messages to MCAP from a writer thread.

    Args:
        path: the file to write, or a function giving the next file's path each time one is
            started (then a file that reaches ``max_file_bytes`` is finished and the next one
            started, with every channel again).
        flush_s: the longest a message waits before it is in the file (closing the chunk in
            progress, flushing and fsync'ing), s.
        max_file_bytes: finish a file once it is this big, bytes (None: no limit). With a fixed
            ``path``, messages after that are dropped.
        queue_size: messages waiting at most; more are dropped (or, with ``block``, wait).
        chunk_size: a chunk is also closed at this size, bytes.
        metadata: written once per file as an MCAP metadata record named ``sloshless``.
        block: :meth:`log` waits for room in the queue instead of dropping (for a loop that is
            not real time, the runner's).
    """

    def __init__(self, path: Path | Callable[[], Path], *, flush_s: float = 0.5,
                 max_file_bytes: int | None = None, queue_size: int = 8192,
                 chunk_size: int = 512 * 1024,
                 metadata: Mapping[str, str] | None = None, block: bool = False) -> None:
        if not (flush_s > 0 and math.isfinite(flush_s)):
            raise ValueError("flush_s must be a positive number of seconds")
        self._next_path = path if callable(path) else None
        self._first_path = None if callable(path) else Path(path)
        self.flush_s = float(flush_s)
        self.max_file_bytes = max_file_bytes
        self.chunk_size = int(chunk_size)
        self.metadata = dict(metadata or {})
        self.block = block
        self.stats = RecorderStats()
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._channels: dict[str, _Channel] = {}
        self._attachments: list[_Attachment] = []
        self._latched: dict[str, tuple[bytes, int, int]] = {}  # topic: data, log, publish time
        self._derivations: dict[str, list[Derivation]] = {}
        self.derive_errors = 0
        self._closed = False
        self._full = False  # a fixed path reached its size limit
        self._file = None
        self._writer: Writer | None = None
        self._ids: dict[str, int] = {}
        self._finished_bytes = 0  # of the files finished (retention may have deleted some)
        self._open_file()  # in the caller: a path that cannot be written fails here, loudly
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    @property
    def path(self) -> Path | None:
        """The file being written now."""
        return self.stats.files[-1] if self.stats.files else None

    # ----------------------------------------------------------------- any thread
    def add_channel(self, topic: str, schema_name: str, schema: Mapping[str, Any] | bytes, *,
                    message_encoding: str = "json", schema_encoding: str = "jsonschema") -> None:
        """Declare ``topic`` with its schema: by default JSON messages and a JSON schema (a
        mapping); else ``schema`` is the schema's bytes in ``schema_encoding``. Messages on a
        topic not declared are dropped. Declaring a topic again with the same schema does
        nothing."""
        data = schema if isinstance(schema, bytes) else json.dumps(schema, sort_keys=True).encode()
        ch = _Channel(topic, schema_name, data, message_encoding, schema_encoding)
        if self._channels.get(topic) == ch:
            return
        if topic in self._channels:
            raise ValueError(f"channel {topic!r} already declared with another schema")
        self._channels[topic] = ch
        self._put(("channel", ch))

    def add_foxglove_channel(self, topic: str, message_type: type) -> None:
        """Declare ``topic`` for one of Foxglove's message types (``foxglove.messages``, e.g.
        ``FrameTransforms``): protobuf messages with the schema the SDK registers for it."""
        schema = message_type.get_schema()
        self.add_channel(topic, schema.name, bytes(schema.data),
                         message_encoding=schema.encoding, schema_encoding=schema.encoding)

    def add_attachment(self, name: str, data: bytes, media_type: str,
                       log_time_ns: int = 0) -> None:
        """Attach ``data`` (e.g. ``robot.urdf``, ``application/xml``) to the file being written
        and to every later file of the recording."""
        att = _Attachment(name, media_type, bytes(data), int(log_time_ns))
        self._attachments.append(att)
        self._put(("attachment", att))

    def derive(self, topic: str, derivation: Derivation) -> None:
        """After each message on ``topic`` is written, write the ``(topic, message)`` pairs
        ``derivation(encoded message, log time ns)`` returns, at the same log time (on the
        writer thread; the topics must be declared). One that raises is logged and counted in
        :attr:`derive_errors`; recording goes on."""
        self._derivations.setdefault(topic, []).append(derivation)

    def log(self, topic: str, message: Payload, log_time_ns: int,
            publish_time_ns: int | None = None, *, latched: bool = False) -> bool:
        """Queue one message (encoded on the writer thread: a pydantic model, a mapping, a
        Foxglove SDK message, JSON text or bytes, or a function returning one of those, called
        on the writer thread). Never blocks (unless the recorder was made with ``block``).
        A ``latched`` message (the latest of its topic) is written again at the start of every
        later file.

        Returns:
            Whether it was queued (False: dropped, and counted).
        """
        if self._closed or self._full or topic not in self._channels:
            self.stats.dropped += 1
            return False
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        return self._put(("msg", topic, message, int(log_time_ns), int(pub), latched))

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued, finish the file (summary and footer) and join the thread.
        Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error("the MCAP writer did not finish within %.1f s", timeout_s)

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _put(self, item: tuple) -> bool:
        try:
            self._queue.put(item, block=self.block)
            return True
        except queue.Full:
            self.stats.dropped += 1
            return False

    # ----------------------------------------------------------------- writer thread
    def _open_file(self) -> None:
        path = self._first_path if self._next_path is None else self._next_path()
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "wb")  # noqa: SIM115 (closed in _finish_file)
        self._writer = Writer(self._file, chunk_size=self.chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="sloshless")
        if self.metadata:
            self._writer.add_metadata("sloshless", self.metadata)
        self._ids = {}
        for ch in list(self._channels.values()):
            self._register(ch)
        self._attached: set[_Attachment] = set()
        for att in list(self._attachments):
            self._attach(att)
        for topic, (data, t, pub) in self._latched.items():
            self._writer.add_message(self._ids[topic], log_time=t, data=data, publish_time=pub)
        self.stats.files.append(path)

    def _register(self, ch: _Channel) -> None:
        if ch.topic in self._ids:  # declared again by a rotation before its queued declaration
            return
        sid = self._writer.register_schema(ch.schema_name, ch.schema_encoding, ch.schema)
        self._ids[ch.topic] = self._writer.register_channel(ch.topic, ch.message_encoding, sid)

    def _attach(self, att: _Attachment) -> None:
        if att in self._attached:  # written by a rotation before its queued item
            return
        self._attached.add(att)
        self._writer.add_attachment(create_time=time.time_ns(), log_time=att.log_time_ns,
                                    name=att.name, media_type=att.media_type, data=att.data)

    def _flush(self) -> None:
        self._writer.flush()
        os.fsync(self._file.fileno())
        size = self._file.tell()
        self.stats.bytes = self._finished_bytes + size
        if self.max_file_bytes is not None and size >= self.max_file_bytes:
            self._finish_file()
            if self._next_path is None:
                self._full = True
                log.warning("recording %s reached its size limit (%d bytes): not recording "
                            "further", self.path, self.max_file_bytes)
            else:
                self._open_file()

    def _finish_file(self) -> None:
        if self._writer is None:
            return
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._finished_bytes += self._file.tell()
        self._file.close()
        self.stats.bytes = self._finished_bytes
        self._writer = None

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_s
        dirty = False
        try:
            while True:
                try:
                    item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None and self._writer is not None:
                    dirty |= self._handle(item)
                if time.monotonic() >= next_flush:
                    if dirty and self._writer is not None:
                        self._flush()
                        dirty = False
                    next_flush = time.monotonic() + self.flush_s
        except Exception as exc:  # a full disk, say: stop recording, never the caller
            self.stats.error = f"{type(exc).__name__}: {exc}"
            self._full = True
            log.exception("MCAP recording stopped")
        finally:
            try:
                self._finish_file()
            except Exception:
                log.exception("finishing the MCAP file")

    def _handle(self, item: tuple) -> bool:
        if item[0] == "channel":
            self._register(item[1])
            return True
        if item[0] == "attachment":
            self._attach(item[1])
            return True
        _, topic, message, t, pub, latched = item
        data = self._write(topic, message, t, pub)
        if data is None:
            return False
        if latched:
            self._latched[topic] = (data, t, pub)
        for derivation in self._derivations.get(topic, ()):
            try:
                derived = derivation(data, t)
            except Exception:
                self.derive_errors += 1
                if self.derive_errors == 1:
                    log.exception("deriving messages from %s (logged once)", topic)
                continue
            for d_topic, d_message in derived:
                if d_topic in self._ids:
                    self._write(d_topic, d_message, t, pub)
        return True

    def _write(self, topic: str, message: Payload, t: int, pub: int) -> bytes | None:
        try:
            data = _encode(message)
        except (TypeError, ValueError) as exc:
            self.stats.dropped += 1
            log.warning("dropping a %s message that does not encode: %s", topic, exc)
            return None
        self._writer.add_message(self._ids[topic], log_time=t, data=data, publish_time=pub)
        self.stats.written += 1
        return data


# --------------------------------------------------------------------- reading and recovery
def is_finished(path: Path) -> bool:
    """Whether ``path`` ends with the MCAP magic (its writer finished it: summary and footer)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < 2 * len(MCAP_MAGIC):
                return False
            f.seek(-len(MCAP_MAGIC), os.SEEK_END)
            return f.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


@dataclass(frozen=True)
class RecordedMessage:
    """One message read back: topic, log time (ns), the decoded JSON (the bytes, for a channel
    that is not JSON: protobuf) and its schema's name."""

    topic: str
    log_time_ns: int
    data: Any
    schema_name: str = ""


def read_messages(path: Path, topics: list[str] | None = None) -> Iterator[RecordedMessage]:
    """Every message of ``path`` in file order, JSON decoded (other encodings: the bytes). A
    file cut off mid-write (no summary) is read up to its last whole chunk."""
    with open(path, "rb") as f:
        if is_finished(path):
            it = make_reader(f).iter_messages(topics=topics, log_time_order=False)
        else:
            it = _whole_records(NonSeekingReader(f).iter_messages(topics=topics,
                                                                    log_time_order=False))
        for schema, channel, message in it:
            data = (json.loads(message.data) if channel.message_encoding == "json"
                    else bytes(message.data))
            yield RecordedMessage(channel.topic, message.log_time, data,
                                  schema.name if schema is not None else "")


def _whole_records(it: Iterator) -> Iterator:
    try:
        yield from it
    except (McapError, EOFError, ValueError, OSError, struct.error, ZstdError) as exc:
        # the cut: the end of what was written whole
        log.debug("recording ends mid-record: %s", exc)


def recover(path: Path) -> int:
    """Rewrite a file that was cut off (its writer died) as a finished MCAP holding every message
    and attachment it held whole, with their channels and schemas; atomically (a temporary file
    renamed over it). A finished file is left as it is.

    Returns:
        The number of messages in the file now.

    Raises:
        McapError: ``path`` is not an MCAP file at all (no magic at its start).
    """
    path = Path(path)
    with open(path, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise McapError(f"{path.name}: not an MCAP file")
    if is_finished(path):
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        return summary.statistics.message_count if summary and summary.statistics else 0
    tmp = path.with_name(path.name + ".recovering")
    count = 0
    with open(path, "rb") as src, open(tmp, "wb") as dst:
        writer = Writer(dst, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library="sloshless (recovered)")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        reader = NonSeekingReader(src)
        for schema, channel, message in _whole_records(reader.iter_messages(
                log_time_order=False)):
            if channel.id not in channel_ids:
                sid = 0
                if schema is not None:
                    if schema.id not in schema_ids:
                        schema_ids[schema.id] = writer.register_schema(
                            schema.name, schema.encoding, schema.data)
                    sid = schema_ids[schema.id]
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, sid, dict(channel.metadata))
            writer.add_message(channel_ids[channel.id], log_time=message.log_time,
                               data=message.data, publish_time=message.publish_time,
                               sequence=message.sequence)
            count += 1
        src.seek(0)
        for att in _whole_records(NonSeekingReader(src).iter_attachments()):
            writer.add_attachment(create_time=att.create_time, log_time=att.log_time,
                                  name=att.name, media_type=att.media_type, data=att.data)
        writer.finish()
        dst.flush()
        os.fsync(dst.fileno())
    os.replace(tmp, path)
    log.info("recovered %s: %d messages", path.name, count)
    return count
