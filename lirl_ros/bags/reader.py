"""Reading bags: recorded messages as (topic, type, time, raw CDR, decoded), topic listings, QoS.

Decoding uses rosbags' AnyReader with the message definitions stored in the bag, so bags from
other tools (ros2 bag record, Foxglove, ...) with the same type names decode. AnyReader itself
gives up on the whole bag if one topic's definition is broken; here such topics are set aside
and counted as skipped while every other topic still reads.

Reading never modifies a bag: an unfinished one (recorder killed: no MCAP footer, or
metadata.yaml missing) raises UnfinishedBagError naming ``lirl bag repair DIR``; replay reads
such a bag from a repaired temporary copy (playback.open_for_replay).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, Self

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import ReaderError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from .errors import BagError, NotABagError, UnfinishedBagError
from .layout import BagState, bag_state
from .qos import TopicQos, replay_qos
from .typestore import get_lirl_typestore

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore

log = logging.getLogger(__name__)

_IDL_SEPARATOR = "=" * 80 + "\n"


class BagMessage(NamedTuple):
    """One recorded message; ``msg`` is None when read with decode=False."""

    topic: str
    msgtype: str
    timestamp_ns: int
    raw: bytes
    msg: object | None


@dataclass(frozen=True)
class TopicSummary:
    """A topic as `ros2 bag info` lists it, plus whether this reader can decode it."""

    name: str
    msgtype: str
    count: int
    serialization_format: str
    qos: list[TopicQos]
    problem: str = ""  # why its messages are skipped when decoding; empty if decodable

    @property
    def decodable(self) -> bool:
        """False when the stored definition (or encoding) cannot be used to decode."""
        return not self.problem


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag: what `lirl bag info` prints."""

    path: Path
    files: list[str]
    size_bytes: int
    storage: str
    ros_distro: str
    message_count: int
    start_ns: int
    end_ns: int
    topics: dict[str, TopicSummary] = field(default_factory=dict)

    @property
    def duration_ns(self) -> int:
        """Time between the first and the last message."""
        return max(0, self.end_ns - self.start_ns)

    def __str__(self) -> str:
        return format_bag_info(self)


class _TolerantAnyReader(AnyReader):
    """AnyReader whose typestore setup skips connections it cannot decode instead of failing.

    Mirrors AnyReader._open (rosbags 0.11.9) per connection; bad ones land in ``undecodable``.
    Type hash mismatches are reported, not fatal: other tools hash some definitions differently.
    """

    def __init__(self, paths: Sequence[Path], *, default_typestore: Typestore) -> None:
        super().__init__(paths, default_typestore=default_typestore)
        self.undecodable: dict[int, str] = {}  # connection id -> reason
        self.hash_mismatches: dict[str, str] = {}  # msgtype -> message

    def _types_for(self, conn: Connection) -> Typesdict:
        fmt, text = conn.msgdef.format, conn.msgdef.data
        if fmt == MessageDefinitionFormat.MSG:
            return get_types_from_msg(text, conn.msgtype)
        if fmt == MessageDefinitionFormat.IDL:
            typs: Typesdict = {}
            if text.startswith(f"{_IDL_SEPARATOR}IDL: "):
                for part in text.split(_IDL_SEPARATOR)[1:]:
                    typs.update(get_types_from_idl(part.split("\n", 1)[1]))
            else:
                typs.update(get_types_from_idl(text))
            return typs
        default = self.default_typestore
        if default is None or conn.msgtype not in default.fielddefs:
            raise KeyError(f"no stored definition and {conn.msgtype} is not a known type")
        msgdef, _ = default.generate_msgdef(conn.msgtype, ros_version=2)
        return get_types_from_msg(msgdef, conn.msgtype)

    def _open(self) -> None:
        assert self.stack
        for reader in self.readers:
            self.stack.enter_context(reader)
        store = get_typestore(Stores.EMPTY)
        connections = [c for r in self.readers for c in r.connections]
        for conn in connections:
            fmt = getattr(conn.ext, "serialization_format", "cdr")
            if fmt != "cdr":
                self.undecodable[conn.id] = f"serialization format {fmt!r} is not CDR"
                continue
            try:
                typs = self._types_for(conn)
                probe = get_typestore(Stores.EMPTY)
                probe.register(typs)
                probe.get_msgdef(conn.msgtype)  # resolves nested types: fails if any is missing
                store.register(typs)
            except Exception as err:  # parser, codegen or conflict errors all mean "can't decode"
                self.undecodable[conn.id] = f"definition of {conn.msgtype} unusable: {err}"
                continue
            if conn.digest and (have := store.hash_rihs01(conn.msgtype)) != conn.digest:
                self.hash_mismatches[conn.msgtype] = f"stored {conn.digest}, computed {have}"
        self.connections = connections
        self.typestore = store


