"""lirl_ros and lirl_interfaces build with colcon in a workspace, and the nodes run from it.

A copy of the repository's files (git's view: tracked and untracked, not ignored) goes to
<tmp>/ws/src/lirl_ros, the layout of a ROS workspace, and the venv's colcon (colcon-core,
colcon-ros from requirements.lock) builds it as README shows (docs/colcon.md says why each step is as it is):

* ``colcon build --symlink-install --base-paths src/lirl_ros src/lirl_ros/msg_defs``: both
  packages, lirl_ros through ``setup.py develop`` (which setuptools >= 80 no longer has);
  objectworld_sim from install/lirl_ros/lib/lirl_ros/ publishes a world and exits 0 on
  SIGINT; ``colcon test`` of the layout and interface tests passes on that install;
* a second workspace with the first as underlay builds lirl_ros alone with plain
  ``colcon build`` (copying install) and runs the node from there.

The environment is the venv's, as a user's with the venv activated: its bin/ first on PATH
(CMake's ``python3``) and AMENT_PREFIX_PATH / CMAKE_PREFIX_PATH at the ROS wheels' prefix.
The build of lirl_interfaces takes 1-3 minutes on a 2-core machine; it happens once.
"""

from __future__ import annotations

import ast
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")
ament_package = pytest.importorskip("ament_package", reason="needs ros-ament-package")

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
BASE_PATHS = ["src/lirl_ros", "src/lirl_ros/msg_defs"]
BUILD_TIMEOUT = 900


def find_colcon() -> str | None:
    """The colcon next to this Python (the venv's), else the one on PATH."""
    beside = Path(sys.executable).parent / "colcon"
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("colcon")


def wheels_prefix() -> Path:
    """The prefix the ros-* wheels installed into (as msg_defs/CMakeLists.txt finds it)."""
    return Path(ament_package.__file__).resolve().parents[4]


