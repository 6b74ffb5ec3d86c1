"""package.xml declares what lirl_ros imports: every third-party module the package imports
(read with ast, so optional and lazy imports count too) maps to a declared dependency."""

from __future__ import annotations

import ast
import sys
from pathlib import Path
from xml.etree import ElementTree

ROOT = Path(__file__).resolve().parents[1]
#: What has no rosdep key (neither a system package nor a "-pip" key): installed with pip only
#: (requirements.lock, scripts/bootstrap.sh), never declared in package.xml.
PIP_ONLY = "pip-only"
#: Import name -> the package.xml key that provides it (rosdep key or ROS package), or PIP_ONLY.
PROVIDERS = {
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "rosgraph_msgs": "rosgraph_msgs",
    "builtin_interfaces": "builtin_interfaces", "std_msgs": "std_msgs",
    "geometry_msgs": "geometry_msgs", "nav_msgs": "nav_msgs", "std_srvs": "std_srvs",
    "visualization_msgs": "visualization_msgs", "tf2_msgs": "tf2_msgs",
    "lirl_interfaces": "lirl_interfaces", "ament_index_python": "ament_index_python",
    "numpy": "python3-numpy", "scipy": "python3-scipy", "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm", "yaml": "python3-yaml", "PIL": "python3-pil",
    "ruamel": "python3-ruamel.yaml", "rosbags": "python3-rosbags-pip",
    # rosbags' own dependencies: installed with it, imported only to read compressed chunks
    "lz4": "python3-rosbags-pip", "backports": "python3-rosbags-pip",
    "compression": "python3-rosbags-pip",
    # the Foxglove bridge (foxglove-sdk) and cluster sweeps (Dask distributed)
    "foxglove": PIP_ONLY, "dask": PIP_ONLY, "distributed": PIP_ONLY,
}


def _imported_modules() -> set[str]:
    names: set[str] = set()
    for path in (ROOT / "lirl_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"lirl_ros", "__future__"}


def _declared() -> set[str]:
    root = ElementTree.parse(ROOT / "package.xml").getroot()
    tags = ("depend", "exec_depend", "build_depend", "test_depend")
    return {element.text.strip() for tag in tags for element in root.iter(tag)}


def test_every_third_party_import_is_declared_in_package_xml():
    imported = _imported_modules()
    unknown = sorted(imported - set(PROVIDERS))
    assert not unknown, f"imports with no known provider (add them to PROVIDERS): {unknown}"
    missing = sorted({PROVIDERS[name] for name in imported} - _declared() - {PIP_ONLY})
    assert not missing, f"package.xml does not declare {missing}"


def test_nothing_declared_is_unused():
    used = {PROVIDERS[name] for name in _imported_modules()}
    tools = {"python3-pytest", "ament_index_python"}  # what the tests need besides the package
    unused = sorted(_declared() - used - tools)
    assert not unused, f"package.xml declares what nothing imports: {unused}"
    assert PIP_ONLY not in _declared(), f"{PIP_ONLY!r} is a marker, not a package.xml key"
