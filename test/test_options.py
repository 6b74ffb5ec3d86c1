"""Issue 13, item 12: option values are checked (type, range, choices) where options are
parsed, for every algorithm, so `lirl fit`, the learner, replay, session and bench refuse a bad
value up front; replay --offline and session exit non-zero when every refit failed."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lirl_ros import cli
from lirl_ros.core.algorithms.options import option_specs
from lirl_ros.core.algorithms.registry import (
    ALGORITHMS,
    get_algorithm,
    parse_options,
    validate_algorithm,
)
from lirl_ros.core.algorithms.results import INPUT_NAMES
from lirl_ros.core.online import refit as online

sys.path.insert(0, str(Path(__file__).parent))
from test_bags import write_session  # noqa: E402

ENV = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_every_option_of_every_algorithm_declares_its_values(name):
    function = get_algorithm(name)
    options = {
        p.name: p.default for p in inspect.signature(function).parameters.values()
        if p.kind is p.KEYWORD_ONLY and p.name not in INPUT_NAMES
    }
    specs = option_specs(function)
    assert sorted(specs) == sorted(options)
    assert validate_algorithm(name, options) == options  # the defaults are in range


BAD = [
    ("lirl", "scheme=bogus", "scheme must be one of toolkit, single"),
    ("lirl", "restarts=-1", "restarts must be 0 <= whole number <= 100"),
    ("lirl", "restarts=1000000", "restarts must be 0 <= whole number <= 100"),
    ("lirl", "n_inducing=0", "n_inducing must be 1 <="),
    ("gpirl", "n_inducing=abc", "n_inducing must be 1 <="),
    ("lirl", "solver_tol=-1", "solver_tol must be 0 < number <= 1"),
    ("lirl", "max_iterations=0", "max_iterations must be 1 <="),
    ("lirl", "restarts=2.5", "restarts must be"),
    ("lirl", "restarts=true", "restarts must be"),
    ("maxent", "tol=NaN", "tol must be"),
    ("maxent", "max_iterations=0", "max_iterations must be"),
    ("al", "select=first", "select must be one of max_weight, last, closest"),
    ("sal", "negative_margin=-1", "negative_margin must be"),
    ("mmp", "loss=bogus", "loss must be one of action, state"),
    ("smmp", "horizon=forever", "horizon must be one of matched, toolkit"),
    ("birl", "n_samples=0", "n_samples must be"),
    ("birl", "prior=uniform", "prior must be one of gaussian, laplace"),
    ("bnpfirl", "alpha=0", "alpha must be 0 < number"),
    ("bnpfirl", "burn_in=12", "burn_in < n_sweeps"),
    ("bnpfirl", "estimate=median", "estimate must be one of map, mean"),
]


@pytest.mark.parametrize(("name", "pair", "message"), BAD)
def test_bad_values_are_refused_where_options_are_parsed(name, pair, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        parse_options(pair, name)


def test_good_values_pass_and_are_given_as_the_fit_takes_them():
    assert parse_options("scheme=single restarts=0 max_inducing=null", "lirl") == {
        "scheme": "single", "restarts": 0, "max_inducing": None}
    assert parse_options("l2=2", "maxent") == {"l2": 2.0}
    assert isinstance(parse_options("l2=2", "maxent")["l2"], float)


@pytest.mark.parametrize("argv", [
    ["fit", "--world", "w.npz", "--demos", "d.npz", "--out", "r.npy", "--option", "scheme=bogus"],
    ["replay", "bag", "--offline", "--option", "restarts=-1"],
    ["session", "--option", "n_inducing=0"],
    ["bench", "table2", "--option", "lirl.solver_tol=-1"],
])
def test_every_command_refuses_a_bad_value_up_front(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("lirl: error: --option: ") and err.count("\n") == 1, err


def test_the_learner_node_refuses_a_bad_value_at_start_up():
    code = "import sys; from lirl_ros.nodes.learner import main; sys.exit(main())"
    result = subprocess.run([sys.executable, "-c", code, "--ros-args", "-p",
                             "options:=n_inducing=abc"],
                            capture_output=True, text=True, timeout=60, env=ENV)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "n_inducing must be" in result.stderr


def _failing_fit(*args: object, **kwargs: object) -> None:
    raise ValueError("no fit today")


def test_offline_replay_exits_1_when_every_refit_failed(tmp_path, capsys, monkeypatch):
    bag = tmp_path / "bag"
    write_session(bag, n_demos=8, flush_interval=None, fsync=False)
    monkeypatch.setattr(online, "fit", _failing_fit)
    code = cli.main(["replay", str(bag), "--offline", "--refit-every", "4", "--no-plot",
                     "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1 and "every refit failed" in err and "no fit today" in err, err


def test_session_exits_1_when_every_refit_failed(ros_domain_id, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(online, "fit", _failing_fit)
    code = cli.main(["session", "--size", "8", "--demos", "8", "--rate", "40", "--no-record",
                     "--domain-id", str(ros_domain_id), "--out", str(tmp_path / "session")])
    err = capsys.readouterr().err
    assert code == 1 and "every refit failed" in err and "no fit today" in err, err
