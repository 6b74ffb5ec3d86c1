"""Reading bags: recorded messages as (topic, type, time, raw CDR, decoded), topic listings, QoS.

Decoding uses rosbags' AnyReader with the message definitions stored in the bag, so bags from
other tools (ros2 bag record, Foxglove, ...) with the same type names decode. AnyReader itself
gives up on the whole bag if one topic's definition is broken; here such topics are set aside
and counted as skipped while every other topic still reads.

Damage inside a finished bag is found before anything is read: every chunk the MCAP index
lists is checked (sizes, CRC, records) and a bad one is taken out of the reading, its messages
counted as unreadable per topic (from the index), so the rest of the bag still reads. Counts
and the time range come from the MCAP index of the chunks that read, not from metadata.yaml;
where metadata.yaml disagrees, that is reported as damage too.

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

from .chunks import ChunkCheck, check_indexed_chunks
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
    lost: int = 0  # messages in damaged chunks (by the MCAP index), not readable
    #: How the recorded definition differs from today's type (BagReader.changed_definitions);
    #: empty when it is today's (or today's store lacks the type).
    changed: str = ""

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
    damage: list[str] = field(default_factory=list)  # what is wrong with the bag; [] if nothing
    crc: str = ""  # whether chunks carry CRCs (corruption inside a chunk is only seen if so)

    @property
    def damaged(self) -> bool:
        """True when part of the bag cannot be read or its metadata disagrees with it."""
        return bool(self.damage)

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
        self.checks: list[ChunkCheck] = []  # one per MCAP file, set by open()
        self.lost: dict[str, int] = {}  # topic -> messages in damaged chunks
        self._counts: dict[str, int] | None = None  # topic -> messages in readable chunks
        self._span: tuple[int, int] = (0, 0)  # first and last log time in readable chunks
        self._any: _TolerantAnyReader | None = None
        self._changed: dict[str, str] | None = None  # changed_definitions, once per open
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
        if reason := state.reason:
            state.refuse_if_recording()
            state.refuse_if_not_mcap()
            raise UnfinishedBagError(bag, f"{reason}; run `lirl bag repair {bag}` first")
        try:
            reader = _TolerantAnyReader([bag], default_typestore=self.default_typestore)
            reader.open()
        except (AnyReaderError, ReaderError, FileNotFoundError, KeyError, ValueError) as err:
            raise BagError(bag, f"cannot open bag: {err}") from err
        self._any = reader
        self._changed = None
        self._set_damaged_chunks_aside(reader)
        for msgtype, problem in reader.hash_mismatches.items():
            log.info("%s: type hash mismatch for %s (%s); decoding anyway", bag, msgtype, problem)
        return self

    def _set_damaged_chunks_aside(self, reader: _TolerantAnyReader) -> None:
        """Check every indexed chunk; keep bad ones from rosbags, count what they held."""
        counts: dict[str, int] = {}
        first, last = 2**63 - 1, 0
        storages = []
        for sub in reader.readers:  # a unified Reader around a DirectoryReader or a storage
            inner = getattr(sub, "storage", sub)
            storages += list(getattr(inner, "storages", [inner]))
        for storage in storages:
            if not hasattr(storage, "chunks") or not hasattr(storage, "path"):
                return  # not MCAP (sqlite3): rosbags' own counts stand
        for storage in storages:
            topics = {c.id: c.topic for c in storage.connections}
            infos = list(storage.chunks)
            check = check_indexed_chunks(Path(storage.path), infos)
            self.checks.append(check)
            bad = {d.offset for d in check.damaged}
            for damage in check.damaged:
                for cid, n in damage.messages.items():
                    topic = topics.get(cid, f"channel {cid}")
                    self.lost[topic] = self.lost.get(topic, 0) + n
                log.warning("%s: damaged chunk at offset %d skipped: %s", self.bag,
                            damage.offset, damage.reason)
            good = [c for c in infos if c.chunk_start_offset not in bad]
            storage.chunks[:] = good
            if not good and infos:  # rosbags would fall back to a linear scan of the file
                storage.messages = _no_messages
            for chunk in good:
                for cid, n in chunk.channel_count.items():
                    if n and (topic := topics.get(cid)) is not None:
                        counts[topic] = counts.get(topic, 0) + n
                if any(chunk.channel_count.values()):
                    first = min(first, chunk.message_start_time)
                    last = max(last, chunk.message_end_time)
        self._counts = counts
        self._span = (first, last) if last else (0, 0)

    def damage(self) -> list[str]:
        """What is wrong with the open bag: damaged chunks, counts metadata.yaml gets wrong."""
        out = []
        for check in self.checks:
            for d in check.damaged:
                n = sum(d.messages.values())
                out.append(f"{d.file}: chunk at offset {d.offset} unreadable ({d.reason}); "
                           f"{n} messages skipped")
            out += [f"{check.file}: chunk at offset {at} has a damaged length field (its data "
                    "reads through the index)" for at in check.misframed]
        if self._counts is not None and self.state is not None and self.state.metadata:
            said = {}
            for entry in self.state.metadata.get("topics_with_message_count") or []:
                try:
                    said[str(entry["topic_metadata"]["name"])] = int(entry["message_count"])
                except (KeyError, TypeError, ValueError):
                    continue
            holds = {t: self._counts.get(t, 0) + self.lost.get(t, 0)
                     for t in set(said) | set(self._counts) | set(self.lost)}
            wrong = sorted(t for t in holds if said.get(t, 0) != holds[t])
            if wrong:
                out.append("metadata.yaml counts disagree with the MCAP index: " + ", ".join(
                    f"{t} {said.get(t, 0)} (file {holds[t]})" for t in wrong))
        return out

    def crc_state(self) -> str:
        """Whether the chunks carry CRCs, in words."""
        total = sum(c.chunks for c in self.checks)
        with_crc = sum(c.with_crc for c in self.checks)
        if not self.checks:
            return ""
        if with_crc == total:
            return f"all {total} chunks"
        if with_crc == 0:
            return f"none of {total} chunks (corruption inside a chunk cannot be detected)"
        return f"{with_crc} of {total} chunks"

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
        changed = self.changed_definitions()
        out: dict[str, TopicSummary] = {}
        for name, info in sorted(reader.topics.items()):
            conns = info.connections
            qos = [TopicQos.from_rosbags(q) for c in conns for q in c.ext.offered_qos_profiles]
            problems = [reader.undecodable[c.id] for c in conns if c.id in reader.undecodable]
            count = int(info.msgcount) if self._counts is None else self._counts.get(name, 0)
            out[name] = TopicSummary(
                name=name,
                msgtype=info.msgtype or "/".join(sorted({c.msgtype for c in conns})),
                count=count,
                serialization_format=getattr(conns[0].ext, "serialization_format", "cdr"),
                qos=qos,
                problem="; ".join(problems),
                lost=self.lost.get(name, 0),
                changed=changed.get(name, ""),
            )
        return out

    def changed_definitions(self) -> dict[str, str]:
        """Topics whose stored definition is not today's (the typestore's), each with how it
        differs: their messages may not decode with today's types (see bags.compat).

        Compared by RIHS01 hash, both computed here from definitions (stored digests may come
        from other tools' hashing); types today's store lacks and undecodable topics are left
        out: there is nothing of today's to compare them with, or nothing to read. Computed
        once per open (topics() and each replay's TodayTypes ask).
        """
        if self._changed is not None:
            return dict(self._changed)
        reader = self._reader
        today = self.default_typestore
        out: dict[str, str] = {}
        for conn in reader.connections:
            msgtype = conn.msgtype
            if conn.id in reader.undecodable or msgtype not in today.fielddefs:
                continue
            try:
                same = reader.typestore.hash_rihs01(msgtype) == today.hash_rihs01(msgtype)
            except Exception:  # noqa: BLE001 - a definition rosbags cannot hash: not known same
                same = False
            if not same:
                out[conn.topic] = _field_changes(reader.typestore, today, msgtype)
        self._changed = out
        return dict(out)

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
        topics = self.topics()
        if self._counts is None:
            count = reader.message_count
            start = reader.start_time if count else 0
            end = max(0, reader.end_time - 1) if count else 0  # rosbags' end is last + 1
        else:
            count = sum(t.count for t in topics.values())
            start, end = self._span if count else (0, 0)
        sub = reader.readers[0]
        return BagInfo(
            path=self.bag,
            files=files,
            size_bytes=sum((self.bag / f).stat().st_size for f in files if (self.bag / f).exists()),
            storage=state.storage,
            ros_distro=str(getattr(sub, "ros_distro", "") or ""),
            message_count=count,
            start_ns=start,
            end_ns=end,
            topics=topics,
            damage=self.damage(),
            crc=self.crc_state(),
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
        wanted = {c.topic for c in conns}
        self.skipped = {t: n for t, n in self.lost.items() if t in wanted and n}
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
            log.warning("%s: skipped unreadable messages: %s", self.bag, self.skipped)


#: A changed definition whose top-level field names are all the same.
UNNAMED_CHANGE = "a field's type (or a nested type) changed"


#: The most field names _field_changes lists on each side (a recorded definition may be huge).
MAX_NAMED_FIELDS = 8


def _field_changes(recorded: Typestore, today: Typestore, msgtype: str) -> str:
    """How a recorded definition differs from today's, by top-level field names (at most
    MAX_NAMED_FIELDS each way, the rest counted)."""
    names = [[name for name, _ in store.fielddefs[msgtype][1]] for store in (recorded, today)]
    kept = [set(n) for n in names]
    gained = [n for n in names[1] if n not in kept[0]]
    lost = [n for n in names[0] if n not in kept[1]]
    parts = [f"today's has {_some(gained)}"] if gained else []
    parts += [f"the recording has {_some(lost)}, today's not"] if lost else []
    return "; ".join(parts) or UNNAMED_CHANGE


def _some(names: list[str]) -> str:
    """The first MAX_NAMED_FIELDS names (each cut to 64 characters), the rest counted."""
    shown = ", ".join(n if len(n) <= 64 else n[:61] + "..." for n in names[:MAX_NAMED_FIELDS])
    more = len(names) - MAX_NAMED_FIELDS
    return f"{shown} and {more} more" if more > 0 else shown


def _no_messages(*args: object, **kwargs: object) -> Iterator[tuple]:
    """A storage's messages() when every chunk of it is damaged: nothing to read."""
    return iter(())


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
    """Topics with types, counts and QoS, time range and size, like `ros2 bag info`; also
    which topics were recorded with another definition than today's."""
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
    if info.crc:
        lines.append(f"Chunk CRCs:        {info.crc}")
    if info.damage:
        lines.append(f"DAMAGED:           {len(info.damage)} problem(s); `lirl bag repair "
                     f"{info.path}` keeps every intact chunk")
        lines += [f"  {d}" for d in info.damage]
    if changed := [t for t in info.topics.values() if t.changed]:
        # said here: a live subscriber (today's types) may drop these without a word
        lines.append(f"Changed types:     {len(changed)} topic(s) recorded with another "
                     "definition than today's (a live subscriber may not decode them)")
        lines += [f"  {t.name} ({t.msgtype}): {t.changed}" for t in changed]
    lines.append("Topic information:")
    for t in info.topics.values():
        note = f" | SKIPPED: {t.problem}" if t.problem else ""
        if t.lost:
            note += f" | LOST in damaged chunks: {t.lost}"
        lines.append(
            f"  Topic: {t.name} | Type: {t.msgtype} | Count: {t.count} | Serialization Format: "
            f"{t.serialization_format} | QoS: {_fmt_qos(t.qos)}{note}"
        )
    return "\n".join(lines)
