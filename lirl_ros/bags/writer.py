"""BagWriter: rosbag2 (v9, MCAP, CDR) recording from serialized messages, crash-tolerant.

rosbags' MCAP writer keeps every message in an in-memory chunk until the chunk passes 1 MiB,
and writes the summary only on close, so a SIGKILLed recorder would lose everything since the
last full chunk. This wrapper closes the pending chunk and flushes the file on a fixed interval
(a background thread), bounding what a crash can lose to ``flush_interval`` seconds; repair.py
recovers the complete chunks of a file that never got its footer. Every chunk carries its
CRC32 (chunks.enable_chunk_crcs), so damage inside a finished bag is detected when read. While the bag is open its
directory holds the recording lock (layout.LOCK_NAME), so nobody repairs it under our feet.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Self

from rosbags.rosbag2 import Writer, WriterError

from .chunks import enable_chunk_crcs
from .errors import BagError
from .layout import (
    METADATA_NAME,
    clear_lock,
    fsync_path,
    rosbag2_writer,
    stamp_distro,
    stamp_mcap_distro,
    write_lock,
)
from .qos import QosSpec, to_qos_list
from .typestore import definition_and_hash, get_lirl_typestore, hash_from_definition, serialize

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FlushInfo:
    """What is durable after a flush: every message written before it."""

    messages: int
    bytes: int


def _check_mcap_internals(storage: object) -> None:
    """Fail loudly if rosbags' McapWriter no longer has the members flushing relies on."""
    for name in ("chunk", "chunks", "close_chunk", "bio"):
        if not hasattr(storage, name):
            raise BagError(
                getattr(storage, "path", "?"),
                f"rosbags McapWriter has no {name!r}; periodic flushing needs rosbags 0.11.9's "
                "internals (update lirl_ros/bags/writer.py for this rosbags version)",
            )


