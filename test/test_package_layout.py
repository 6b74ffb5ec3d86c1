"""The installed layout is what `ros2 run` and the ament index expect.

`ros2 run PKG EXE` finds PKG's prefix through the ament index on AMENT_PREFIX_PATH
(share/ament_index/resource_index/packages/PKG) and runs <prefix>/lib/PKG/EXE; these tests
look things up exactly that way. Two layouts pass:

* the venv (scripts/bootstrap.sh): the prefix is sys.prefix, the lib/ executables are
  setup.py's generated wrappers, the console scripts are in bin/;
* a colcon install (``colcon build`` with or without --symlink-install, then ``colcon test``
  or a sourced install/setup.sh): AMENT_PREFIX_PATH leads to install/lirl_ros, marked by
  colcon (share/colcon-core/packages/lirl_ros), whose lib/ holds setuptools' entry-point
  scripts.

The layout is detected from AMENT_PREFIX_PATH, not assumed. The tests check files, not
imports, so they pass before every entry point's module exists.
"""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest

ament_index_python = pytest.importorskip(
    "ament_index_python", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)"
)

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "lirl_ros"


def declared_executables() -> dict[str, str]:
    """setup.py's EXECUTABLES (name -> "module:function"), read without running setup()."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else []
        if any(isinstance(t, ast.Name) and t.id == "EXECUTABLES" for t in targets):
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py defines no EXECUTABLES dict")


EXECUTABLES = declared_executables()

VENV, COLCON = "venv", "colcon"


def colcon_prefix() -> Path | None:
    """lirl_ros's prefix when AMENT_PREFIX_PATH leads to a colcon install of it, else None."""
    if not os.environ.get("AMENT_PREFIX_PATH"):
        return None
    try:
        prefix = Path(ament_index_python.get_package_prefix(PACKAGE))
    except ament_index_python.PackageNotFoundError:
        return None
    if (prefix / "share" / "colcon-core" / "packages" / PACKAGE).is_file():
        return prefix
    return None


@pytest.fixture
def layout(monkeypatch: pytest.MonkeyPatch) -> tuple[str, Path]:
    """(layout, lirl_ros's prefix): a colcon install on AMENT_PREFIX_PATH, else the venv.

    In the venv AMENT_PREFIX_PATH is set to the venv prefix, as a sourced ROS workspace would
    set it.
    """
    prefix = colcon_prefix()
    if prefix is not None:
        return COLCON, prefix
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    return VENV, Path(sys.prefix)


def is_under(path: Path, prefix: Path) -> bool:
    """path lies in prefix, as spelt or with symlinks resolved."""
    path, prefix = Path(os.path.abspath(path)), Path(os.path.abspath(prefix))
    return path.is_relative_to(prefix) or path.resolve().is_relative_to(prefix.resolve())


def test_entry_points_are_the_expected_set():
    assert EXECUTABLES == {
        "lirl": "lirl_ros.cli:main",
        "objectworld_sim": "lirl_ros.nodes.objectworld_sim:main",
        "demonstrator": "lirl_ros.nodes.demonstrator:main",
        "expert_demonstrator": "lirl_ros.nodes.demonstrator:main_expert",
        "inverted_demonstrator": "lirl_ros.nodes.demonstrator:main_inverted",
        "learner": "lirl_ros.nodes.learner:main",
        "map_sim": "lirl_ros.nodes.map_sim:main",
        "driver": "lirl_ros.nodes.driver:main",
        "good_driver": "lirl_ros.nodes.driver:main_good",
        "bad_driver": "lirl_ros.nodes.driver:main_bad",
        "recorder": "lirl_ros.nodes.recorder:main",
        "replay": "lirl_ros.nodes.replay:main",
        "foxglove_bridge": "lirl_ros.nodes.foxglove_bridge:main",
    }


