"""Repair of bags whose recorder died, or whose file was damaged afterwards.

Unfinished bags: the MCAP has no summary/footer, metadata.yaml is missing or stale. Damaged
finished bags: a chunk that does not read back (zeroed, a flipped bit in its length field, its
data or CRC) or a summary that cannot be read. Either way the file is scanned record by record
from the start; every intact record is kept and chunks are all-or-nothing (which matches what
BagWriter makes durable on each flush). After a damaged record the scan resynchronises on the
next intact chunk, so damage costs the chunk it hit and nothing after it. Topics, types,
definitions and QoS come from the schema and channel records inside the file, so no
metadata.yaml is needed; a stale one only supplies hints (type hashes, QoS of channels that lack
it, custom_data). The result is rewritten with rosbags' Writer (with chunk CRCs), so it is an
ordinary finished bag.

In place, the originals are never deleted: they move to ``<bag>/unrepaired-<UTC time>/``.
"""

from __future__ import annotations

import contextlib
import logging
import mmap
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos

from .chunks import (
    OP_CHUNK,
    OP_DATA_END,
    OP_HEADER,
    BadRecord,
    Record,
    ScannedChannel,
    ScannedSchema,
    check_file,
    chunk_records,
    enable_chunk_crcs,
    parse_record,
)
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
    stamp_distro,
    stamp_mcap_distro,
)
from .typestore import definition_and_hash, get_lirl_typestore, hash_from_definition

if TYPE_CHECKING:
    from rosbags.interfaces import Connection, Qos

log = logging.getLogger(__name__)

_UNHASHABLE = "RIHS01_" + "0" * 64  # placeholder when a stored definition does not even parse


# -- scanning -----------------------------------------------------------------------------------


@dataclass
class ScanResult:
    """Where a linear scan of one MCAP file stopped, what it skipped, and why."""

    size: int = 0
    good_end: int = 0  # offset just after the last complete record
    reached_end: bool = False  # saw DataEnd/Footer: nothing was truncated
    stop_reason: str = ""
    skipped: list[tuple[int, int, str]] = field(default_factory=list)  # offset, bytes, why

    @property
    def bytes_skipped(self) -> int:
        """Bytes of damaged records between good ones (not counting a cut-off tail)."""
        return sum(n for _, n, _ in self.skipped)


_DATA_END_RECORD = bytes([OP_DATA_END]) + (4).to_bytes(8, "little")


def _u(mm: mmap.mmap, at: int, n: int) -> int:
    return int.from_bytes(mm[at : at + n], "little")


def _record_at(mm: mmap.mmap, pos: int, size: int) -> tuple[int, list[Record]]:
    """(length, records) of the record at pos, trusting its own length field; BadRecord if not.

    A chunk whose length field is damaged but whose body is intact (its own sizes agree and a
    written CRC matches) is taken with the length its body implies.
    """
    op, length = mm[pos], _u(mm, pos + 1, 8)
    problem = ""
    if op == 0:
        problem = "invalid opcode 0"
    elif pos + 9 + length > size:
        problem = f"record 0x{op:02x} of {length} bytes cut off"
    elif op == OP_HEADER and pos != len(MAGIC):
        problem = "second header record"
    else:
        body = memoryview(bytes(mm[pos + 9 : pos + 9 + length]))
        try:
            return length, chunk_records(body) if op == OP_CHUNK else _top_level(op, body)
        except (BadRecord, ValueError, RuntimeError) as err:
            problem = f"malformed record 0x{op:02x}: {err}"
    if op == OP_CHUNK and (found := _chunk_by_own_sizes(mm, pos, size)) is not None:
        return found
    raise BadRecord(problem)


def _top_level(op: int, body: memoryview) -> list[Record]:
    rec = parse_record(op, body)
    return [] if rec is None else [rec]


def _chunk_by_own_sizes(mm: mmap.mmap, pos: int, size: int) -> tuple[int, list[Record]] | None:
    """A chunk at pos sized by its inner fields; only trusted past a bad length field if a
    written CRC vouches for the data."""
    if mm[pos] != OP_CHUNK or pos + 9 + 32 > size:
        return None
    body = pos + 9
    name_len = _u(mm, body + 28, 4)
    if name_len > 16 or body + 32 + name_len + 8 > size:
        return None
    length = 32 + name_len + 8 + _u(mm, body + 32 + name_len, 8)
    if body + length > size:
        return None
    if length != _u(mm, pos + 1, 8) and not _u(mm, body + 24, 4):
        return None
    try:
        return length, chunk_records(memoryview(bytes(mm[body : body + length])))
    except (BadRecord, ValueError, RuntimeError):
        return None


