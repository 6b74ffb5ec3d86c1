"""`lirl session` and lirl_ros.runs.session: the embedded pipeline, its outputs, its CLI."""

from __future__ import annotations

import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import LearnerStatus  # noqa: E402
from rclpy.context import Context  # noqa: E402

from lirl_ros import cli  # noqa: E402
from lirl_ros.commands.session import Progress, status_line  # noqa: E402
from lirl_ros.nodes import qos  # noqa: E402
from lirl_ros.nodes.topics import DEMONSTRATIONS_TOPIC, STATUS_TOPIC  # noqa: E402
from lirl_ros.runs.session import Session, SessionConfig, write_outputs  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


def _small(domain_id: int, **changes) -> SessionConfig:
    values = dict(size=8, demos=24, rate=40.0, options="scheme=single", refit_every_n=8,
                  domain_id=domain_id)
    values.update(changes)
    return SessionConfig(**values)


def _assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 5000, path


def test_session_runs_to_its_demo_count_with_an_extra_node_and_writes_outputs(
    ros_domain_id, tmp_path
):
    lines: list[tuple[str, object]] = []
    with Session(_small(ros_domain_id)) as session:
        assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        # The recorder hook: any node made with the session's context spins with it.
        extra = rclpy.create_node("extra", context=session.context)
        seen: list[LearnerStatus] = []
        extra.create_subscription(LearnerStatus, STATUS_TOPIC, seen.append, qos.STATUS)
        session.add_node(extra)
        other = Context()
        rclpy.init(context=other, domain_id=ros_domain_id)
        try:
            with pytest.raises(ValueError, match="session.context"):
                session.add_node(rclpy.create_node("stranger", context=other))
        finally:
            rclpy.try_shutdown(context=other)
        assert DEMONSTRATIONS_TOPIC in session.topics()
        result = session.run(lambda s, status, phase: lines.append((phase, status)))
    assert seen, "the extra node never ran"
    assert result.n_demonstrations == 24 and not result.interrupted
    assert result.by_proficiency == {1.0: 18, -1.0: 6}
    assert result.rejected == 0
    final = result.final
    assert final is not None and final.n_demonstrations == 24
    assert math.isfinite(final.evd) and final.evd < 0.2 * result.zero_reward_evd
    assert len(result.demonstrations) == 24
    assert {p for _, p in result.demonstrations} == {1.0, -1.0}
    phases = [phase for phase, _ in lines]
    assert "streaming" in phases and phases[-1] == "done"
    assert any(p.startswith("stopping (24 demonstrations received)") for p in phases)

    written = write_outputs(result, tmp_path / "out")
    _assert_png(written["reward"])
    _assert_png(written["evd"])
    summary = json.loads(written["summary"].read_text())
    assert summary["demonstrations"] == 24
    assert summary["demonstrations_by_proficiency"] == {"1": 18, "-1": 6}
    assert summary["final_evd"] == pytest.approx(final.evd)
    assert summary["zero_reward_evd"] > summary["final_evd"]
    assert summary["history"][-1]["demonstrations"] == 24
    # everything was torn down: the learner's worker is gone
    assert not session.learner._worker.is_alive()