def test_package_prefix_is_the_install(layout):
    kind, expected = layout
    prefix = Path(ament_index_python.get_package_prefix(PACKAGE))
    assert prefix.resolve() == expected.resolve()
    if kind == VENV:
        assert prefix.resolve() == Path(sys.prefix).resolve()
    else:
        assert (prefix / "share" / "colcon-core" / "packages" / PACKAGE).is_file()


@pytest.mark.parametrize("exe", sorted(EXECUTABLES))
def test_ros2_run_executable(layout, exe):
    """<prefix>/lib/lirl_ros/<exe> exists, is executable, and runs the declared entry point.

    In the venv it is setup.py's wrapper importing the function; in a colcon install the
    script setuptools writes, which loads the console-script entry point of that name.
    """
    kind, _ = layout
    prefix = Path(ament_index_python.get_package_prefix(PACKAGE))
    path = prefix / "lib" / PACKAGE / exe
    fix = "run scripts/bootstrap.sh" if kind == VENV else "rebuild with colcon"
    assert path.is_file(), f"{path} missing: {fix}"
    assert os.access(path, os.X_OK), f"{path} is not executable"
    text = path.read_text()
    module, _, func = EXECUTABLES[exe].partition(":")
    if kind == VENV:
        assert f"from {module} import {func}" in text, f"{path} is stale: {fix}"
    else:
        assert re.search(rf"load_entry_point\(.*'console_scripts', '{exe}'\)", text), (
            f"{path} does not load the console script {exe}: {fix}"
        )
    first = text.splitlines()[0]
    assert first.startswith("#!")
    interpreter = first[2:].strip()
    if interpreter != "/bin/sh":  # the /bin/sh trampoline names the interpreter on line 2
        assert os.access(interpreter, os.X_OK), f"{path}: no interpreter {interpreter}"
        assert Path(interpreter).resolve() == Path(sys.executable).resolve()


def test_console_scripts_match(layout):
    kind, prefix = layout
    dist = importlib.metadata.distribution(PACKAGE)
    scripts = {ep.name: ep.value for ep in dist.entry_points if ep.group == "console_scripts"}
    assert scripts == EXECUTABLES
    # colcon's setup.cfg sends the console scripts themselves to lib/lirl_ros/
    bindir = Path(sys.executable).parent if kind == VENV else prefix / "lib" / PACKAGE
    for name in EXECUTABLES:
        assert os.access(bindir / name, os.X_OK), f"console script {name} missing in {bindir}"


def test_share_package_xml(layout):
    share = Path(ament_index_python.get_package_share_directory(PACKAGE))
    installed = share / "package.xml"
    assert installed.is_file()
    assert installed.read_text() == (ROOT / "package.xml").read_text(), (
        "installed package.xml is stale: run scripts/bootstrap.sh"
    )


def test_versions_agree():
    root = ElementTree.parse(ROOT / "package.xml").getroot()
    version = root.findtext("version").strip()
    assert importlib.metadata.version(PACKAGE) == version
    init = (ROOT / PACKAGE / "__init__.py").read_text()
    found = re.search(r"^__version__\s*=\s*[\"']([^\"']+)[\"']", init, re.MULTILINE)
    assert found and found.group(1) == version, "lirl_ros.__version__ differs from package.xml"


def test_package_xml_dependencies():
    root = ElementTree.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == PACKAGE
    assert root.findtext("export/build_type") == "ament_python"
    run = {e.text for tag in ("depend", "exec_depend") for e in root.iter(tag)}
    for dep in (
        "rclpy",
        "std_msgs",
        "geometry_msgs",
        "nav_msgs",
        "builtin_interfaces",
        "lirl_interfaces",
        "python3-numpy",
        "python3-scipy",
        "python3-matplotlib",
    ):
        assert dep in run, f"package.xml lacks exec_depend {dep}"
    assert "python3-pytest" in {e.text for e in root.iter("test_depend")}


