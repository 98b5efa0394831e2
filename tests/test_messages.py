"""What a user sees (#16): quiet pipes, one install hint, helpful messages, short help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ramf.cli import main
from ramf.smoothing import INSTALL_HINT


def test_a_closed_pipe_ends_quietly():
    # `ramf run --json | head -1`: the reader leaves after one line.
    cmd = f"{sys.executable} -m ramf run paper-sim1 --filters dr --no-plot --json"
    for _ in range(3):
        p = subprocess.run(
            f"{cmd} --out {{out}} | head -c 10".replace("{out}", "/tmp/ramf-pipe-test"),
            shell=True,
            capture_output=True,
            text=True,
        )
        assert p.stderr == "" and len(p.stdout) == 10, p.stderr


def test_examples_once_and_every_estimator_in_help(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    top = capsys.readouterr().out
    assert "examples:" in top
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    run_help = capsys.readouterr().out
    assert "examples:" not in run_help
    for name in ("dr", "ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper", "gtsam"):
        assert name in run_help


def test_unknown_sweep_lists_the_builtins(capsys):
    assert main(["sweep", "nosuch"]) == 2
    assert "built-ins: paper, noise-ladder" in capsys.readouterr().err


def test_one_install_hint_everywhere(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "pip install 'gtsam>=4.2'" in capsys.readouterr().out
    assert "pip install 'gtsam>=4.2'" in INSTALL_HINT


def test_an_error_in_a_run_names_its_step_and_keeps_its_class():
    # EKF-SLAM capped at 10 landmarks stops where the scans first show an 11th.
    import numpy as np

    import ramf

    s = ramf.paper_scenario(1, 1)
    steps, landmarks = np.asarray(s.observations)[:, [0, 3]].T.astype(int)
    first = {}  # each landmark's first step
    for step, landmark in zip(steps, landmarks, strict=True):
        first.setdefault(landmark, step)
    eleventh = sorted(first.values())[10]
    with pytest.raises(ramf.InputError, match=rf"^step {eleventh}: EKF/UKF-SLAM: the map reached"):
        ramf.run(s, "ekf", joint_max_landmarks=10)
