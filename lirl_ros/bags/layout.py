"""A bag directory's layout and state, asked in one place.

A bag is a directory with ``metadata.yaml`` and its MCAP file(s); while a BagWriter records,
``.recording.lock`` (pid, host) marks it. Reader, repair, playback and writer all ask the same
questions (which directory, which files, finished or not, recorded right now or not), so
bag_state() answers them once and the answer travels as a frozen BagState.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import stat
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from ruamel.yaml import YAML

from .errors import BagError, BagInUseError, BagNotFoundError, NotABagError

__all__ = [
    "LOCK_NAME",
    "MAGIC",
    "METADATA_NAME",
    "BagState",
    "bag_name",
    "bag_state",
    "clear_lock",
    "fsync_path",
    "live_recorder",
    "load_metadata",
    "mcap_files",
    "mcap_is_finished",
    "resolve_bag_dir",
    "rosbag2_writer",
    "stamp_distro",
    "stamp_mcap_distro",
    "write_lock",
]

#: Written into the bag directory while recording, removed on close: lets readers refuse to
#: "repair" a bag that a live recorder is still appending to.
LOCK_NAME = ".recording.lock"
METADATA_NAME = "metadata.yaml"
#: The largest metadata.yaml or lock file read (a bag's metadata is a few kB per topic).
MAX_SIDE_FILE = 16 * 1024 * 1024

MAGIC = b"\x89MCAP0\r\n"  # opens and closes every MCAP file
OP_FOOTER = 0x02
FOOTER_LEN = 1 + 8 + 20  # opcode, length, footer body


# -- files ----------------------------------------------------------------------------------------


def _check_exists(path: Path) -> None:
    """BagNotFoundError for a missing path, BagError for a symlink loop (which Path.exists
    reports as missing and Path.resolve raises RuntimeError for)."""
    try:
        os.stat(path)
    except FileNotFoundError as error:
        raise BagNotFoundError(path, "no such file or directory") from error
    except OSError as error:
        if error.errno == errno.ELOOP:
            raise BagError(path, "symlink loop") from error
        raise BagError(path, f"cannot read ({error.strerror or error})") from error


def resolve_bag_dir(path: Path | str) -> Path:
    """The bag directory for a path that is the directory itself or one of its .mcap files."""
    path = Path(path)
    _check_exists(path)
    if path.is_file():
        if path.suffix == ".mcap":
            return path.parent
        raise NotABagError(path, "is a file; expected a rosbag2 bag directory (or its .mcap)")
    return path


def bag_name(path: Path | str) -> str:
    """The bag directory's own name for a path to it or to its .mcap (resolved: `.` names
    the directory); BagError for a missing path or a symlink loop."""
    bag = resolve_bag_dir(path)
    try:
        return bag.resolve(strict=True).name
    except (OSError, RuntimeError) as error:  # a loop further up the path
        raise BagError(path, f"cannot resolve ({error})") from error


def _small_text(path: Path) -> str:
    """A small side file's text (metadata.yaml, the lock); OSError unless it is a regular file
    of at most MAX_SIDE_FILE bytes, checked before opening, so a FIFO never blocks the read."""
    info = path.stat()
    if not stat.S_ISREG(info.st_mode):
        raise OSError(f"{path.name} is not a regular file")
    if info.st_size > MAX_SIDE_FILE:
        raise OSError(f"{path.name} is larger than {MAX_SIDE_FILE} bytes")
    return path.read_text(encoding="utf-8")


def load_metadata(bag: Path) -> dict | None:
    """The rosbag2_bagfile_information mapping of metadata.yaml, or None if absent/unreadable."""
    try:
        doc = YAML(typ="safe").load(_small_text(bag / METADATA_NAME))
    except Exception:  # missing, unreadable or not YAML: all mean "rebuild it"
        return None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    return info if isinstance(info, dict) else None


def mcap_files(bag: Path, metadata: dict | None) -> list[Path]:
    """The bag's storage files: those metadata.yaml names, else every *.mcap in the directory."""
    if (named := _named_files(bag, metadata)) and all(f.is_file() for f in named):
        return named
    return sorted(p for p in bag.glob("*.mcap") if p.is_file())


def _named_files(bag: Path, metadata: dict | None) -> list[Path]:
    if metadata is None:
        return []
    names = metadata.get("relative_file_paths") or []
    if not isinstance(names, list):
        return []
    return [bag / Path(str(n)).name for n in names]