def _resync(mm: mmap.mmap, start: int, size: int) -> int | None:
    """Offset of the next intact chunk (or the DataEnd record) at or after start, else None."""
    end = mm.find(_DATA_END_RECORD, start)
    at = start
    while (at := mm.find(bytes([OP_CHUNK]), at)) >= 0 and (end < 0 or at < end):
        if _chunk_by_own_sizes(mm, at, size) is not None:
            return at
        at += 1
    return end if end >= 0 else None


def scan_mcap(path: Path, result: ScanResult) -> Iterator[Record]:
    """Yield schema/channel/message records in file order, skipping damaged ones.

    Chunks are parsed completely (sizes, CRC when written, every inner record) before any of
    their records is yielded, so a damaged chunk contributes nothing. After a damaged record
    the scan resynchronises on the next intact chunk, so one bad chunk costs only itself; the
    skipped byte ranges go into ``result.skipped``. A tail cut off by a crash ends the scan.
    """
    with path.open("rb") as fh:
        size = result.size = os.fstat(fh.fileno()).st_size
        if fh.read(len(MAGIC)) != MAGIC:
            raise NotABagError(path, "not an MCAP file (bad magic)")
        pos = result.good_end = len(MAGIC)
        if size == pos:
            result.stop_reason = "file ends after the magic"
            return
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            while True:
                if pos == size:
                    result.stop_reason = "file ends after a complete record (no footer)"
                    return
                if pos + 9 > size:
                    result.stop_reason = f"truncated record header at offset {pos}"
                    return
                op = mm[pos]
                try:
                    length, records = _record_at(mm, pos, size)
                except BadRecord as err:
                    nxt = _resync(mm, pos + 1, size)
                    if nxt is None:
                        result.stop_reason = f"{err} at offset {pos}"
                        return
                    result.skipped.append((pos, nxt - pos, str(err)))
                    pos = nxt
                    continue
                pos += 9 + length
                result.good_end = pos
                yield from records
                if op in (OP_DATA_END, OP_FOOTER):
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
    damaged: list[str] = field(default_factory=list)  # "file: N bytes at offset O (why)"
    bytes_skipped: int = 0  # bytes of damaged records between intact ones (in bytes_dropped)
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
            *(f"  skipped damaged {d}" for d in self.damaged),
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
    enable_chunk_crcs(writer.storage)
    stamp_mcap_distro(writer.storage)
    try:
        rewriter = _Rewriter(writer, hints, report)
        stops = []
        for source in sources:
            result = ScanResult()
            rewriter.start_file()
            for rec in scan_mcap(source, result):
                rewriter.feed(rec)
            report.bytes_total += result.size
            report.bytes_dropped += result.bytes_skipped
            report.bytes_skipped += result.bytes_skipped
            if not result.reached_end:
                report.bytes_dropped += result.size - result.good_end
            report.damaged += [f"{source.name}: {n} bytes at offset {at} ({why})"
                               for at, n, why in result.skipped]
            stops.append(f"{source.name}: {result.stop_reason}")
        report.stop_reason = "; ".join(stops)
        writer.close()
        stamp_distro(dest)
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
    state.refuse_if_ambiguous()
    reason = state.reason or damage_reason(state)
    report = RepairReport(source=bag, output=bag, needed=bool(reason or force))
    report.reason = reason or "forced rewrite of a finished bag"
    if metadata is None:
        report.metadata = state.metadata_state
    elif state.reason:
        report.metadata = "present but stale"
    if not report.needed:
        for entry in (metadata or {}).get("topics_with_message_count") or []:
            with contextlib.suppress(KeyError, TypeError, ValueError):
                report.messages[entry["topic_metadata"]["name"]] = int(entry["message_count"])
        return report
    if state.recorder is not None and not (force and state.recorder_unconfirmed):
        raise BagInUseError(
            bag, f"still being recorded by process {state.recorder}; stop it first"
            + (" (or --force if that process is not its recorder)"
               if state.recorder_unconfirmed else "")
        )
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


def damage_reason(state: BagState) -> str:
    """Why a finished MCAP bag needs repair although it has its footer and metadata, or ""."""
    if state.storage != "mcap" or state.reason:
        return ""
    problems = []
    for path in state.files:
        check = check_file(path)
        if check.index_problem:
            problems.append(f"{path.name}: {check.index_problem}")
        elif check.damaged:
            lost = sum(sum(d.messages.values()) for d in check.damaged)
            problems.append(f"{path.name}: {len(check.damaged)} of {check.chunks} chunks "
                            f"damaged ({lost} messages by the index; first: "
                            f"{check.damaged[0].reason} at offset {check.damaged[0].offset})")
        if check.misframed:
            problems.append(f"{path.name}: {len(check.misframed)} chunk(s) with a damaged "
                            "length field")
    return "finished bag with damage: " + "; ".join(problems) if problems else ""


def _listing(bag: Path, limit: int = 5) -> str:
    names = sorted(p.name for p in bag.iterdir())
    if not names:
        return "empty directory"
    more = f", ... ({len(names)} entries)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more