def test_interfaces_in_ament_index(layout):
    """lirl_interfaces is in the ament index, and Python imports it from that prefix.

    In the venv that is the venv; in a colcon install its own install/lirl_interfaces (or
    an underlay's prefix).
    """
    kind, _ = layout
    packages = ament_index_python.get_packages_with_prefixes()
    assert "lirl_interfaces" in packages
    interfaces_prefix = Path(packages["lirl_interfaces"])
    if kind == VENV:
        assert interfaces_prefix.resolve() == Path(sys.prefix).resolve()
    spec = importlib.util.find_spec("lirl_interfaces")
    assert spec is not None and spec.origin, "lirl_interfaces does not import"
    assert is_under(Path(spec.origin).parent, interfaces_prefix), (
        f"lirl_interfaces imports from {spec.origin}, not from {interfaces_prefix}"
    )
    content, _ = ament_index_python.get_resource("rosidl_interfaces", "lirl_interfaces")
    interfaces = set(content.split())
    for name in ("ObjectPlacement", "ObjectWorld", "Demonstration", "RewardGrid", "LearnerStatus"):
        assert f"msg/{name}.msg" in interfaces
    share = Path(ament_index_python.get_package_share_directory("lirl_interfaces"))
    assert (share / "package.xml").is_file()


def test_interface_definitions_installed_match_sources(layout):
    share = Path(ament_index_python.get_package_share_directory("lirl_interfaces"))
    for source in sorted((ROOT / "msg_defs" / "msg").glob("*.msg")):
        installed = share / "msg" / source.name
        assert installed.is_file(), f"{installed} missing"
        assert installed.read_text() == source.read_text(), (
            f"{source.name} changed since lirl_interfaces was built: run scripts/bootstrap.sh"
        )


def _fake_package(root: Path) -> None:
    """A stand-in lirl_ros whose entry points report who ran them and exit with 3."""
    for target in EXECUTABLES.values():
        module, _, func = target.partition(":")
        parts = module.split(".")
        for depth in range(1, len(parts)):
            init = root.joinpath(*parts[:depth], "__init__.py")
            init.parent.mkdir(parents=True, exist_ok=True)
            init.touch()
        path = root.joinpath(*parts[:-1], parts[-1] + ".py")
        body = path.read_text() if path.exists() else "import os\nimport sys\n"
        body += (
            f"\ndef {func}():\n"
            f"    print('{target}', sys.executable,"
            " os.environ.get('_ROS_WHEELS_BOOTSTRAP_COMPLETE'))\n"
            "    return 3\n"
        )
        path.write_text(body)


def test_wrappers_run_their_entry_points(layout, tmp_path):
    """Each lib/ executable starts this Python and calls its function (exit code kept).

    A stand-in lirl_ros on PYTHONPATH (ahead of the installed one, whose metadata a colcon
    install's scripts read their entry points from) keeps this independent of the real
    modules' state.
    """
    kind, _ = layout
    _fake_package(tmp_path)
    path = os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")]))
    env = dict(os.environ, PYTHONPATH=path)
    lib = Path(ament_index_python.get_package_prefix(PACKAGE)) / "lib" / PACKAGE
    for exe, target in sorted(EXECUTABLES.items()):
        result = subprocess.run(
            [str(lib / exe)], capture_output=True, text=True, timeout=60, cwd="/", env=env
        )
        assert result.returncode == 3, (exe, result.stdout, result.stderr)
        name, interpreter, bootstrapped = result.stdout.split()
        assert name == target
        assert Path(interpreter).parent.resolve() == Path(sys.executable).parent.resolve()
        # ros-wheels-bootstrapper is pinned in requirements.lock: in the venv the re-exec must
        # happen (a ROS install's Python has no bootstrapper and needs none).
        if kind == VENV or importlib.util.find_spec("ros_wheels_bootstrapper") is not None:
            assert importlib.util.find_spec("ros_wheels_bootstrapper") is not None
            assert bootstrapped == "1", "the ROS wheels' library path re-exec did not happen"