def build_env() -> dict[str, str]:
    """This venv's environment, as after `source .venv/bin/activate`, no workspace sourced."""
    env = dict(os.environ)
    for name in ("COLCON_PREFIX_PATH", "PYTHONPATH", "COLCON", "PYTEST_ADDOPTS"):
        env.pop(name, None)
    prefix = str(wheels_prefix())
    env["AMENT_PREFIX_PATH"] = prefix
    env["CMAKE_PREFIX_PATH"] = prefix
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def copy_repository(dest: Path) -> None:
    """The repository's files as git sees them (tracked and untracked, not ignored) under dest."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout
    for name in filter(None, listed.decode().split("\0")):
        source = ROOT / name
        if not source.is_file():  # deleted in the work tree, not yet committed
            continue
        target = dest / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, target)


def colcon(ws: Path, *args: str, env: dict[str, str] | None = None) -> str:
    """Run colcon in ws; fail with the end of its output when it fails."""
    result = subprocess.run(
        [COLCON, "--log-base", str(ws / "log"), *args, "--event-handlers", "console_direct+"],
        cwd=ws,
        env=env or build_env(),
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, f"colcon {' '.join(args)} failed:\n{output[-6000:]}"
    return output


def sourced(ws: Path, env: dict[str, str]) -> dict[str, str]:
    """env after `. install/setup.sh` of ws (what `ros2 run` would run under)."""
    out = subprocess.run(
        ["sh", "-c", '. "$1/install/setup.sh" && env -0', "sh", str(ws)],
        env=env,
        capture_output=True,
        check=True,
        timeout=60,
    ).stdout
    return dict(line.split("=", 1) for line in out.decode().split("\0") if "=" in line)


COLCON = find_colcon()
if COLCON is None:  # pragma: no cover - bootstrap.sh installs colcon from requirements.lock
    pytest.skip(
        "colcon is not installed (scripts/bootstrap.sh installs it)", allow_module_level=True
    )


@pytest.fixture(scope="module")
def symlink_ws(tmp_path_factory) -> Path:
    """A workspace with both packages built by `colcon build --symlink-install`."""
    ws = tmp_path_factory.mktemp("colcon") / "ws"
    copy_repository(ws / "src" / "lirl_ros")
    colcon(ws, "build", "--symlink-install", "--base-paths", *BASE_PATHS)
    return ws


def run_objectworld_sim(ws: Path, env: dict[str, str], domain_id: int) -> None:
    """install/lirl_ros/lib/lirl_ros/objectworld_sim publishes a world; SIGINT exits 0."""
    from lirl_interfaces.msg import ObjectWorld
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    exe = ws / "install" / "lirl_ros" / "lib" / "lirl_ros" / "objectworld_sim"
    assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} missing"
    run_env = dict(sourced(ws, env), ROS_DOMAIN_ID=str(domain_id))
    ns = f"/colcon_test_{os.getpid()}"
    proc = subprocess.Popen(
        [str(exe), "--ros-args", "-r", f"__ns:={ns}", "-p", "size:=8", "-p", "seed:=3"],
        env=run_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    received = []
    try:
        node = rclpy.create_node("colcon_test_listener", context=context)
        node.create_subscription(ObjectWorld, f"{ns}/objectworld/world", received.append, latched)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 60
        while not received and proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            output, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
    assert received, f"no world from {exe}:\n{output[-3000:]}"
    assert (received[0].width, received[0].height, received[0].seed) == (8, 8, 3)
    assert proc.returncode == 0, f"{exe} exited {proc.returncode} on SIGINT:\n{output[-3000:]}"


def test_symlink_install_runs_a_node(symlink_ws, ros_domain_id):
    install = symlink_ws / "install"
    assert (install / "lirl_interfaces" / "share" / "lirl_interfaces" / "package.xml").exists()
    # --symlink-install really went through `setup.py develop`: the code is the source's.
    links = list((symlink_ws / "build" / "lirl_ros").glob("lirl_ros"))
    assert links and links[0].is_symlink(), "lirl_ros was not built with setup.py develop"
    run_objectworld_sim(symlink_ws, build_env(), ros_domain_id)


def test_colcon_test_on_the_install(symlink_ws):
    """`colcon test` runs the layout and interface tests against the colcon install."""
    output = colcon(
        symlink_ws,
        "test",
        "--base-paths",
        *BASE_PATHS,
        "--return-code-on-test-failure",
        "--pytest-args",
        "test/test_package_layout.py",
        "test/test_interfaces.py",
        "-p",
        "no:cacheprovider",
    )
    assert " passed" in output and " failed" not in output, output[-4000:]
    # ... and they took it for a colcon install, not the venv.
    detected = subprocess.run(
        [sys.executable, "-c", "import test_package_layout as t; print(t.colcon_prefix())"],
        cwd=symlink_ws / "src" / "lirl_ros" / "test",
        env=sourced(symlink_ws, build_env()),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert detected.returncode == 0, detected.stderr
    assert Path(detected.stdout.strip()) == symlink_ws / "install" / "lirl_ros"


def test_plain_build_over_an_underlay(symlink_ws, tmp_path, ros_domain_id):
    """lirl_ros alone, plain `colcon build`, lirl_interfaces from the sourced underlay."""
    ws = tmp_path / "overlay"
    copy_repository(ws / "src" / "lirl_ros")
    env = sourced(symlink_ws, build_env())
    colcon(ws, "build", "--base-paths", "src/lirl_ros", env=env)
    install = ws / "install" / "lirl_ros"
    assert not (ws / "install" / "lirl_interfaces").exists()
    assert not (install / "lib" / "lirl_ros" / "objectworld_sim").is_symlink()
    run_objectworld_sim(ws, env, ros_domain_id)


def discovered(*args: str) -> list[str]:
    """Names of the packages colcon (its discovery and identification, as `colcon build`
    uses them) finds with the given --base-paths / --paths arguments."""
    import argparse

    from colcon_core.package_discovery import add_package_discovery_arguments, discover_packages
    from colcon_core.package_identification import get_package_identification_extensions

    parser = argparse.ArgumentParser()
    add_package_discovery_arguments(parser)
    found = discover_packages(parser.parse_args(args), get_package_identification_extensions())
    return sorted(desc.name for desc in found)


def test_colcon_never_finds_the_vendored_tf2_msgs(tmp_path):
    """msg_defs/vendor/tf2_msgs (the venv's tf2_msgs, scripts/bootstrap.sh) has COLCON_IGNORE:
    colcon and rosdep skip it even when pointed at it, so a workspace never builds a tf2_msgs
    over a ROS install's own."""
    vendored = ROOT / "msg_defs" / "vendor" / "tf2_msgs"
    assert (vendored / "COLCON_IGNORE").is_file()
    paths = [ROOT, ROOT / "msg_defs", vendored.parent, vendored]
    assert discovered("--base-paths", *map(str, paths)) == ["lirl_interfaces", "lirl_ros"]
    assert discovered("--paths", str(vendored)) == []
    from catkin_pkg.packages import find_packages  # what rosdep's --from-paths crawls with

    assert find_packages(str(vendored.parent)) == {}
    # The marker is what keeps it out: a copy without it is a package like any other.
    copy = tmp_path / "tf2_msgs"
    shutil.copytree(vendored, copy, ignore=shutil.ignore_patterns("COLCON_IGNORE"))
    assert discovered("--base-paths", str(tmp_path)) == ["tf2_msgs"]
    assert [pkg.name for pkg in find_packages(str(tmp_path)).values()] == ["tf2_msgs"]


def _setup_py_function(name: str):
    """A function of setup.py, compiled alone (setup.py itself runs setup() on import)."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    keep = [
        node
        for node in tree.body
        if isinstance(node, ast.Import | ast.ImportFrom)
        or (isinstance(node, ast.FunctionDef) and node.name == name)
        or (
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "INTERFACES" for t in node.targets)
        )
    ]
    namespace: dict = {}
    exec(compile(ast.Module(body=keep, type_ignores=[]), "setup.py", "exec"), namespace)
    return namespace[name]


def test_setup_py_finds_the_interfaces_in_a_prefix(tmp_path):
    interfaces_prefix = _setup_py_function("interfaces_prefix")
    empty, found = tmp_path / "empty", tmp_path / "found"
    marker = found / "share" / "ament_index" / "resource_index" / "packages" / "lirl_interfaces"
    marker.parent.mkdir(parents=True)
    marker.touch()
    empty.mkdir()
    assert interfaces_prefix([str(empty), "", str(found)]) == str(found)
    assert interfaces_prefix([str(empty)]) is None


def test_colcon_build_without_the_interfaces_fails_loudly(tmp_path):
    """What colcon runs for lirl_ros alone, with lirl_interfaces nowhere: exit 1, the fix."""
    message = _setup_py_function("missing_interfaces_message")(Path("/ws/src/lirl_ros"))
    assert "colcon build --base-paths src/lirl_ros src/lirl_ros/msg_defs" in message
    assert "rosdep install --from-paths src/lirl_ros src/lirl_ros/msg_defs --ignore-src" in message
    # setup.py as colcon's ament_python task runs it (COLCON=1, an install command), in a
    # Python whose prefix has no lirl_interfaces (sys.prefix pointed elsewhere), with none on
    # AMENT_PREFIX_PATH. --name first: even a check gone wrong installs nothing.
    env = dict(build_env(), COLCON="1", AMENT_PREFIX_PATH=str(tmp_path))
    check = (
        "import runpy, sys; sys.prefix = sys.argv[1];"
        " sys.argv = ['setup.py', '--name', 'install'];"
        " runpy.run_path('setup.py', run_name='__main__')"
    )

    def setup_py(**extra: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-c", check, str(tmp_path)],
            cwd=ROOT,
            env=dict(env, **extra),
            capture_output=True,
            text=True,
            timeout=120,
        )

    failed = setup_py()
    assert failed.returncode == 1, (failed.stdout, failed.stderr)
    assert "colcon build --base-paths src/lirl_ros src/lirl_ros/msg_defs" in failed.stderr
    skipped = setup_py(LIRL_ROS_SKIP_INTERFACES_CHECK="1")
    assert skipped.returncode == 0, (skipped.stdout, skipped.stderr)
    assert skipped.stdout.split() == ["lirl_ros"]
    found = setup_py(AMENT_PREFIX_PATH=str(wheels_prefix()))  # the venv's lirl_interfaces
    assert found.returncode == 0, (found.stdout, found.stderr)
