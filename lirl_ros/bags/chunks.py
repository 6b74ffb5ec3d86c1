"""MCAP records and chunks: parsing, checking, and writing chunk CRCs.

A chunk is the unit of damage: a zeroed block, a flipped bit in a length field or in the data
spoils the chunk it falls in and nothing else, as long as readers and repair check each chunk
on its own and go on with the next. Repair (repair.py) scans records linearly and needs the
parsers here; the reader (reader.py) checks every chunk its index lists before rosbags reads
any of them, so one bad chunk is skipped and counted instead of ending the whole read.

CRCs: rosbags' McapWriter writes every chunk's uncompressed CRC as 0 ("not computed"), which
leaves corruption inside a chunk undetectable. enable_chunk_crcs() makes a writer fill in the
real CRC32, which both rosbags' and the mcap library's readers then check.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

__all__ = [
    "BadRecord",
    "ChunkCheck",
    "ChunkDamage",
    "Record",
    "ScannedChannel",
    "ScannedMessage",
    "ScannedSchema",
    "check_file",
    "check_indexed_chunks",
    "chunk_records",
    "enable_chunk_crcs",
    "parse_record",
]

OP_HEADER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 3, 4, 5, 6
OP_DATA_END = 0x0F
#: Opcodes that may appear inside a chunk (schema, channel, message): anything else inside a
#: chunk means its bytes are not what was written.
_CHUNK_OPS = {OP_SCHEMA, OP_CHANNEL, OP_MESSAGE}
_MESSAGE_HEAD = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
_CRC_AT = 9 + 24  # offset of a chunk's uncompressed CRC from the start of its record


class BadRecord(Exception):
    """The bytes end, or stop making sense, inside a record."""


class _Buf:
    """Little-endian cursor over one record body; raises BadRecord past its end."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise BadRecord(f"field of {n} bytes overruns record")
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
    try:
        if compression == "zstd":
            try:
                from compression import zstd  # type: ignore[import-not-found]
            except ImportError:
                from backports import zstd  # type: ignore[import-not-found,no-redef]
            return zstd.decompress(data)
        if compression == "lz4":
            from lz4.frame import decompress  # type: ignore[import-untyped]

            return decompress(data)
    except ImportError:
        raise  # a missing decompressor is not damage
    except Exception as err:  # corrupt compressed data: the decompressor's own error type
        raise BadRecord(f"{compression} data does not decompress ({err})") from err
    raise BadRecord(f"unsupported chunk compression {compression!r}")


def parse_record(op: int, body: memoryview) -> Record | None:
    """A schema, channel or message record; None for other opcodes (indexes, summary...)."""
    buf = _Buf(body)
    try:
        if op == OP_SCHEMA:
            sid, name, enc = buf.u16(), buf.string(), buf.string()
            return ScannedSchema(sid, name, enc, bytes(buf.take(buf.u32())).decode("utf-8"))
        if op == OP_CHANNEL:
            cid, sid, topic, enc = buf.u16(), buf.u16(), buf.string(), buf.string()
            return ScannedChannel(cid, sid, topic, enc, buf.string_map())
        if op == OP_MESSAGE:
            cid, _seq, log_time, _publish_time = buf.u16(), buf.u32(), buf.u64(), buf.u64()
            return ScannedMessage(cid, log_time, bytes(buf.data[buf.pos :]))
    except UnicodeDecodeError as err:
        raise BadRecord(f"record 0x{op:02x} holds invalid UTF-8") from err
    return None


@dataclass(frozen=True)
class ChunkHead:
    """The fixed fields of a chunk record body, before its (compressed) records."""

    start_ns: int
    end_ns: int
    uncompressed_size: int
    crc: int
    compression: str
    data: memoryview


def chunk_head(body: memoryview) -> ChunkHead:
    """The header fields of a chunk body; BadRecord if they overrun it."""
    buf = _Buf(body)
    start, end, size, crc = buf.u64(), buf.u64(), buf.u64(), buf.u32()
    try:
        compression = buf.string()
    except UnicodeDecodeError as err:
        raise BadRecord("chunk compression name is not UTF-8") from err
    data = buf.take(buf.u64())
    if buf.pos != len(buf.data):
        raise BadRecord("chunk record longer than its data")
    return ChunkHead(start, end, size, crc, compression, data)


def chunk_records(body: memoryview) -> list[Record]:
    """All records of one chunk body, or BadRecord if any part of it is inconsistent.

    Checks the uncompressed size, the CRC (when one was written: 0 means none) and that the
    records tile the chunk exactly with opcodes a chunk may hold.
    """
    head = chunk_head(body)
    raw = _decompress(bytes(head.data), head.compression)
    if len(raw) != head.uncompressed_size:
        raise BadRecord("chunk size mismatch")
    if head.crc and zlib.crc32(raw) != head.crc:
        raise BadRecord("chunk CRC mismatch")
    return inner_records(memoryview(raw))


def inner_records(inner: memoryview) -> list[Record]:
    """The records of an uncompressed chunk; BadRecord unless they tile it exactly."""
    records: list[Record] = []
    pos = 0
    while pos < len(inner):
        if pos + 9 > len(inner):
            raise BadRecord("chunk ends inside a record header")
        op, length = inner[pos], int.from_bytes(inner[pos + 1 : pos + 9], "little")
        if op not in _CHUNK_OPS:
            raise BadRecord(f"opcode 0x{op:02x} inside a chunk")
        if pos + 9 + length > len(inner):
            raise BadRecord("chunk record overruns chunk")
        if op == OP_MESSAGE and length < _MESSAGE_HEAD:
            raise BadRecord("message record shorter than its header")
        if (rec := parse_record(op, inner[pos + 9 : pos + 9 + length])) is not None:
            records.append(rec)
        pos += 9 + length
    return records


