"""Map files as map_server (Nav2) reads and writes them: a YAML next to a PGM (docs/maps.md).

YAML keys: image (relative to the YAML), mode (trinary | scale | raw; default trinary),
resolution, origin [x, y, yaw], negate, occupied_thresh, free_thresh. A pixel's shade is
v / maxval and its occupancy p = 1 - shade (p = shade with negate). Trinary: p > occupied_thresh
-> 100, p < free_thresh -> 0, else -1. Scale: the same ends, in between
rint(100 (p - free) / (occupied - free)) as Nav2 does (ROS 1 used 99); a transparent pixel
(PNG) is -1. Raw: round(shade * 255) where it lies in 0..100, else -1. Image row 0 is the top
of the map (largest y), OccupancyGrid data starts at y = 0, so rows are flipped. Layer images:
feature value = shade (v / 255 for 8 bits), transparent -> NaN, same rows.

A map file may come from anyone, so reading is bounded before it costs anything
(docs/architecture.md, "Input limits"): only regular files of bounded size are read, the YAML
without anchors or aliases, an image's size is checked from its header against the receivers'
limit before it is decoded, and the learning cells against the learner's before a world is built.
"""

from __future__ import annotations

import io
import math
import os
import stat
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from lirl_ros.core.io.files import FileFormatError
from lirl_ros.core.worlds.limits import MAX_GRID_CELLS, MAX_LEARNER_MAP_CELLS
from lirl_ros.core.worlds.mapworld import MapWorld, pooled_map_world
from lirl_ros.core.worlds.pooling import learning_pooling, map_cells_of
from lirl_ros.core.worlds.world import GridGeometry, World

__all__ = [
    "COST_LETHAL",
    "CostMap",
    "MAX_MAP_IMAGE_BYTES",
    "MAX_MAP_YAML_BYTES",
    "MapFile",
    "cost_from_reward",
    "export_costmap",
    "learned_costmap",
    "load_map_world",
    "read_image",
    "read_layer",
    "read_map",
    "read_pgm",
    "write_map",
    "write_pgm",
]

MapMode = Literal["trinary", "scale", "raw"]
MAP_MODES: tuple[MapMode, ...] = ("trinary", "scale", "raw")
REQUIRED_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
#: Cost of a blocked cell in an exported cost map (OccupancyGrid's occupied, Nav2's lethal).
COST_LETHAL = 100
#: Exported costs of free cells span 0..COST_FREE_MAX: below lethal for Nav2's static layer.
COST_FREE_MAX = 99
#: Pixels map_saver writes in trinary mode: free, occupied, unknown.
FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL = 254, 0, 205
#: Thresholds written with a trinary map (254 -> p 0.004 free; 205 -> p 0.196 unknown).
TRINARY_THRESHOLDS = (0.65, 0.1)
#: Saver classification of occupancy values into trinary pixels (as map_saver's 65 / 25).
SAVE_OCCUPIED, SAVE_FREE = 65, 25
#: Largest map YAML read, in bytes: map_saver writes a few hundred.
MAX_MAP_YAML_BYTES = 64 * 1024
#: Largest image file read, in bytes: an ASCII PGM of MAX_GRID_CELLS 16-bit pixels (6 characters
#: each) fits; a larger file cannot hold a map that is decoded.
MAX_MAP_IMAGE_BYTES = 6 * MAX_GRID_CELLS + 64 * 1024


@dataclass(frozen=True)
class MapFile:
    """A map read from a map_server YAML: geometry and OccupancyGrid data (-1..100, y = 0 first)."""

    path: Path
    image: Path
    geometry: GridGeometry
    occupancy: np.ndarray
    mode: MapMode
    negate: bool
    occupied_thresh: float
    free_thresh: float
    comment: str = ""


# ------------------------------------------------------------------ reading files

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def _not_regular(path: Path, mode: int, what: str) -> FileFormatError:
    kind = next((name for test, name in _KINDS if test(mode)), "not a plain file")
    return FileFormatError(f"{path}: not a regular file ({kind}); a map's {what} must be one")


