"""No panic, abort or silent loss on any input (#14): sizes bounded before allocation,
one failed filter never costs the others, --out checked before work and written whole,
NEES only where the covariance has full rank, every bad argument named."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

import ramf
from ramf import experiment
from ramf.cli import main
from ramf.metrics import pose_nees

from conftest import FakeResult, FakeScenario
from test_scenarios import VALID, write


@pytest.mark.parametrize(
    ("edit", "key", "message"),
    [
        (("laps = 1", "laps = 1e308"), "[path] laps", "at most 10000000"),
        (("laps = 1", "laps = 1e7"), "[path] laps", "at most 10000000"),
        (('name = "ring"', "steps = 9223372036854775807"), "steps", "at most 10000000"),
        (("spacing = 20", "spacing = 1e-9"), "[landmarks] grid", "at most 1,000,000"),
    ],
)
def test_sizes_are_refused_before_allocation(tmp_path, edit, key, message):
    path = write(tmp_path, VALID.replace(*edit))
    with pytest.raises(ramf.ScenarioError, match=message) as info:
        ramf.load_scenario(path)
    assert key in str(info.value)


def test_paths_are_checked_when_built():
    with pytest.raises(ramf.InputError, match="at most 10000000"):
        ramf.Path.circle([0, 0], 30, 1, laps=1e300)
    far = np.array([[0.0, 0.0], [1e7, 0.0]])
    with pytest.raises(ramf.InputError, match="at most 10000000"):
        ramf.Path.waypoints(far, 1e-3, 0.1)
    with pytest.raises(ramf.InputError, match="diameter"):
        ramf.Path.circle([0, 0], 1, 5)


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2", "ramf"])
def test_particle_counts_are_bounded(paper2, name, capsys):
    with pytest.raises(ramf.InputError, match="particles: 1000000000; at most 1000000"):
        ramf.run(paper2, name, particles=10**9)
    with pytest.raises(ramf.InputError, match="at most 1000000"):
        ramf.Filter(name, paper2.motion, paper2.sensor, paper2.initial_pose, particles=10**9)
    assert main(["run", "--filters", name, "--particles", "1000000000", "--no-plot"]) == 2
    assert "--particles: 1000000000; at most" in capsys.readouterr().err


def test_a_failing_filter_is_recorded_and_the_others_written(tmp_path, monkeypatch, capsys):
    real = experiment._run_one

    def failing(scenario, name, *args):
        if name == "ukf":
            raise ramf.NumericalError(
                "innovation covariance S: covariance is not positive definite"
            )
        return real(scenario, name, *args)

    monkeypatch.setattr(experiment, "_run_one", failing)
    out = tmp_path / "run"
    code = main(["run", "paper-sim1", "--filters", "dr,ukf,ekf", "--out", str(out)])
    assert code == 1
    assert "ukf failed: innovation covariance S" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["filters"]["ukf"]["error"].startswith("innovation covariance S")
    assert summary["filters"]["ukf"]["ate_rmse_m"] is None
    assert summary["filters"]["ekf"]["error"] is None
    assert summary["filters"]["ekf"]["ate_rmse_m"] > 0
    names = {p.name for p in out.iterdir()}
    assert {"dr.tum", "ekf.tum", "figure.png"} <= names and "ukf.tum" not in names


def test_out_is_checked_before_any_work(tmp_path, monkeypatch, capsys):
    def never(*args):
        raise AssertionError("a filter ran")

    monkeypatch.setattr(experiment, "_run_one", never)
    a_file = tmp_path / "file"
    a_file.write_text("x")
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    for out, message in [
        (a_file, "is not a folder"),
        (a_file / "below", "cannot write"),
        (foreign, "not a ramf run"),
    ]:
        assert main(["run", "--filters", "dr", "--out", str(out)]) == 2
        assert message in capsys.readouterr().err
    assert (foreign / "notes.txt").read_text() == "keep me"


def test_a_second_run_replaces_the_first_whole_with_the_umask(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper-sim1", "--filters", "dr,ekf", "--out", str(out)]) == 0
    old = os.umask(0o027)
    try:
        assert main(["run", "paper-sim1", "--filters", "ukf", "--no-plot", "--out", str(out)]) == 0
    finally:
        os.umask(old)
    assert {p.name for p in out.iterdir()} == {"summary.json", "ukf.tum", "ukf_map.csv"}
    assert list(json.loads((out / "summary.json").read_text())["filters"]) == ["ukf"]
    assert stat.S_IMODE((out / "ukf.tum").stat().st_mode) == 0o640
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no staging folder left


def test_nees_skips_rank_deficient_covariances():
    # After a first step from P₀ = 0 with two-channel noise, P has rank 2 and its third
    # eigenvalue is round-off: e P⁻¹ e was 1e8-1e20. Such steps are skipped.
    truth = np.zeros((3, 3))
    poses = np.array([[0, 0, 0], [0.1, 0.0, 0.01], [0.1, 0.1, 0.01]])
    covs = np.stack([np.eye(3), np.diag([1.0, 1.0, 1e-25]), np.eye(3) * 0.01])
    nees = pose_nees(poses, covs, truth)
    assert nees.size == 2 and nees.max() < 10
    assert (pose_nees(poses, -covs, truth)).size == 0  # nor a negative one
    result = FakeResult(poses=poses, pose_covs=covs)
    scenario = FakeScenario(
        true_poses=truth, landmarks=np.empty((0, 2)), observations=np.empty((0, 4))
    )
    assert ramf.evaluate(result, scenario)["nees_pose_mean"] < 10


def test_bad_step_arguments_are_named(paper2):
    f = ramf.Filter("ekf", paper2.motion, paper2.sensor, paper2.initial_pose)
    with pytest.raises(ramf.InputError, match="control: .* out of the world"):
        f.predict([1e308, 0.0, 0.0])
    with pytest.raises(ramf.InputError, match="initial_pose: contains NaN"):
        ramf.Filter("ekf", paper2.motion, paper2.sensor, [np.nan, 0.0, 0.0])
    with pytest.raises(ramf.InputError, match="^observations: observation 0"):
        f.update(np.array([[0.0, 0.1]]))
    mean, cov = f.pose()
    assert isinstance(mean, np.ndarray) and mean.shape == (3,) and cov.shape == (3, 3)


def test_evaluate_refuses_another_scenario(paper2, tmp_path):
    other = ramf.load_scenario(write(tmp_path, VALID))
    with pytest.raises(ramf.InputError, match="evaluate a run against the scenario it ran on"):
        ramf.evaluate(ramf.run(paper2, "dr"), other)


def test_evaluate_refuses_its_arguments_swapped(paper2):
    with pytest.raises(ramf.InputError, match=r"^evaluate\(result, scenario\): .*got Scenario and"):
        ramf.evaluate(paper2, ramf.run(paper2, "dr"))


@pytest.mark.parametrize(
    "scan",
    [
        np.array([[10, 0], [12, 1]], dtype=np.int64),
        np.array([[10.0, 0.1]], dtype=np.float32),
        [[10.0, 0.1]],
        np.array([[10.0, 0.1]], dtype=object),
        np.empty(0),
    ],
    ids=["int64", "float32", "list", "object", "empty-1d"],
)
def test_any_numeric_array_is_a_scan(paper2, scan):
    f = ramf.Filter("ekf", paper2.motion, paper2.sensor, np.array([0, 0, 0], dtype=np.int64))
    f.predict(np.array([5, 0, 0], dtype=np.int32))
    assert len(f.update(scan)) == len(np.asarray(scan).reshape(-1, 2) if len(scan) else [])


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda f: f.predict([1.0]), "control: expected 3 numbers, got shape [1]"),
        (lambda f: f.predict(["a", 0, 0]), "control: expected an array of numbers"),
        (lambda f: f.update(np.array([10.0, 0.1])), "observations: expected a 2-D array"),
        (lambda f: f.update([["x", 0.1]]), "observations: expected an array of numbers"),
    ],
)
def test_malformed_step_arguments_are_named(paper2, call, message):
    f = ramf.Filter("ekf", paper2.motion, paper2.sensor, paper2.initial_pose)
    with pytest.raises(ramf.InputError, match=message.replace("[", r"\[")):
        call(f)


def test_negative_seeds_are_input_errors(paper2):
    with pytest.raises(ramf.InputError, match="seed"):
        ramf.paper_world(2).simulate(-1)
    with pytest.raises(ramf.InputError, match="seed"):
        ramf.run(paper2, "dr", seed=-1)


def test_an_out_path_too_long_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / ("x" * 300)
    assert main(["run", "--filters", "dr", "--out", str(out)]) == 2
    assert "--out: cannot write" in capsys.readouterr().err
