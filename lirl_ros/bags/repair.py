"""Repair of bags whose recorder died: the MCAP has no summary/footer, metadata.yaml is missing
or stale.

The file is scanned record by record from the start. Everything up to the first record that is
incomplete (or not a valid record) is kept; chunks are all-or-nothing, which matches what
BagWriter makes durable on each flush. Topics, types, definitions and QoS come from the schema
and channel records inside the file, so no metadata.yaml is needed; a stale one only supplies
hints (type hashes, QoS of channels that lack it, custom_data). The result is rewritten with
rosbags' Writer, so it is an ordinary finished bag.

In place, the originals are never deleted: they move to ``<bag>/unrepaired-<UTC time>/``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import struct
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos

from .errors import BagError, BagInUseError, NotABagError
from .layout import (
    MAGIC,
    METADATA_NAME,
    OP_FOOTER,
    BagState,
    bag_state,
    clear_lock,
    fsync_path,
    rosbag2_writer,
)
from .typestore import definition_and_hash, get_lirl_typestore, hash_from_definition

if TYPE_CHECKING:
    from rosbags.interfaces import Connection, Qos

log = logging.getLogger(__name__)

_OP_HEADER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 3, 4, 5, 6
_OP_DATA_END = 0x0F
_UNHASHABLE = "RIHS01_" + "0" * 64  # placeholder when a stored definition does not even parse


# -- scanning -----------------------------------------------------------------------------------


class _Truncated(Exception):
    """The bytes end (or stop making sense) inside a record."""


class _Buf:
    """Little-endian cursor over one record body; raises _Truncated past its end."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise _Truncated(f"field of {n} bytes overruns record")
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return struct.unpack_from("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack_from("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack_from("<Q", self.take(8))[0]

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode("utf-8")

    def string_map(self) -> dict[str, str]:
        sub = _Buf(self.take(self.u32()))
        out: dict[str, str] = {}
        while sub.pos < len(sub.data):
            key = sub.string()
            out[key] = sub.string()
        return out


@dataclass(frozen=True)
class ScannedSchema:
    """An MCAP schema record."""

    id: int
    name: str
    encoding: str
    data: str


@dataclass(frozen=True)
class ScannedChannel:
    """An MCAP channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class ScannedMessage:
    """An MCAP message record."""

    channel_id: int
    log_time: int
    data: bytes


Record = ScannedSchema | ScannedChannel | ScannedMessage


def _decompress(data: bytes, compression: str) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            from backports import zstd  # type: ignore[import-not-found,no-redef]
        return zstd.decompress(data)
    if compression == "lz4":
        from lz4.frame import decompress  # type: ignore[import-untyped]

        return decompress(data)
    raise _Truncated(f"unsupported chunk compression {compression!r}")


def _parse(op: int, body: memoryview) -> Record | None:
    buf = _Buf(body)
    if op == _OP_SCHEMA:
        sid, name, enc = buf.u16(), buf.string(), buf.string()
        return ScannedSchema(sid, name, enc, bytes(buf.take(buf.u32())).decode("utf-8"))
    if op == _OP_CHANNEL:
        cid, sid, topic, enc = buf.u16(), buf.u16(), buf.string(), buf.string()
        return ScannedChannel(cid, sid, topic, enc, buf.string_map())
    if op == _OP_MESSAGE:
        cid, _seq, log_time, _publish_time = buf.u16(), buf.u32(), buf.u64(), buf.u64()
        return ScannedMessage(cid, log_time, bytes(buf.data[buf.pos :]))
    return None


def _chunk_records(body: memoryview) -> list[Record]:
    """All records of one chunk, or _Truncated if any part of it is inconsistent."""
    buf = _Buf(body)
    buf.take(16)  # message start / end time: recomputed by the rewrite
    size, crc = buf.u64(), buf.u32()
    compression = buf.string()
    raw = _decompress(bytes(buf.take(buf.u64())), compression)
    if len(raw) != size or (crc and zlib.crc32(raw) != crc):
        raise _Truncated("chunk size or CRC mismatch")
    inner = memoryview(raw)
    records: list[Record] = []
    pos = 0
    while pos < len(inner):
        if pos + 9 > len(inner):
            raise _Truncated("chunk ends inside a record header")
        op, length = inner[pos], int.from_bytes(inner[pos + 1 : pos + 9], "little")
        if op == 0 or pos + 9 + length > len(inner):
            raise _Truncated("chunk record overruns chunk")
        if (rec := _parse(op, inner[pos + 9 : pos + 9 + length])) is not None:
            records.append(rec)
        pos += 9 + length
    return records


@dataclass
class ScanResult:
    """Where a linear scan of one MCAP file stopped and why."""

    size: int = 0
    good_end: int = 0  # offset just after the last complete record
    reached_end: bool = False  # saw DataEnd/Footer: nothing was truncated
    stop_reason: str = ""


def scan_mcap(path: Path, result: ScanResult) -> Iterator[Record]:
    """Yield schema/channel/message records in file order, stopping at the first bad record.

    Reads one record at a time (memory stays at one chunk). Chunks are parsed completely before
    any of their records is yielded, so a chunk cut by the crash contributes nothing.
    ``result`` is filled in as the scan proceeds.
    """
    with path.open("rb") as fh:
        size = result.size = fh.seek(0, os.SEEK_END)
        fh.seek(0)
        if fh.read(len(MAGIC)) != MAGIC:
            raise NotABagError(path, "not an MCAP file (bad magic)")
        pos = result.good_end = len(MAGIC)
        while True:
            if pos == size:
                result.stop_reason = "file ends after a complete record (no footer)"
                return
            head = fh.read(9)
            if len(head) < 9:
                result.stop_reason = f"truncated record header at offset {pos}"
                return
            op, length = head[0], int.from_bytes(head[1:], "little")
            if op == 0 or pos + 9 + length > size:
                kind = "invalid opcode 0" if op == 0 else f"record 0x{op:02x} of {length} bytes"
                result.stop_reason = f"{kind} cut off at offset {pos}"
                return
            body = memoryview(fh.read(length))
            try:
                if len(body) != length:
                    raise _Truncated("short read")
                if op == _OP_HEADER and pos != len(MAGIC):
                    raise _Truncated("second header record")
                records = _chunk_records(body) if op == _OP_CHUNK else [_parse(op, body)]
            except (_Truncated, UnicodeDecodeError, ValueError, RuntimeError) as err:
                result.stop_reason = f"malformed record 0x{op:02x} at offset {pos}: {err}"
                return
            pos += 9 + length
            result.good_end = pos
            yield from (r for r in records if r is not None)
            if op in (_OP_DATA_END, OP_FOOTER):
                result.reached_end = True
                result.stop_reason = "reached end of data section"
                return


# -- rewriting ----------------------------------------------------------------------------------


@dataclass
class RepairReport:
    """What a repair recovered and dropped."""

    source: Path
    output: Path
    needed: bool
    reason: str = ""
    messages: dict[str, int] = field(default_factory=dict)  # recovered per topic
    bytes_total: int = 0
    bytes_dropped: int = 0  # bytes after the last complete record (the cut-off tail)
    dropped_messages: int = 0  # complete records that could not be kept (no channel/schema)
    stop_reason: str = ""
    metadata: str = "ok"  # state of the original metadata.yaml: ok, missing, unreadable
    backup: Path | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def recovered(self) -> int:
        """Messages in the repaired bag."""
        return sum(self.messages.values())

    def __str__(self) -> str:
        if not self.needed:
            return f"{self.source}: finished bag, nothing to repair"
        lines = [
            f"{self.source}: {self.reason}",
            f"  recovered {self.recovered} messages into {self.output}",
            *(f"    {topic}: {n}" for topic, n in sorted(self.messages.items())),
            f"  dropped {self.bytes_dropped} of {self.bytes_total} bytes ({self.stop_reason})",
            f"  metadata.yaml was {self.metadata}; rebuilt from the MCAP records",
        ]
        if self.dropped_messages:
            lines.append(f"  dropped {self.dropped_messages} messages without a usable channel")
        if self.backup is not None:
            lines.append(f"  originals kept in {self.backup}")
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def _hints(metadata: dict | None) -> tuple[dict[str, dict], dict[str, str]]:
    """Per-topic metadata entries and custom_data from a (possibly stale) metadata.yaml."""
    topics: dict[str, dict] = {}
    if metadata is None:
        return topics, {}
    for entry in metadata.get("topics_with_message_count") or []:
        try:
            meta = entry["topic_metadata"]
            topics[str(meta["name"])] = dict(meta)
        except (KeyError, TypeError):
            continue
    custom = metadata.get("custom_data") or {}
    return topics, {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


class _Rewriter:
    """Feeds scanned records into a rosbags Writer, mapping old channel ids to connections."""

    def __init__(self, writer: Writer, hints: dict[str, dict], report: RepairReport) -> None:
        self.writer = writer
        self.hints = hints
        self.report = report
        self.schemas: dict[int, ScannedSchema] = {}
        self.conns: dict[int, Connection | None] = {}

    def start_file(self) -> None:
        """Schema and channel ids are per file: forget the previous file's."""
        self.schemas.clear()
        self.conns.clear()

    def feed(self, rec: Record) -> None:
        if isinstance(rec, ScannedSchema):
            self.schemas.setdefault(rec.id, rec)
        elif isinstance(rec, ScannedChannel):
            if rec.id not in self.conns:
                self.conns[rec.id] = self._connect(rec)
        elif (conn := self.conns.get(rec.channel_id)) is not None:
            self.writer.write(conn, rec.log_time, rec.data)
            self.report.messages[conn.topic] = self.report.messages.get(conn.topic, 0) + 1
        else:
            self.report.dropped_messages += 1

    def _qos(self, rec: ScannedChannel) -> list[Qos]:
        text = rec.metadata.get("offered_qos_profiles")
        hint = self.hints.get(rec.topic, {}).get("offered_qos_profiles")
        for value in (text, hint):
            if value:
                try:
                    return parse_qos(value)
                except Exception as err:
                    self.report.warnings.append(f"{rec.topic}: unreadable QoS ({err})")
        return []

    def _connect(self, rec: ScannedChannel) -> Connection | None:
        schema = self.schemas.get(rec.schema_id)
        if schema is None:
            self.report.warnings.append(f"{rec.topic}: channel without schema, dropped")
            return None
        if schema.encoding not in ("ros2msg", "ros2idl"):
            self.report.warnings.append(
                f"{rec.topic}: schema encoding {schema.encoding!r} cannot go in a rosbag2 "
                "bag, dropped"
            )
            return None
        if rec.message_encoding != "cdr":  # rosbag2 readers refuse the whole bag otherwise
            self.report.warnings.append(
                f"{rec.topic}: message encoding {rec.message_encoding!r} is not CDR, dropped"
            )
            return None
        msgdef, digest = schema.data, self.hints.get(rec.topic, {}).get("type_description_hash")
        if not digest or self.hints.get(rec.topic, {}).get("type") != schema.name:
            digest = self._hash(schema)
        if not msgdef:  # an empty definition: fall back to the typestore's, if it knows the type
            store = get_lirl_typestore()
            if schema.name not in store.fielddefs:
                self.report.warnings.append(f"{rec.topic}: no definition for {schema.name}")
                return None
            msgdef, digest = definition_and_hash(schema.name, store)
        try:
            return self.writer.add_connection(
                rec.topic,
                schema.name,
                msgdef=msgdef,
                rihs01=digest,
                serialization_format=rec.message_encoding,
                offered_qos_profiles=self._qos(rec),
            )
        except WriterError:  # an identical connection seen twice (e.g. in a second file)
            for conn in self.writer.connections:
                if conn.topic == rec.topic and conn.msgtype == schema.name:
                    return conn
            raise

    def _hash(self, schema: ScannedSchema) -> str:
        if schema.encoding == "ros2msg" and schema.data:
            try:
                return hash_from_definition(schema.name, schema.data)
            except Exception as err:
                self.report.warnings.append(f"{schema.name}: definition does not parse ({err})")
        store = get_lirl_typestore()
        if schema.name in store.fielddefs:
            return store.hash_rihs01(schema.name)
        return _UNHASHABLE


def _write_repaired(
    sources: list[Path], dest: Path, metadata: dict | None, report: RepairReport
) -> None:
    """Rewrite the recoverable part of ``sources`` as a finished bag directory ``dest``."""
    hints, custom = _hints(metadata)
    writer = rosbag2_writer(dest, custom)
    writer.open()
    try:
        rewriter = _Rewriter(writer, hints, report)
        stops = []
        for source in sources:
            result = ScanResult()
            rewriter.start_file()
            for rec in scan_mcap(source, result):
                rewriter.feed(rec)
            report.bytes_total += result.size
            if not result.reached_end:
                report.bytes_dropped += result.size - result.good_end
            stops.append(f"{source.name}: {result.stop_reason}")
        report.stop_reason = "; ".join(stops)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    for produced in [*dest.glob("*.mcap"), dest / METADATA_NAME]:
        fsync_path(produced)


def repair_bag(
    path: Path | str, *, output: Path | str | None = None, force: bool = False
) -> RepairReport:
    """Recover every complete record of an unfinished bag and rewrite it as a finished one.

    output=None repairs in place: the repaired .mcap keeps the original file name and the
    originals (mcap files, old metadata.yaml) move to ``<bag>/unrepaired-<time>/``. With an
    output directory (must not exist) the original bag is left untouched. A finished bag is
    left alone unless force=True. Refuses (BagInUseError) while a live recorder holds the bag.
    """
    return repair_state(bag_state(path), output=output, force=force)


def repair_state(
    state: BagState, *, output: Path | str | None = None, force: bool = False
) -> RepairReport:
    """repair_bag for a bag whose state the caller has already read (see layout.bag_state)."""
    bag, metadata, sources = state.path, state.metadata, list(state.files)
    if not sources:
        raise NotABagError(bag, f"no .mcap file to repair (found: {_listing(bag)})")
    reason = state.reason
    report = RepairReport(source=bag, output=bag, needed=bool(reason or force))
    report.reason = reason or "forced rewrite of a finished bag"
    if metadata is None:
        report.metadata = state.metadata_state
    elif reason:
        report.metadata = "present but stale"
    if not report.needed:
        for entry in (metadata or {}).get("topics_with_message_count") or []:
            with contextlib.suppress(KeyError, TypeError, ValueError):
                report.messages[entry["topic_metadata"]["name"]] = int(entry["message_count"])
        return report
    if state.recorder is not None:
        raise BagInUseError(bag, f"still being recorded by process {state.recorder}; stop it first")
    state.refuse_if_not_mcap()  # fail before touching anything if a file is not MCAP at all

    if output is not None:
        dest = Path(output)
        if dest.exists():
            raise BagError(dest, "repair output exists already; choose a new directory")
        report.output = dest
        try:
            _write_repaired(sources, dest, metadata, report)
        except (WriterError, OSError) as err:
            raise BagError(dest, f"cannot write repaired bag: {err}") from err
        log.info("%s", report)
        return report

    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    tmp = bag / f".repair-{os.getpid()}-{stamp}"
    # rosbags names the file after the directory: this keeps the original file name.
    dest = tmp / sources[0].stem
    try:
        tmp.mkdir()
        _write_repaired(sources, dest, metadata, report)
        backup = bag / f"unrepaired-{stamp}"
        n = 1
        while backup.exists():
            n += 1
            backup = bag / f"unrepaired-{stamp}-{n}"
        backup.mkdir()
        for original in [*sources, bag / METADATA_NAME]:
            if original.exists():
                original.replace(backup / original.name)
        report.backup = backup
        (dest / sources[0].name).replace(bag / sources[0].name)
        (dest / METADATA_NAME).replace(bag / METADATA_NAME)
        clear_lock(bag)
        dest.rmdir()
        tmp.rmdir()
    except (WriterError, OSError) as err:
        raise BagError(
            bag,
            f"in-place repair failed ({err}); the originals are untouched or in unrepaired-*/; "
            "repair a copy in a writable place with `lirl bag repair DIR`",
        ) from err
    log.info("%s", report)
    return report


def _listing(bag: Path, limit: int = 5) -> str:
    names = sorted(p.name for p in bag.iterdir())
    if not names:
        return "empty directory"
    more = f", ... ({len(names)} entries)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more
