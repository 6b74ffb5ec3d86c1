"""The layer map of docs/architecture.md, checked on the source: imports only point down.

core < bags < nodes < runs < commands < cli. The core imports no ROS at all, and bags no rclpy
(they read and write bags in any Python); a module may import its own layer and those below.
Read with ast, so it checks every module, imported or not.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lirl_ros"
#: Layers bottom-up; a layer may import the ones before it.
LAYERS = ["core", "bags", "nodes", "runs", "commands", "cli"]
#: The package's __init__ is of no layer: anything may import it, it imports nothing of ours.
NEUTRAL = {"__init__"}
ROS_MODULES = ("rclpy", "rcl_interfaces", "lirl_interfaces", "nav_msgs", "std_msgs",
               "geometry_msgs", "builtin_interfaces", "rosgraph_msgs")


def _layer(module: str) -> str | None:
    """The layer of a lirl_ros module name ('lirl_ros.nodes.qos' -> 'nodes')."""
    parts = module.split(".")
    if parts[0] != "lirl_ros":
        return None
    if len(parts) == 1 or parts[1] in NEUTRAL:
        return "neutral"
    return "cli" if parts[1] == "__main__" else parts[1]  # `python -m lirl_ros` is the CLI


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in a file, relative ones resolved; for
    `from PACKAGE import name` also PACKAGE.name (it may be a module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append((node.lineno, module))
            if node.module is None or module in ("lirl_ros",):
                found += [(node.lineno, f"{module}.{alias.name}") for alias in node.names]
    return found


def _sources() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_module_belongs_to_a_layer():
    for path in _sources():
        name = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        assert _layer(name) in (*LAYERS, "neutral"), f"{name} is in no layer of {LAYERS}"


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path: Path):
    name = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    own = _layer(name)
    imports = _imports(path)
    aliases = {m for _, m in imports[1:] if any(m.startswith(f"{p}.") for _, p in imports)}
    if own == "neutral":
        allowed: set[str] = {"neutral"}
    else:
        allowed = {*LAYERS[: LAYERS.index(own) + 1], "neutral"}
    for line, module in imports:
        layer = _layer(module)
        if layer is not None and layer != "neutral":
            parts = module.split(".")[1:]
            found = (PACKAGE.joinpath(*parts).with_suffix(".py").exists()
                     or PACKAGE.joinpath(*parts, "__init__.py").exists()
                     or module in aliases)  # `from lirl_ros.x import name`: name may be a value
            assert found, f"{name}:{line} imports {module}, which does not exist"
        if layer is not None:
            assert layer in allowed, f"{name}:{line} imports {module} ({layer} is above {own})"
        top = module.split(".")[0]
        if own == "core" and top in ROS_MODULES or own == "bags" and top == "rclpy":
            pytest.fail(f"{name}:{line} imports {module}: the {own} layer runs without it")


#: What runs without ROS must not load it on import: offline replay and the bench loops, the
#: `lirl` parser (every subcommand registered), topic names; (module, function to call).
ROS_FREE_IMPORTS = [
    ("lirl_ros.runs.replay_offline", None),
    ("lirl_ros.runs.active", None),
    ("lirl_ros.runs.table2", None),
    ("lirl_ros.cli", "build_parser"),
    ("lirl_ros.nodes.topics", None),
    ("lirl_ros.nodes.replay_options", None),
]
#: Run in a fresh interpreter: imports a module (and calls a function of it), then prints the
#: stack of the first import of rclpy, if any (a finder first in sys.meta_path sees it).
_RCLPY_PROBE = """
import importlib, sys, traceback

class Probe:
    stack = ""

    def find_spec(self, name, path=None, target=None):
        if name == "rclpy" and not Probe.stack:
            Probe.stack = "".join(traceback.format_stack())
        return None

sys.meta_path.insert(0, Probe())
module = importlib.import_module(sys.argv[1])
if len(sys.argv) > 2:
    getattr(module, sys.argv[2])()
print(Probe.stack if Probe.stack or "rclpy" not in sys.modules else "rclpy loaded")
"""


@pytest.mark.parametrize(("module", "call"), ROS_FREE_IMPORTS, ids=[m for m, _ in ROS_FREE_IMPORTS])
def test_importing_leaves_rclpy_out(module: str, call: str | None):
    args = [sys.executable, "-c", _RCLPY_PROBE, module, *([call] if call else [])]
    done = subprocess.run(args, capture_output=True, text=True, cwd=PACKAGE.parent, timeout=120)
    assert done.returncode == 0, done.stderr
    assert not done.stdout.strip(), f"importing {module} loads rclpy:\n{done.stdout}"