def test_session_stops_after_its_duration(ros_domain_id):
    started = time.monotonic()
    config = _small(ros_domain_id, demos=None, duration=1.5, rate=10.0, negative_fraction=0.0)
    with Session(config) as session:
        assert [d.get_name() for d in session.demonstrators] == ["expert_demonstrator"]
        result = session.run()
    assert 1.5 <= result.seconds < 20.0 and time.monotonic() - started < 30.0
    assert 5 <= result.n_demonstrations <= 25
    assert set(result.by_proficiency) == {1.0}
    assert result.final is not None and result.final.n_demonstrations == result.n_demonstrations


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--negative-fraction", "2"], "negative-fraction"),
        (["--demos", "0"], "--demos"),
        (["--duration", "-1"], "--duration"),
        (["--option", "scheme"], "KEY=VALUE"),
        (["--rate", "0"], "rate"),
        (["--size", "1"], "--size"),
    ],
)
def test_session_command_rejects_bad_arguments(argv, message, capsys):
    assert cli.main(["session", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lirl: error:") and message in err


def test_session_command_end_to_end(ros_domain_id, tmp_path, capsys):
    out = tmp_path / "session"
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    code = cli.main(["session", "--size", "8", "--demos", "16", "--rate", "40",
                     "--option", "scheme=single", "--domain-id", str(ros_domain_id),
                     "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "session: 16 demonstrations (12 at +1, 4 at -1)" in captured.out
    assert "final EVD" in captured.out
    for name in ("reward.png", "evd.png"):
        _assert_png(out / name)
    assert json.loads((out / "summary.json").read_text())["demonstrations"] == 16
    # not a terminal: plain status lines on stderr
    assert "demos 16 (+1:12 -1:4)" in captured.err and "\r" not in captured.err
    # the session's own handlers are gone again, whatever the caller had installed
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_session_process_ends_cleanly_on_sigint(ros_domain_id, tmp_path):
    exe = Path(sys.prefix) / "bin" / "lirl"
    if not exe.exists():
        pytest.fail("lirl is not installed (scripts/bootstrap.sh)")
    out = tmp_path / "interrupted"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen(
        [str(exe), "session", "--size", "8", "--demos", "100000", "--rate", "20", "--option",
         "scheme=single", "--domain-id", str(ros_domain_id), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        time.sleep(5.0)  # startup, then a few demonstrations and a fit
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, (stdout, stderr)
    assert "[interrupted]" in stdout and "Traceback" not in stderr, stderr
    assert (out / "reward.png").exists() and (out / "summary.json").exists()
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True


def test_status_line_and_plain_progress():
    status = LearnerStatus(demonstrations_total=12, proficiencies=[1.0, -1.0],
                           demonstrations_per_proficiency=[9, 3], refits=2, has_evd=True,
                           evd=0.0123, fit_seconds=0.5, rejected_total=1)
    line = status_line(status, "streaming", 3.0)
    assert "demos 12 (+1:9 -1:3)" in line and "EVD 0.0123" in line
    assert "fit 0.50 s" in line and "rejected 1" in line
    assert "waiting for the learner" in status_line(None, "streaming", 0.0)
    first_negative = LearnerStatus(demonstrations_total=12, proficiencies=[-1.0, 0.5, 1.0],
                                   demonstrations_per_proficiency=[3, 1, 8])
    assert "(+1:8 +0.5:1 -1:3)" in status_line(first_negative, "streaming", 1.0)  # arrival order
    stream = io.StringIO()
    progress = Progress(12, stream=stream, every=100.0)
    progress(None, None, "streaming")
    progress(None, status, "streaming")  # refits changed: a line
    progress(None, status, "streaming")  # nothing new: none
    progress(None, status, "done")  # phase changed: a line
    progress.close()
    assert stream.getvalue().count("\n") == 3


@pytest.mark.parametrize(("argv", "name"), [(["--colors", "17"], "colors"),
                                            (["--length", "20000"], "length")])
def test_session_reports_values_the_node_descriptors_refuse(ros_domain_id, tmp_path, capsys,
                                                            argv, name):
    """Ranges a node's parameter descriptor refuses end in a clear error, not a traceback."""
    code = cli.main(["session", *argv, "--domain-id", str(ros_domain_id),
                     "--out", str(tmp_path / "session")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("lirl: error:") and name in err


def test_a_session_with_a_mislabelled_demonstrator_finds_it_out(ros_domain_id, tmp_path):
    """--estimate-proficiency --mislabelled N: a third demonstrator optimises the inverted
    reward but labels itself +1; the learner's estimate of it comes out negative."""
    config = _small(ros_domain_id, size=10, demos=32, estimate_proficiency=True, mislabelled=12)
    with Session(config) as session:
        result = session.run()
        status = session.learner.status()
    estimates = result.extra["proficiency_estimates"]
    assert set(estimates) == {"expert_demonstrator", "inverted_demonstrator",
                              "mislabelled_demonstrator"}
    wrong = estimates["mislabelled_demonstrator"]
    assert wrong["given"] == 1.0 and wrong["estimated"] < 0.0, estimates
    assert estimates["expert_demonstrator"]["estimated"] > 0.0
    # LearnerStatus carries them, id by id
    by_id = dict(zip(status.demonstrator_ids, status.estimated_proficiencies))
    assert by_id["mislabelled_demonstrator"] == pytest.approx(wrong["estimated"])
    given = dict(zip(status.demonstrator_ids, status.given_proficiencies))
    assert given["mislabelled_demonstrator"] == 1.0
    write_outputs(result, tmp_path)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["proficiency_estimates"]["mislabelled_demonstrator"]["estimated"] < 0.0


def test_a_session_runs_without_foxglove_sdk_and_foxglove_says_what_to_install(
        ros_domain_id, tmp_path):
    """foxglove-sdk is needed only for --foxglove; without it, one line says what to install."""
    script = ("import sys; sys.modules['foxglove'] = None\n"  # import foxglove: ImportError
              "from lirl_ros.cli import main\n"
              "sys.exit(main(sys.argv[1:]))\n")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    args = ["session", "--size", "8", "--duration", "1.5", "--rate", "20", "--option",
            "scheme=single", "--domain-id", str(ros_domain_id), "--no-record"]
    plain = subprocess.run([sys.executable, "-c", script, *args, "--out",
                            str(tmp_path / "plain")], capture_output=True, text=True, env=env,
                           timeout=120)
    assert plain.returncode == 0, plain.stderr
    assert "Traceback" not in plain.stderr and (tmp_path / "plain" / "summary.json").exists()
    viewed = subprocess.run([sys.executable, "-c", script, *args, "--out",
                             str(tmp_path / "viewed"), "--foxglove", "0"],
                            capture_output=True, text=True, env=env, timeout=120)
    assert viewed.returncode == 2, viewed.stderr
    assert "Traceback" not in viewed.stderr
    errors = [line for line in viewed.stderr.splitlines() if line.startswith("lirl: error:")]
    assert len(errors) == 1 and "pip install foxglove-sdk" in errors[0], viewed.stderr
