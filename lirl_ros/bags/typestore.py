"""The message typestore: ROS 2 Kilted stock types plus lirl_interfaces, without rclpy.

rosbags needs every type it serialises to be registered. The stock Kilted store already has
std_msgs, geometry_msgs, builtin_interfaces and nav_msgs (Path, OccupancyGrid); the package's
own types are parsed from the same .msg files the ROS interface package is generated from, so
CDR written here is byte-compatible with what rclpy publishes.
"""

from __future__ import annotations

import os
import sys
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore

#: Pinned store: rclpy 9.x from the wheels is Kilted (Stores.LATEST also maps there today, but
#: pinning keeps bags stable when rosbags moves LATEST to a newer distribution).
STORE = Stores.ROS2_KILTED

PACKAGE = "lirl_interfaces"
DEMONSTRATION = f"{PACKAGE}/msg/Demonstration"
OBJECT_WORLD = f"{PACKAGE}/msg/ObjectWorld"
OBJECT_PLACEMENT = f"{PACKAGE}/msg/ObjectPlacement"
REWARD_GRID = f"{PACKAGE}/msg/RewardGrid"
LEARNER_STATUS = f"{PACKAGE}/msg/LearnerStatus"
PATH_DEMONSTRATION = f"{PACKAGE}/msg/PathDemonstration"
DEMONSTRATION_REQUEST = f"{PACKAGE}/msg/DemonstrationRequest"
NAV_PATH = "nav_msgs/msg/Path"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"

_SOURCE_MSG_DIR = Path(__file__).resolve().parents[2] / "msg_defs" / "msg"


def installed_dirs(package: str, kind: str) -> list[Path]:
    """Where an installed interface package keeps its ``kind`` ("msg", "srv") files: under the
    venv prefix, then each AMENT_PREFIX_PATH prefix, most authoritative first."""
    prefixes = [Path(sys.prefix)]
    prefixes += [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [prefix / "share" / package / kind for prefix in prefixes]


def msg_dirs() -> list[Path]:
    """Candidate directories holding lirl_interfaces .msg files, most authoritative first.

    An installed interface package (venv prefix, then AMENT_PREFIX_PATH) wins over the source
    tree because its generated Python types are what rclpy actually puts on the wire.
    """
    return [*installed_dirs(PACKAGE, "msg"), _SOURCE_MSG_DIR]


def find_msg_dir() -> Path:
    """The first existing directory with lirl_interfaces .msg files."""
    for candidate in msg_dirs():
        if candidate.is_dir() and any(candidate.glob("*.msg")):
            return candidate
    searched = ", ".join(str(d) for d in msg_dirs())
    raise FileNotFoundError(f"no {PACKAGE} .msg files found; searched {searched}")


def lirl_types(msg_dir: Path | None = None) -> Typesdict:
    """Parse every lirl_interfaces .msg file into a rosbags types dict (nested types included)."""
    directory = msg_dir if msg_dir is not None else find_msg_dir()
    typs: Typesdict = {}
    for path in sorted(directory.glob("*.msg")):
        text = path.read_text(encoding="utf-8")
        typs.update(get_types_from_msg(text, f"{PACKAGE}/msg/{path.stem}"))
    return typs


@lru_cache(maxsize=1)
def get_lirl_typestore() -> Typestore:
    """The shared typestore (built once; rosbags typestores are safe to share for serde)."""
    store = get_typestore(STORE)
    store.register(lirl_types())
    return store


def serialize(msg: object, msgtype: str, typestore: Typestore | None = None) -> bytes:
    """CDR-serialise a rosbags message object; bytes (not rosbags' memoryview) so rclpy takes it."""
    store = typestore if typestore is not None else get_lirl_typestore()
    return bytes(store.serialize_cdr(msg, msgtype))


def deserialize(
    raw: bytes | memoryview, msgtype: str, typestore: Typestore | None = None
) -> object:
    """Decode CDR bytes into a rosbags message object of ``msgtype``."""
    store = typestore if typestore is not None else get_lirl_typestore()
    return store.deserialize_cdr(raw, msgtype)


def new_message(msgtype: str, typestore: Typestore | None = None, **fields: object) -> object:
    """Construct a rosbags message object (all fields must be given, as rosbags requires)."""
    store = typestore if typestore is not None else get_lirl_typestore()
    return store.types[msgtype](**fields)


def definition_and_hash(msgtype: str, typestore: Typestore | None = None) -> tuple[str, str]:
    """The concatenated ros2msg definition and RIHS01 hash rosbag2 stores for ``msgtype``."""
    store = typestore if typestore is not None else get_lirl_typestore()
    msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
    return msgdef, store.hash_rihs01(msgtype)


def hash_from_definition(msgtype: str, msgdef: str) -> str:
    """RIHS01 hash of a stored ros2msg definition, for bags whose metadata lost the hash.

    Raises TypesysError (or KeyError for unresolved nested types) if the text does not parse.
    """
    scratch = get_typestore(Stores.EMPTY)
    scratch.register(get_types_from_msg(msgdef, msgtype))
    if msgtype not in scratch.fielddefs:
        raise TypesysError(f"definition does not define {msgtype!r}")
    return scratch.hash_rihs01(msgtype)