def _read_regular(path: Path, limit: int, what: str, missing: str = "no such file") -> bytes:
    """The bytes of a regular file of at most `limit` bytes, else FileFormatError naming it.

    A FIFO blocks its reader, a device (/dev/zero) never ends and a directory is no file, so
    the file is stat'ed before it is opened, opened non-blocking (one swapped for a FIFO in
    between cannot block) and stat'ed again on the descriptor. A pseudo-file (/proc, /sys)
    that reads other than its stat size is refused as well."""
    try:
        info = os.stat(path)
    except FileNotFoundError as error:
        raise FileFormatError(f"{path}: {missing}") from error
    except OSError as error:
        raise FileFormatError(f"{path}: cannot read ({error.strerror or error})") from error
    if not stat.S_ISREG(info.st_mode):
        raise _not_regular(path, info.st_mode, what)
    if info.st_size > limit:
        raise FileFormatError(f"{path}: larger than {limit} bytes ({info.st_size}); not a "
                              f"map's {what}")
    try:
        with open(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as handle:
            mode = os.fstat(handle.fileno()).st_mode
            if not stat.S_ISREG(mode):
                raise _not_regular(path, mode, what)
            data = handle.read(limit + 1)
    except OSError as error:
        raise FileFormatError(f"{path}: cannot read ({error.strerror or error})") from error
    if len(data) != info.st_size:
        raise FileFormatError(f"{path}: read {len(data)} bytes where its size says "
                              f"{info.st_size}: a pseudo-file (/proc, /sys) or changed while "
                              "read")
    return data


def _check_pixels(path: Path, width: int, height: int) -> None:
    """Refuse an image, from its header, larger than any grid a receiver decodes."""
    if width * height > MAX_GRID_CELLS:
        raise FileFormatError(f"{path}: {width}x{height} pixels, more than {MAX_GRID_CELLS} "
                              "pixels (the largest grid a receiver decodes)")


# ------------------------------------------------------------------ images


def read_pgm(path: str | Path) -> tuple[np.ndarray, int]:
    """(pixels (rows top first, H x W), maxval) of a binary (P5) or ASCII (P2) PGM."""
    path = Path(path)
    return _decode_pgm(path, _read_regular(path, MAX_MAP_IMAGE_BYTES, "image", "no such image file"))


def _decode_pgm(path: Path, data: bytes) -> tuple[np.ndarray, int]:
    """read_pgm on the file's bytes: the size from the header is checked before decoding."""
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise FileFormatError(f"{path}: not a PGM image (magic {magic!r}, expected P5 or P2)")
    fields, position = [], 2
    while len(fields) < 3:  # width, height, maxval, with comments between
        while position < len(data) and data[position : position + 1].isspace():
            position += 1
        if position < len(data) and data[position : position + 1] == b"#":
            end = data.find(b"\n", position)
            position = len(data) if end < 0 else end + 1
            continue
        start = position
        while position < len(data) and data[position : position + 1].isdigit():
            position += 1
        if start == position:
            raise FileFormatError(f"{path}: PGM header is truncated or malformed")
        fields.append(int(data[start:position]))
    width, height, maxval = fields
    if width < 1 or height < 1 or not 1 <= maxval <= 65535:
        raise FileFormatError(f"{path}: PGM header has size {width}x{height}, maxval {maxval}")
    _check_pixels(path, width, height)
    count = width * height
    if magic == b"P2":
        try:  # at most `count` numbers are converted, whatever follows them
            values = np.array(data[position:].split(maxsplit=count)[:count], dtype=np.int64)
        except (ValueError, OverflowError) as error:
            raise FileFormatError(f"{path}: ASCII PGM holds a non-number") from error
        if values.size < count:
            raise FileFormatError(
                f"{path}: truncated image: {values.size} of {count} pixels present"
            )
        pixels = values[:count]
    else:
        position += 1  # the single whitespace after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        needed = count * dtype.itemsize
        if len(data) - position < needed:
            raise FileFormatError(
                f"{path}: truncated image: {len(data) - position} of {needed} data bytes present"
            )
        pixels = np.frombuffer(data, dtype=dtype, count=count, offset=position).astype(np.int64)
    if pixels.max(initial=0) > maxval or pixels.min(initial=0) < 0:
        raise FileFormatError(f"{path}: pixel values exceed maxval {maxval}")
    return pixels.reshape(height, width), maxval


def write_pgm(path: str | Path, pixels: np.ndarray, comment: str = "") -> None:
    """An 8-bit binary PGM (rows top first)."""
    pixels = np.asarray(pixels)
    if pixels.ndim != 2 or pixels.min(initial=0) < 0 or pixels.max(initial=0) > 255:
        raise ValueError("a PGM needs an H x W array of values 0..255")
    height, width = pixels.shape
    note = "".join(f"# {line}\n" for line in comment.splitlines())
    header = f"P5\n{note}{width} {height}\n255\n".encode()
    Path(path).write_bytes(header + np.ascontiguousarray(pixels, dtype=np.uint8).tobytes())


def read_image(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(shade in [0, 1] per pixel, rows top first; opaque mask or None) of a PGM, or of a PNG
    or other image through Pillow (channels averaged, as map_server does)."""
    path = Path(path)
    data = _read_regular(path, MAX_MAP_IMAGE_BYTES, "image", "no such image file")
    if path.suffix.lower() in (".pgm", ".pnm") or data[:2] in (b"P5", b"P2"):
        pixels, maxval = _decode_pgm(path, data)
        return pixels / float(maxval), None
    try:
        from PIL import Image  # Pillow: matplotlib's own image reader, already installed
    except ImportError as error:  # pragma: no cover
        raise FileFormatError(f"{path}: only PGM can be read without Pillow") from error
    broken = (OSError, ValueError, SyntaxError, EOFError)  # what Pillow raises on bad files
    try:
        with warnings.catch_warnings():  # refused below by the smaller limit
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            image = Image.open(io.BytesIO(data))  # reads the header only
    except Image.DecompressionBombError as error:
        raise FileFormatError(f"{path}: more than {MAX_GRID_CELLS} pixels (the largest grid "
                              f"a receiver decodes; {error})") from error
    except broken as error:
        raise FileFormatError(f"{path}: cannot read as an image ({error})") from error
    with image:
        _check_pixels(path, *image.size)
        try:
            image.load()
            bands = image.getbands()
            mode = "RGBA" if "A" in bands or "transparency" in image.info else "RGB"
            array = np.asarray(image.convert(mode), dtype=np.float64) / 255.0
        except broken as error:
            raise FileFormatError(f"{path}: cannot read as an image ({error})") from error
    shade = array[:, :, :3].mean(axis=2)
    opaque = array[:, :, 3] >= 1.0 if mode == "RGBA" else None
    return shade, opaque


def _grid(image: np.ndarray) -> np.ndarray:
    """Image rows (top first) as OccupancyGrid order (y = 0 first), flattened."""
    return np.ascontiguousarray(image[::-1]).ravel()


def _image(values: np.ndarray, geometry: GridGeometry) -> np.ndarray:
    """OccupancyGrid order as image rows, top first."""
    return np.asarray(values).reshape(geometry.height, geometry.width)[::-1]


# ------------------------------------------------------------------ YAML


def _load_yaml(path: Path) -> tuple[dict[str, Any], str]:
    """The YAML's mapping and its comment; anchors and aliases are refused before loading
    (a few hundred bytes of them expand to gigabytes), nesting too deep is invalid."""
    import yaml  # PyYAML: ROS 2's own YAML reader, in every ROS install

    try:
        text = _read_regular(path, MAX_MAP_YAML_BYTES, "YAML").decode("utf-8")
    except UnicodeDecodeError as error:
        raise FileFormatError(f"{path}: not a text (YAML) file") from error
    try:
        if any(isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None
               for event in yaml.parse(text, Loader=yaml.SafeLoader)):
            raise FileFormatError(f"{path}: anchors and aliases (&, *) are not allowed in a "
                                  "map YAML")
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise FileFormatError(f"{path}: not valid YAML ({error})") from error
    except RecursionError as error:
        raise FileFormatError(f"{path}: not valid YAML (nested too deeply)") from error
    except FileFormatError:
        raise
    except ValueError as error:  # a constructor's own, e.g. an integer of 5000 digits
        raise FileFormatError(f"{path}: not valid YAML ({error})") from error
    if not isinstance(document, dict):
        raise FileFormatError(f"{path}: a map YAML must be a mapping of keys")
    comment = "\n".join(line.lstrip("# ") for line in text.splitlines() if line.startswith("#"))
    return document, comment


def _number(path: Path, document: dict[str, Any], key: str) -> float:
    value = document[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FileFormatError(f"{path}: {key} must be a finite number, got {value!r}")
    return float(value)


def read_map(path: str | Path) -> MapFile:
    """A map_server YAML and its image as OccupancyGrid data (see the module docstring)."""
    path = Path(path)
    document, comment = _load_yaml(path)
    missing = [key for key in REQUIRED_KEYS if key not in document]
    if missing:
        raise FileFormatError(f"{path}: missing key(s) {', '.join(missing)}")
    mode = str(document.get("mode", "trinary")).lower()
    if mode not in MAP_MODES:
        raise FileFormatError(f"{path}: mode must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    resolution = _number(path, document, "resolution")
    occupied, free = (_number(path, document, k) for k in ("occupied_thresh", "free_thresh"))
    if not (0.0 <= free <= occupied <= 1.0):
        raise FileFormatError(
            f"{path}: need 0 <= free_thresh <= occupied_thresh <= 1, got {free}, {occupied}"
        )
    origin = document["origin"]
    if not isinstance(origin, list) or len(origin) != 3 or not all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        for v in origin
    ):
        raise FileFormatError(f"{path}: origin must be [x, y, yaw], got {origin!r}")
    negate = document["negate"]
    if negate not in (0, 1, True, False):
        raise FileFormatError(f"{path}: negate must be 0 or 1, got {negate!r}")
    image_path = Path(str(document["image"]))
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    shade, opaque = read_image(image_path)
    height, width = shade.shape
    try:
        geometry = GridGeometry(width, height, resolution, tuple(float(v) for v in origin))
    except ValueError as error:
        raise FileFormatError(f"{path}: {error}") from error
    p = shade if negate else 1.0 - shade
    if mode == "trinary":
        cells = np.where(p > occupied, 100, np.where(p < free, 0, -1))
    elif mode == "scale":
        span = occupied - free
        with np.errstate(divide="ignore", invalid="ignore"):
            between = np.rint((p - free) / span * 100.0) if span > 0 else np.full(p.shape, 100.0)
        cells = np.where(p > occupied, 100, np.where(p < free, 0, between))
        if opaque is not None:
            cells = np.where(opaque, cells, -1)
    else:
        raw = np.round(shade * 255.0)
        cells = np.where((raw >= 0) & (raw <= 100), raw, -1)
    occupancy = _grid(np.asarray(cells, dtype=np.int16))
    return MapFile(path, image_path, geometry, occupancy, mode, bool(negate), occupied, free,
                   comment)


def read_layer(path: str | Path, geometry: GridGeometry) -> np.ndarray:
    """A layer image as feature values (S,) in OccupancyGrid order: shade, transparent NaN."""
    path = Path(path)
    shade, opaque = read_image(path)
    if shade.shape != (geometry.height, geometry.width):
        raise FileFormatError(
            f"{path}: layer image is {shade.shape[1]}x{shade.shape[0]} pixels, the map "
            f"{geometry.width}x{geometry.height}"
        )
    if opaque is not None:
        shade = np.where(opaque, shade, np.nan)
    return _grid(shade)


def load_map_world(
    path: str | Path, layers: Mapping[str, str | Path] | None = None,
    cell_size: float | None = None, *, max_cells: int | None = None,
    cell_size_flag: str = "cell_size", **options: Any
) -> MapWorld:
    """A MapWorld from a map_server YAML and layer images, on learning cells of `cell_size`
    metres (None: the map's own; core.worlds.pooling); options go to MapWorld.

    The learning cells must be at most `max_cells` (None: the learner's
    MAX_LEARNER_MAP_CELLS), checked before a layer is read or a world built; the refusal
    names `cell_size_flag` as the way out."""
    map_file = read_map(path)
    limit = MAX_LEARNER_MAP_CELLS if max_cells is None else max_cells
    try:
        learning_pooling(map_file.geometry, cell_size, limit, cell_size_flag)
    except ValueError as error:
        raise FileFormatError(f"{map_file.path}: {error}") from error
    values = {name: read_layer(image, map_file.geometry) for name, image in (layers or {}).items()}
    try:
        return pooled_map_world(map_file.geometry, map_file.occupancy, values, cell_size,
                                **options)
    except ValueError as error:
        raise FileFormatError(f"{map_file.path}: {error}") from error


# ------------------------------------------------------------------ writing


def _yaml_text(
    image: str, mode: str, geometry: GridGeometry, occupied: float, free: float, comment: str
) -> str:
    note = "".join(f"# {line}\n" for line in comment.splitlines())
    origin = ", ".join(repr(float(v)) for v in geometry.origin)
    return (
        f"{note}image: {image}\nmode: {mode}\nresolution: {float(geometry.resolution)!r}\n"
        f"origin: [{origin}]\nnegate: 0\noccupied_thresh: {occupied!r}\n"
        f"free_thresh: {free!r}\n"
    )


def write_map(
    directory: str | Path,
    name: str,
    values: np.ndarray,
    geometry: GridGeometry,
    *,
    mode: MapMode = "trinary",
    comment: str = "",
) -> Path:
    """NAME.yaml + NAME.pgm that map_server loads; values are OccupancyGrid data (-1..100).

    trinary: >= 65 occupied, <= 25 free, else unknown (map_saver's rule); scale: exact for
    0..100 (thresholds 1.0 / 0.0, pixel 255 (1 - v / 100)), no unknown (PGM has no alpha);
    raw: exact, unknown as pixel 255. Returns the YAML's path.
    """
    if mode not in MAP_MODES:
        raise ValueError(f"mode must be one of {MAP_MODES}, got {mode!r}")
    if not name or "/" in name:
        raise ValueError(f"name must be a plain file name, got {name!r}")
    values = np.asarray(values)
    if values.size != geometry.n_cells:
        raise ValueError(f"{values.size} values for a {geometry.width}x{geometry.height} map")
    values = values.astype(np.int64).ravel()
    if values.min() < -1 or values.max() > 100:
        raise ValueError("map values must lie in -1..100")
    if mode == "trinary":
        pixels = np.where(values < 0, UNKNOWN_PIXEL, np.where(
            values >= SAVE_OCCUPIED, OCCUPIED_PIXEL,
            np.where(values <= SAVE_FREE, FREE_PIXEL, UNKNOWN_PIXEL)))
        occupied, free = TRINARY_THRESHOLDS
    elif mode == "scale":
        if values.min() < 0:
            raise ValueError("scale mode in a PGM cannot hold unknown (-1) cells: use trinary")
        pixels = np.rint(255.0 * (1.0 - values / 100.0))
        occupied, free = 1.0, 0.0
    else:
        pixels = np.where(values < 0, 255, values)
        occupied, free = TRINARY_THRESHOLDS  # unused by raw mode, required by the format
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    write_pgm(directory / f"{name}.pgm", _image(pixels, geometry).astype(np.uint8))
    yaml_path = directory / f"{name}.yaml"
    yaml_path.write_text(_yaml_text(f"{name}.pgm", mode, geometry, occupied, free, comment),
                         encoding="utf-8")
    return yaml_path


def cost_from_reward(reward: np.ndarray, blocked: np.ndarray | None,
                     free_reward: float | None = None) -> np.ndarray:
    """Costs 0..100 of a reward: free cells at or above `free_reward` cost 0 (free space), the
    rest rint(99 (free_reward - r) / (free_reward - min)) over the free cells' rewards (0 where
    none is below it); blocked cells COST_LETHAL. `free_reward` None is the free cells' best
    reward (a reward whose top is free space by construction: a true one, a driver's)."""
    reward = np.asarray(reward, dtype=np.float64)
    if reward.ndim != 1 or not np.all(np.isfinite(reward)):
        raise ValueError("reward must be a finite (S,) array")
    blocked = np.zeros(reward.shape, dtype=bool) if blocked is None else np.asarray(blocked, bool)
    free = reward[~blocked]
    low, high = float(free.min()), _free_level(free, free_reward)
    if high > low:
        cost = np.rint(COST_FREE_MAX * (high - np.minimum(reward, high)) / (high - low))
    else:
        cost = np.zeros(reward.shape)
    return np.where(blocked, COST_LETHAL, cost).astype(np.int16)


def _free_level(free: np.ndarray, free_reward: float | None) -> float:
    """The reward where free space starts over these free cells' rewards: `free_reward`, at
    most their best (None: their best)."""
    high = float(free.max()) if free_reward is None else min(float(free_reward), float(free.max()))
    if not math.isfinite(high):
        raise ValueError(f"free_reward must be finite, got {free_reward!r}")
    return high


@dataclass(frozen=True)
class CostMap:
    """A learned reward's Nav2 costs on the map's own cells (0..99 free, COST_LETHAL blocked),
    with the rewards that set its scale: r_free (free space at and above it) and r_min."""

    values: np.ndarray
    geometry: GridGeometry
    free_reward: float
    least_reward: float

    def comment(self, world_id: str) -> str:
        """The formula, for a cost map file's comment (costs back to rewards)."""
        return (
            f"lirl cost map of world {world_id}: cost = rint({COST_FREE_MAX} * (r_free - "
            f"min(r, r_free)) / (r_free - r_min))\nover the free cells' learned reward r "
            f"(r_free = {self.free_reward!r}: free space at and above it, r_min = "
            f"{self.least_reward!r});\n{COST_LETHAL} = blocked (lethal). Scale mode, thresholds "
            "1.0 / 0.0: the map's cell value is the cost."
        )


def learned_costmap(reward: np.ndarray, world: World, map_reward: np.ndarray | None = None,
                    free_reward: float | None = None) -> CostMap:
    """A learned reward as costs in the map's own geometry: low reward = high cost, rewards at
    or above `free_reward` (FitResult.free_reward; None: the best) free space, the map's
    blocked cells lethal. A world pooled onto coarser learning cells goes back cell by cell,
    or from `map_reward`, the reward per map cell (core.algorithms.transfer.reward_on_map).
    What `lirl export` writes and the learner publishes on lirl/costmap."""
    reward = np.asarray(reward, dtype=np.float64)
    if reward.shape != (world.n_states,):
        raise ValueError(f"reward must have shape ({world.n_states},), got {reward.shape}")
    cells = map_cells_of(world)
    blocked = np.zeros(reward.shape, bool) if world.blocked is None else world.blocked
    if map_reward is not None:
        reward, blocked = np.asarray(map_reward, dtype=np.float64), cells.map_blocked
        if reward.shape != (cells.pooling.map.n_cells,):
            raise ValueError(f"map_reward must have shape ({cells.pooling.map.n_cells},), got "
                             f"{reward.shape}")
    cost = cost_from_reward(reward, blocked, free_reward)  # scaled over the free cells given
    if cells.pooling.factor > 1 and map_reward is None:
        cost = cells.pooling.to_map(cells.pooling.fill_blocked(cost, blocked))
    cost = np.where(cells.map_blocked, COST_LETHAL, cost).astype(np.int16)
    free = reward[~blocked]
    return CostMap(cost, cells.pooling.map, _free_level(free, free_reward), float(free.min()))


def export_costmap(
    reward: np.ndarray, world: World, out_dir: str | Path, name: str = "lirl_cost",
    map_reward: np.ndarray | None = None, free_reward: float | None = None,
) -> Path:
    """learned_costmap as a Nav2 cost map file (scale mode) in the map's own geometry, the
    scale in the YAML's comment. Returns the YAML's path."""
    cost = learned_costmap(reward, world, map_reward, free_reward)
    return write_map(out_dir, name, cost.values, cost.geometry, mode="scale",
                     comment=cost.comment(world.world_id))