class BagReader:
    """An open bag. Use as a context manager; messages() may be iterated several times."""

    def __init__(self, path: Path | str, *, typestore: Typestore | None = None) -> None:
        """Bind to a bag directory (or its .mcap); nothing is read before open()."""
        self.path = Path(path)
        self.default_typestore = typestore if typestore is not None else get_lirl_typestore()
        self.skipped: dict[str, int] = {}
        self._any: _TolerantAnyReader | None = None
        self.bag = self.path
        self.state: BagState | None = None  # set by open()

    # -- lifecycle -------------------------------------------------------------------------

    def open(self) -> Self:
        """Validate and open with AnyReader; an unfinished bag is refused, never repaired.

        Raises BagInUseError while a live recorder writes it, NotABagError for a file that is
        not MCAP, and UnfinishedBagError (naming ``lirl bag repair``) for any other unfinished
        bag.
        """
        if self._any is not None:
            raise BagError(self.path, "bag reader already open")
        self.state = state = bag_state(self.path)
        self.bag = bag = state.path
        if not state.is_bag:
            have = sorted(p.name for p in bag.iterdir())
            found = ", ".join(have[:5]) + (" ..." if len(have) > 5 else "") if have else "nothing"
            raise NotABagError(
                bag, f"not a bag: no metadata.yaml and no .mcap file (found {found})"
            )
        if state.storage == "mcap" and (reason := state.reason):
            state.refuse_if_recording()
            state.refuse_if_not_mcap()
            raise UnfinishedBagError(bag, f"{reason}; run `lirl bag repair {bag}` first")
        try:
            reader = _TolerantAnyReader([bag], default_typestore=self.default_typestore)
            reader.open()
        except (AnyReaderError, ReaderError, FileNotFoundError, KeyError, ValueError) as err:
            raise BagError(bag, f"cannot open bag: {err}") from err
        self._any = reader
        for msgtype, problem in reader.hash_mismatches.items():
            log.info("%s: type hash mismatch for %s (%s); decoding anyway", bag, msgtype, problem)
        return self

    def close(self) -> None:
        """Close the underlying files; idempotent."""
        if self._any is not None:
            reader, self._any = self._any, None
            reader.close()

    def __enter__(self) -> Self:
        return self if self._any is not None else self.open()  # open_bag() already opened it

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- metadata ------------------------------------------------------------------------------

    @property
    def _reader(self) -> _TolerantAnyReader:
        if self._any is None:
            raise BagError(self.path, "bag reader is not open")
        return self._any

    def topics(self) -> dict[str, TopicSummary]:
        """Every topic in the bag with type, count, QoS and decodability, by name."""
        reader = self._reader
        out: dict[str, TopicSummary] = {}
        for name, info in sorted(reader.topics.items()):
            conns = info.connections
            qos = [TopicQos.from_rosbags(q) for c in conns for q in c.ext.offered_qos_profiles]
            problems = [reader.undecodable[c.id] for c in conns if c.id in reader.undecodable]
            out[name] = TopicSummary(
                name=name,
                msgtype=info.msgtype or "/".join(sorted({c.msgtype for c in conns})),
                count=int(info.msgcount),
                serialization_format=getattr(conns[0].ext, "serialization_format", "cdr"),
                qos=qos,
                problem="; ".join(problems),
            )
        return out

    def offered_qos(self, topic: str) -> TopicQos | None:
        """QoS to republish ``topic`` with (latched topics come back latched); see replay_qos."""
        conns = [c for c in self._reader.connections if c.topic == topic]
        if not conns:
            raise BagError(self.bag, f"topic {topic} is not in the bag")
        return replay_qos([q for c in conns for q in c.ext.offered_qos_profiles])

    def info(self) -> BagInfo:
        """Summary like `ros2 bag info`."""
        reader = self._reader
        state = self.state
        assert state is not None  # open, so open() has set it
        metadata = state.metadata or {}
        files = [str(Path(str(f)).name) for f in metadata.get("relative_file_paths") or []]
        count = reader.message_count
        sub = reader.readers[0]
        return BagInfo(
            path=self.bag,
            files=files,
            size_bytes=sum((self.bag / f).stat().st_size for f in files if (self.bag / f).exists()),
            storage=state.storage,
            ros_distro=str(getattr(sub, "ros_distro", "") or ""),
            message_count=count,
            start_ns=reader.start_time if count else 0,
            end_ns=max(0, reader.end_time - 1) if count else 0,  # rosbags' end is last + 1
            topics=self.topics(),
        )

    # -- messages ------------------------------------------------------------------------------

    def _select(self, topics: Iterable[str] | None) -> list[Connection]:
        conns = list(self._reader.connections)
        if topics is None:
            return conns
        wanted = [topics] if isinstance(topics, str) else list(topics)
        if missing := sorted(set(wanted) - {c.topic for c in conns}):
            raise BagError(self.bag, f"topics not in the bag: {', '.join(missing)}")
        return [c for c in conns if c.topic in set(wanted)]

    def messages(
        self, topics: Iterable[str] | None = None, *, decode: bool = True
    ) -> Iterator[BagMessage]:
        """Messages in recorded (timestamp) order, optionally only some topics.

        decode=True skips (and counts in ``skipped``) messages of undecodable topics and
        messages that fail to decode; decode=False yields every message's raw bytes.
        """
        return self._iterate(self._select(topics), decode)

    def _iterate(self, conns: list[Connection], decode: bool) -> Iterator[BagMessage]:
        reader = self._reader
        self.skipped = {}
        store = reader.typestore
        for conn, timestamp, raw in reader.messages(connections=conns):
            msg = None
            if decode:
                if conn.id in reader.undecodable:
                    self.skipped[conn.topic] = self.skipped.get(conn.topic, 0) + 1
                    continue
                try:
                    msg = store.deserialize_cdr(raw, conn.msgtype)
                except Exception as err:  # corrupt payload: count it, keep reading the rest
                    if conn.topic not in self.skipped:
                        log.warning("%s: cannot decode a %s message: %s", self.bag, conn.topic, err)
                    self.skipped[conn.topic] = self.skipped.get(conn.topic, 0) + 1
                    continue
            yield BagMessage(conn.topic, conn.msgtype, timestamp, bytes(raw), msg)
        if self.skipped:
            log.warning("%s: skipped undecodable messages: %s", self.bag, self.skipped)