# -- reading a finished file: every indexed chunk checked -----------------------------------


@dataclass(frozen=True)
class ChunkDamage:
    """One chunk of a finished file that cannot be read, and what it held (from the index)."""

    file: str
    offset: int
    reason: str
    messages: dict[int, int]  # channel id -> messages the chunk index says it held


@dataclass
class ChunkCheck:
    """Every indexed chunk of one MCAP file checked: which are bad, whether CRCs are there."""

    file: str
    chunks: int = 0
    with_crc: int = 0
    damaged: list[ChunkDamage] = field(default_factory=list)
    index_problem: str = ""  # the summary itself could not be read
    misframed: list[int] = field(default_factory=list)  # offsets of chunks that read but
    # whose record length disagrees with the index: a linear reader (and repair) stumbles there

    @property
    def ok(self) -> bool:
        """Nothing damaged that this check can see."""
        return not self.damaged and not self.index_problem and not self.misframed

    @property
    def without_crc(self) -> int:
        """Chunks whose CRC was written as 0: corruption inside them goes unseen."""
        return self.chunks - self.with_crc


def check_indexed_chunk(bio: BinaryIO, info: Any) -> tuple[bool, str]:
    """(has a CRC, problem or "") for a rosbags ChunkInfo: reads the chunk as rosbags will.

    rosbags takes sizes and compression from the index and the CRC from the chunk record, so
    the record must agree with the index; then the data must decompress to the indexed size,
    match its CRC and hold well-formed records.
    """
    bio.seek(info.chunk_start_offset)
    record = bio.read(info.chunk_length)
    if len(record) != info.chunk_length or len(record) < 9:
        return False, "chunk runs past the end of the file"
    crc = int.from_bytes(record[_CRC_AT : _CRC_AT + 4], "little") if len(record) >= 37 else 0
    if record[0] != OP_CHUNK:
        return bool(crc), "no chunk record where the index points"
    try:
        head = chunk_head(memoryview(record)[9:])
        if (head.compression, len(head.data), head.uncompressed_size) != (
            info.compression, info.compressed_size, info.uncompressed_size
        ):
            raise BadRecord("chunk record disagrees with the chunk index")
        chunk_records(memoryview(record)[9:])
    except BadRecord as err:
        return bool(crc), str(err)
    return bool(crc), ""


def _record_length(bio: BinaryIO, info: Any) -> int:
    bio.seek(info.chunk_start_offset + 1)
    return int.from_bytes(bio.read(8), "little")


def check_indexed_chunks(path: Path, chunk_infos: list[Any]) -> ChunkCheck:
    """Check every chunk a finished file's index lists (rosbags ChunkInfo objects)."""
    check = ChunkCheck(file=path.name, chunks=len(chunk_infos))
    with path.open("rb") as bio:
        for info in chunk_infos:
            has_crc, problem = check_indexed_chunk(bio, info)
            check.with_crc += has_crc
            if problem:
                counts = {int(k): int(v) for k, v in dict(info.channel_count).items()}
                check.damaged.append(
                    ChunkDamage(path.name, int(info.chunk_start_offset), problem, counts)
                )
            elif _record_length(bio, info) != info.chunk_length - 9:
                check.misframed.append(int(info.chunk_start_offset))
    return check


# -- writing: real CRCs from rosbags' McapWriter ---------------------------------------------


def enable_chunk_crcs(storage: Any) -> None:
    """Make a rosbags McapWriter (an opened Writer's .storage) write each chunk's CRC32.

    rosbags writes 0 there; this wraps its close_chunk (called on flush, when a chunk passes
    1 MiB and on close) and patches the 4 CRC bytes of the chunk record just written.
    """
    original: Callable[[], None] = storage.close_chunk
    if getattr(original, "_writes_crc", False):
        return

    def close_chunk_with_crc() -> None:
        crc = zlib.crc32(storage.chunk.bio.getbuffer())
        original()
        # The chunk index entry just appended starts with start, end, chunk start offset.
        chunk_start = struct.unpack_from("<Q", storage.chunks[-1].getbuffer(), 16)[0]
        end = storage.bio.tell()
        storage.bio.seek(chunk_start + _CRC_AT)
        storage.bio.write(crc.to_bytes(4, "little"))
        storage.bio.seek(end)

    close_chunk_with_crc._writes_crc = True  # type: ignore[attr-defined]
    storage.close_chunk = close_chunk_with_crc


def check_file(path: Path) -> ChunkCheck:
    """Read a finished MCAP file's index and check every chunk it lists.

    An index (summary) that cannot be read at all is itself damage: ``index_problem`` says why
    and ``chunks`` stays 0.
    """
    from rosbags.rosbag2 import ReaderError
    from rosbags.rosbag2.storage_mcap import McapReader  # rosbags' index parser

    storage = McapReader(path)
    try:
        storage.open()
    except (ReaderError, OSError, ValueError, KeyError, TypeError, struct.error) as err:
        check = ChunkCheck(file=path.name)
        check.index_problem = f"summary unreadable ({err})"
        return check
    try:
        return check_indexed_chunks(path, list(storage.chunks))
    finally:
        storage.close()