def _starts_with_magic(path: Path) -> bool:
    """False for a file that is not MCAP at all (or cannot be read)."""
    try:
        with path.open("rb") as fh:
            return fh.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def mcap_is_finished(path: Path) -> bool:
    """True if the file ends with an MCAP footer and the closing magic (cheap tail check)."""
    try:
        with path.open("rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            if size < 2 * len(MAGIC) + FOOTER_LEN:
                return False
            fh.seek(size - len(MAGIC) - FOOTER_LEN)
            tail = fh.read()
    except OSError:
        return False
    return tail[-8:] == MAGIC and tail[0] == OP_FOOTER and tail[1:9] == (20).to_bytes(8, "little")


def rosbag2_writer(path: Path, custom_data: Mapping[str, str] | None = None) -> Writer:
    """A rosbags Writer, not yet open, for what every bag made here is: rosbag2 v9, MCAP."""
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    for key, value in (custom_data or {}).items():
        writer.set_custom_data(key, str(value))
    return writer


#: What metadata.yaml's ros_distro names: the distribution of the message definitions inside
#: (the typestore's); rosbags' writer itself writes "rosbags".
ROS_DISTRO = "kilted"


def _metadata_yaml() -> YAML:
    """The YAML dialect rosbags writes bag metadata in (safe, block style)."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    return yaml


def stamp_distro(bag: Path) -> None:
    """Set metadata.yaml's ros_distro to ROS_DISTRO after rosbags wrote it (atomic replace)."""
    path = bag / METADATA_NAME
    yaml = _metadata_yaml()
    document = yaml.load(path.read_text(encoding="utf-8"))
    info = document.get("rosbag2_bagfile_information") if isinstance(document, dict) else None
    if not isinstance(info, dict) or info.get("ros_distro") == ROS_DISTRO:
        return
    info["ros_distro"] = ROS_DISTRO
    scratch = path.with_name(path.name + ".tmp")
    with scratch.open("w", encoding="utf-8") as handle:
        yaml.dump(document, handle)
    scratch.replace(path)


def stamp_mcap_distro(storage: Any) -> None:
    """Make a rosbags McapWriter (an opened Writer's .storage) name ROS_DISTRO in the MCAP
    file's own metadata record too, not only in metadata.yaml.

    rosbag2 (Jazzy, Kilted) ends an MCAP file with a metadata record "rosbag2" whose
    ``serialized_metadata`` is the bag's metadata as YAML, ``ros_distro`` included, and takes
    the distribution from there when it reads the file alone; rosbags writes that record with
    ``ros_distro: rosbags``. This wraps its close(version, metadata) to write ROS_DISTRO there.
    """
    original: Callable[[int, str], None] = storage.close
    if getattr(original, "_stamps_distro", False):
        return

    def close_with_distro(version: int, metadata: str) -> None:
        yaml = _metadata_yaml()
        info = yaml.load(metadata)
        if isinstance(info, dict):
            info["ros_distro"] = ROS_DISTRO
            text = StringIO()
            yaml.dump(info, text)
            metadata = text.getvalue().strip()  # as rosbags hands it over
        original(version, metadata)

    close_with_distro._stamps_distro = True  # type: ignore[attr-defined]
    storage.close = close_with_distro


def fsync_path(path: Path) -> None:
    """fsync a file by name (rosbags closes its handles before we could)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# -- the recording lock ---------------------------------------------------------------------------


def _process_start(pid: int) -> str | None:
    """Boot id and start time (clock ticks since boot) of a process: a PID reused by another
    process after the recorder died has another start, so a stale lock is told apart."""
    try:
        proc_stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii")
        boot = Path("/proc/sys/kernel/random/boot_id").read_text(encoding="ascii").strip()
    except OSError:
        return None
    fields = proc_stat[proc_stat.rindex(")") + 2 :].split()
    return f"{boot}:{fields[19]}" if len(fields) > 19 else None  # field 22 of stat


def write_lock(bag: Path) -> None:
    """Mark the bag as being recorded by this process (read back by live_recorder)."""
    lock = {"pid": os.getpid(), "host": socket.gethostname(), "start": _process_start(os.getpid())}
    (bag / LOCK_NAME).write_text(json.dumps(lock), encoding="utf-8")


def clear_lock(bag: Path) -> None:
    """Unmark the bag: recording finished (or the bag was repaired)."""
    (bag / LOCK_NAME).unlink(missing_ok=True)


def live_recorder(bag: Path) -> int | None:
    """PID of a live BagWriter on this host that holds the bag's lock file, else None."""
    return _lock_holder(bag)[0]


def _lock_holder(bag: Path) -> tuple[int | None, bool]:
    """(pid of the live process the lock names, whether it is surely the recorder).

    A lock with the recorder's start time is checked against the live process's: a reused PID
    does not count. A lock without one (older writers) names a live process that may or may
    not be the recorder: unconfirmed.
    """
    try:
        lock = json.loads(_small_text(bag / LOCK_NAME))
        pid, host = int(lock["pid"]), str(lock["host"])
        start = lock.get("start")
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None, False
    if host != socket.gethostname():
        return None, False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None, False
    except PermissionError:
        pass
    if start is None:
        return pid, False
    live = _process_start(pid)
    if live is not None and live != start:
        return None, False  # the PID now belongs to another process
    return pid, True


# -- state ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BagState:
    """What a bag directory holds and whether it is finished, read once by bag_state()."""

    path: Path  # the bag directory
    metadata: dict | None = field(compare=False)  # rosbag2_bagfile_information, None if unusable
    metadata_state: str  # ok, missing or unreadable
    files: tuple[Path, ...]  # the storage files (see mcap_files)
    unfinished: tuple[str, ...]  # names of files without an MCAP footer
    not_mcap: tuple[Path, ...]  # files that do not even start like an MCAP file
    recorder: int | None  # pid of a live recorder holding the lock, else None
    recorder_unconfirmed: bool = False  # the lock names a live PID but not its start time
    missing: tuple[str, ...] = ()  # files metadata.yaml names that are not there
    listed: bool = False  # files are the ones metadata.yaml names (else a directory listing)

    @property
    def is_bag(self) -> bool:
        """Something to read or repair: a metadata.yaml or at least one storage file."""
        return self.metadata is not None or bool(self.files)

    @property
    def storage(self) -> str:
        """The storage plugin metadata.yaml names (mcap when it names none)."""
        return str((self.metadata or {}).get("storage_identifier", "mcap"))

    @property
    def reason(self) -> str | None:
        """Why the bag is unfinished or its metadata stale (None if it looks finished)."""
        if not self.files:
            return None
        has_mcap = any(f.suffix == ".mcap" for f in self.files)
        if self.storage != "mcap":
            if has_mcap and not self.listed:
                return (f"metadata.yaml names storage {self.storage!r} and files that are not "
                        "there; the bag holds MCAP")
            return None  # another storage (sqlite3): not ours to judge
        if self.unfinished:
            names = ", ".join(self.unfinished)
            return f"MCAP file(s) without footer (recording not closed): {names}"
        if self.metadata is None:
            return f"metadata.yaml {self.metadata_state}"
        if self.missing:
            return f"metadata.yaml names missing file(s): {', '.join(self.missing)}"
        if not self.listed:
            return "metadata.yaml names no storage file of the bag"
        return None

    def refuse_if_ambiguous(self) -> None:
        """BagError for several .mcap files that no metadata.yaml ties together.

        They may be one split recording or copies of the same one (learned twice if merged);
        only metadata.yaml can say which, so repair does not guess.
        """
        if not self.listed and len(self.files) > 1:
            names = ", ".join(f.name for f in self.files)
            raise BagError(
                self.path,
                f"{len(self.files)} MCAP files ({names}) and no metadata.yaml naming them: they "
                "may be copies of one recording; move all but one out (or give each its own "
                "directory) and repair again",
            )

    def refuse_if_recording(self) -> None:
        """BagInUseError while a live recorder holds an unfinished bag: reading it would race."""
        if (reason := self.reason) and self.recorder is not None:
            raise BagInUseError(
                self.path, f"{reason}; still being recorded by process {self.recorder}"
            )

    def refuse_if_not_mcap(self) -> None:
        """NotABagError naming the first storage file that is not MCAP at all."""
        if self.not_mcap:
            raise NotABagError(self.not_mcap[0], "not an MCAP file (bad magic)")


def bag_state(path: Path | str) -> BagState:
    """Resolve ``path`` to its bag directory and answer every state question about it once.

    Raises BagNotFoundError / NotABagError for paths that cannot be a bag at all.
    """
    bag = resolve_bag_dir(path)
    metadata = load_metadata(bag)
    files = mcap_files(bag, metadata)
    named = _named_files(bag, metadata)
    recorder, confirmed = _lock_holder(bag)
    ours = str((metadata or {}).get("storage_identifier", "mcap")) == "mcap"
    if metadata is not None:
        metadata_state = "ok"
    else:
        metadata_state = "unreadable" if (bag / METADATA_NAME).exists() else "missing"
    return BagState(
        path=bag,
        metadata=metadata,
        metadata_state=metadata_state,
        files=tuple(files),
        unfinished=tuple(f.name for f in files
                         if (ours or f.suffix == ".mcap") and not mcap_is_finished(f)),
        not_mcap=tuple(f for f in files
                       if (ours or f.suffix == ".mcap") and not _starts_with_magic(f)),
        recorder=recorder,
        recorder_unconfirmed=recorder is not None and not confirmed,
        missing=tuple(f.name for f in named if not f.is_file()),
        listed=bool(named) and files == named,
    )