def open_bag(path: Path | str) -> BagReader:
    """Open a bag for reading (an opened BagReader; close it or use it in a with block)."""
    return BagReader(path).open()


def read_bag(
    path: Path | str,
    topics: Iterable[str] | None = None,
    *,
    decode: bool = True,
) -> Iterator[BagMessage]:
    """Iterate a bag's messages as BagMessage(topic, msgtype, timestamp_ns, raw, msg).

    Opens (and validates, raising BagError) immediately; the files close when the iteration
    ends. Undecodable topics are skipped and logged; use BagReader for the per-topic counts.
    """
    reader = open_bag(path)
    try:
        conns = reader._select(topics)
    except BaseException:
        reader.close()
        raise

    def iterate() -> Iterator[BagMessage]:
        try:
            yield from reader._iterate(conns, decode)
        finally:
            reader.close()

    return iterate()


def bag_info(path: Path | str) -> BagInfo:
    """Topics with types, counts and QoS, time range and size, like `ros2 bag info`."""
    with open_bag(path) as reader:
        return reader.info()


def _fmt_time(ns: int) -> str:
    when = datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%b %d %Y %H:%M:%S")
    return f"{when}.{ns % 1_000_000_000:09d} UTC ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


def _fmt_qos(qos: list[TopicQos]) -> str:
    if not qos:
        return "none recorded"
    return ", ".join(f"{q.history}({q.depth})/{q.reliability}/{q.durability}" for q in qos)


def format_bag_info(info: BagInfo) -> str:
    """Human-readable bag summary in the layout of `ros2 bag info`."""
    size = info.size_bytes
    unit = next(
        u for u, lim in (("B", 2**10), ("KiB", 2**20), ("MiB", 2**30), ("GiB", 2**99)) if size < lim
    )
    scale = {"B": 1, "KiB": 2**10, "MiB": 2**20, "GiB": 2**30}[unit]
    lines = [
        f"Files:             {', '.join(info.files)}",
        f"Bag size:          {size / scale:.1f} {unit}",
        f"Storage id:        {info.storage}",
        f"ROS distro:        {info.ros_distro or 'unknown'}",
        f"Duration:          {info.duration_ns / 1e9:.9f}s",
    ]
    if info.message_count:
        lines += [
            f"Start:             {_fmt_time(info.start_ns)}",
            f"End:               {_fmt_time(info.end_ns)}",
        ]
    lines.append(f"Messages:          {info.message_count}")
    lines.append("Topic information:")
    for t in info.topics.values():
        note = f" | SKIPPED: {t.problem}" if t.problem else ""
        lines.append(
            f"  Topic: {t.name} | Type: {t.msgtype} | Count: {t.count} | Serialization Format: "
            f"{t.serialization_format} | QoS: {_fmt_qos(t.qos)}{note}"
        )
    return "\n".join(lines)