class BagWriter:
    """Write a rosbag2 directory (metadata.yaml + one .mcap) from raw CDR messages.

    Thread-safe: recorder callbacks on a multithreaded executor may call write() concurrently.
    Use as a context manager; leaving the block (even by an exception) finalises the bag.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        flush_interval: float | None = 1.0,
        fsync: bool = True,
        typestore: Typestore | None = None,
        custom_data: Mapping[str, str] | None = None,
        on_flush: Callable[[FlushInfo], None] | None = None,
    ) -> None:
        """Prepare (not yet create) a bag at ``path``, which must not exist.

        flush_interval: seconds between automatic flushes (None or 0: only on flush()/close()).
        fsync: also fsync on each flush, so the data survives power loss, not just a kill.
        on_flush: called after each flush (and the final one in close) that wrote data, under
        the writer lock, so keep it short.
        """
        self.path = Path(path)
        self.flush_interval = flush_interval
        self.fsync = fsync
        self.typestore = typestore if typestore is not None else get_lirl_typestore()
        self.custom_data = dict(custom_data or {})
        self.on_flush = on_flush
        self._lock = threading.RLock()
        self._writer: Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._written = 0
        self._flushed = 0
        self._closed = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- lifecycle -------------------------------------------------------------------------

    def open(self) -> Self:
        """Create the bag directory and .mcap file and start the flush thread."""
        with self._lock:
            if self._writer is not None or self._closed:
                raise BagError(self.path, "writer already opened")
            if self.path.exists():
                raise BagError(self.path, "exists already; a bag is never overwritten")
            writer = rosbag2_writer(self.path, self.custom_data)
            try:
                writer.open()
            except (WriterError, OSError) as err:
                raise BagError(self.path, f"cannot create bag: {err}") from err
            _check_mcap_internals(writer.storage)
            enable_chunk_crcs(writer.storage)  # rosbags writes 0: corruption would go unseen
            stamp_mcap_distro(writer.storage)  # rosbags names itself, not the distribution
            write_lock(self.path)
            self._writer = writer
        if self.flush_interval:
            self._thread = threading.Thread(
                target=self._flush_loop, name=f"bag-flush:{self.path.name}", daemon=True
            )
            self._thread.start()
        return self

    def close(self) -> None:
        """Flush, write the MCAP summary/footer and metadata.yaml; idempotent."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            if self._writer is None:
                return
            writer, self._writer = self._writer, None
            self._closed = True
            storage = writer.storage
            self._close_pending_chunk(storage)
            mcap_path = Path(storage.path)
            try:
                writer.close()
                stamp_distro(self.path)
            except (WriterError, OSError) as err:
                raise BagError(self.path, f"cannot finalise bag: {err}") from err
            if self.fsync:
                for done in (mcap_path, self.path / METADATA_NAME):
                    fsync_path(done)
            clear_lock(self.path)
            wrote = self._flushed != self._written
            self._flushed = self._written
            if wrote and self.on_flush is not None:
                self.on_flush(FlushInfo(self._flushed, mcap_path.stat().st_size))

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()  # keep what was recorded even when the recorder fails

    # -- topics and messages -------------------------------------------------------------------

    def add_topic(
        self,
        name: str,
        msgtype: str,
        offered_qos: QosSpec = "reliable",
        *,
        msgdef: str | None = None,
        type_hash: str | None = None,
    ) -> None:
        """Declare a topic before writing to it; the offered QoS goes into the bag metadata.

        offered_qos: 'latched' (KeepLast(1), RELIABLE, TRANSIENT_LOCAL), 'reliable',
        'best_effort', a profile (rosbags Qos, TopicQos, rclpy-like object, metadata dict), or
        a list of profiles (one per publisher). msgdef/type_hash: the ros2msg definition for a
        type the typestore does not know (hash computed from it if omitted).
        Declaring the same topic again with the same type and QoS is a no-op.
        """
        profiles = to_qos_list(offered_qos)
        if msgdef is None:
            if msgtype not in self.typestore.fielddefs:
                raise BagError(
                    self.path, f"unknown message type {msgtype!r} for {name}; pass msgdef="
                )
            msgdef, type_hash = definition_and_hash(msgtype, self.typestore)
        elif type_hash is None:
            try:
                type_hash = hash_from_definition(msgtype, msgdef)
            except Exception as err:
                raise BagError(self.path, f"bad definition for {msgtype}: {err}") from err
        with self._lock:
            writer = self._require_open()
            if (have := self._connections.get(name)) is not None:
                same_qos = have.ext.offered_qos_profiles == profiles
                if have.msgtype == msgtype and same_qos:
                    return
                raise BagError(
                    self.path, f"topic {name} already added as {have.msgtype} with other QoS"
                )
            conn = writer.add_connection(
                name, msgtype, msgdef=msgdef, rihs01=type_hash, offered_qos_profiles=profiles
            )
            self._connections[name] = conn
            self._counts[name] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one serialized (CDR) message; timestamp_ns is the receive time (log time)."""
        with self._lock:
            writer = self._require_open()
            conn = self._connections.get(topic)
            if conn is None:
                raise BagError(self.path, f"topic {topic} was not added; call add_topic first")
            writer.write(conn, int(timestamp_ns), data)
            self._counts[topic] += 1
            self._written += 1

    def write_message(self, topic: str, timestamp_ns: int, msg: object) -> None:
        """Serialize a rosbags message object with the topic's type and write it."""
        conn = self._connections.get(topic)
        if conn is None:
            raise BagError(self.path, f"topic {topic} was not added; call add_topic first")
        self.write(topic, timestamp_ns, serialize(msg, conn.msgtype, self.typestore))

    # -- durability ------------------------------------------------------------------------------

    def flush(self) -> FlushInfo:
        """Put every message written so far on disk as complete MCAP chunks."""
        with self._lock:
            writer = self._require_open()
            storage = writer.storage
            self._close_pending_chunk(storage)
            storage.bio.flush()
            if self.fsync:
                os.fsync(storage.bio.fileno())
            wrote = self._flushed != self._written
            self._flushed = self._written
            info = FlushInfo(self._flushed, storage.bio.tell())
            if wrote and self.on_flush is not None:
                self.on_flush(info)
            return info

    def _close_pending_chunk(self, storage: object) -> None:
        """Close rosbags' in-memory chunk so it is written to the file (rosbags internals)."""
        chunk = storage.chunk  # PendingChunk(message_start_time, message_end_time, bio, msgs)
        if not chunk.bio.tell():
            return
        if not chunk.msgs:  # only schema/channel records: MCAP wants zero times, not 2**63-1
            chunk.message_start_time = 0
            chunk.message_end_time = 0
        storage.close_chunk()

    def _flush_loop(self) -> None:
        assert self.flush_interval
        while not self._stop.wait(self.flush_interval):
            try:
                with self._lock:
                    if self._writer is None:
                        return
                    if self._flushed != self._written:
                        self.flush()
            except Exception:  # a full disk must not kill the thread silently
                log.exception("periodic flush of %s failed", self.path)

    # -- introspection -----------------------------------------------------------------------

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._written

    @property
    def flushed_count(self) -> int:
        """Messages known to be on disk (recoverable by repair after a crash)."""
        return self._flushed

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        with self._lock:
            return dict(self._counts)

    def _require_open(self) -> Writer:
        if self._writer is None:
            state = "closed" if self._closed else "not opened"
            raise BagError(self.path, f"writer is {state}")
        return self._writer

