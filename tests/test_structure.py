"""One home per concept (#13): the options, metrics and sources registries are the only
definitions, and everything that shows them reads them from there."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import ramf
from ramf import _core, output, report, sweep
from ramf.cli import main
from ramf.metrics import METRICS
from ramf.sources import load, scenario_of, stem


def test_option_defaults_come_from_the_core(capsys):
    defaults = ramf.option_defaults()
    assert set(defaults) == set(_core.option_docs()["estimator"])
    assert defaults["particles"] == 200 and defaults["gate_probability"] == 0.99
    # The façade repeats no default: its signature takes **options, its help lists the core's.
    assert "particles" not in inspect.signature(ramf.run).parameters
    per_estimator = (  # depend on it
        "association",
        "constellation",
        "landmark_existence",
        "existence_concentration",
        "resample_threshold",
    )
    for key, value in defaults.items():
        if key not in per_estimator:
            assert f"{key} (default {value!r})" in ramf.run.__doc__
    doc = " ".join(ramf.run.__doc__.split())
    assert "association (default per estimator: ekf 'jcbb'" in doc
    assert "ramf 'ml'" in doc
    assert "constellation (default per estimator: ekf True, ukf True, fastslam1 False" in doc
    assert "fastslam1 0.75, fastslam2 0.5" in doc
    assert "landmark_existence (default per estimator: ekf 'counts', ukf 'evidence'" in doc
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert f"(default {defaults['particles']})" in capsys.readouterr().out
    for name in ramf.estimators():
        own = ramf.option_defaults(name)
        assert sweep.run_defaults(name) == {k: own[k] for k in sweep.RUN_PARAMETERS}
        assert {k: v for k, v in own.items() if k not in per_estimator} == {
            k: v for k, v in defaults.items() if k not in per_estimator
        }
    assert ramf.option_defaults("ekf")["association"] == "jcbb"
    assert ramf.option_defaults("ramf")["association"] == "ml"
    assert ramf.option_defaults("fastslam1")["resample_threshold"] == 0.75
    ukf = ramf.option_defaults("ukf")
    assert (ukf["landmark_existence"], ukf["existence_concentration"]) == ("evidence", 2.0)


def test_ramf_profiles_read_back_and_reject_unknown_profiles():
    repaired, paper = ramf.ramf_defaults("ramf"), ramf.ramf_defaults("ramf-paper")
    assert set(repaired) == set(_core.option_docs()["ramf"])
    assert repaired["fusion_model"] == "scans" and paper["fusion_model"] == "distances"
    assert repaired["redraw_below"] is None and paper["redraw_below"] is None
    assert repaired["pose_floor_gap"] == 20 and paper["pose_floor_gap"] == 0
    assert ramf.ramf_defaults("ramf", True)["fusion_gate_sigmas"] is None
    with pytest.raises(ramf.InputError, match="not a RAMF profile"):
        ramf.ramf_defaults("ukf")


def test_options_given_as_defaults_change_nothing(paper2):
    default = ramf.run(paper2, "fastslam1", seed=1)
    explicit = ramf.run(paper2, "fastslam1", **{**ramf.option_defaults(), "seed": 1})
    assert np.array_equal(default.poses, explicit.poses)
    profile = ramf.run(paper2, "ramf", seed=1, ramf_options=ramf.ramf_defaults("ramf"))
    assert np.array_equal(ramf.run(paper2, "ramf", seed=1).poses, profile.poses)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"particle": 3}, "unknown key 'particle'"),
        ({"particles": "many"}, "particles: expected an integer"),
        ({"particles": 2**80}, "particles"),
        ({"seed": -1}, "seed"),
        ({"unscented": "wide"}, "unscented"),
        ({"existence_concentration": 0.0}, "existence_concentration: must be finite and > 0"),
    ],
)
def test_option_errors_name_the_option(paper2, options, message):
    with pytest.raises(ramf.InputError, match=message):
        ramf.run(paper2, "ukf", **options)
    with pytest.raises(ramf.InputError, match=message):
        ramf.Filter("ukf", paper2.motion, paper2.sensor, paper2.initial_pose, **options)


def test_every_metric_is_evaluated_stored_and_shown(paper2):
    metrics = ramf.evaluate(ramf.run(paper2, "ukf"), paper2)
    assert list(metrics) == [m.key for m in METRICS]
    assert list(sweep.METRICS) == [m.key for m in METRICS]
    assert {k for k, _, _ in output.COLUMNS} <= set(metrics)
    assert set(report.COLUMNS) <= set(metrics)
    assert set(sweep.METRICS) <= set(sweep.schema().names)


def test_one_load_for_simulations_files_and_datasets(tmp_path):
    s = load("paper-sim1", 3)
    assert scenario_of(s) is s and stem("paper-sim1", s) == "paper-sim1"
    assert np.array_equal(s.observations, ramf.paper_scenario(1, 3).observations)
    with pytest.raises(ramf.InputError, match="unknown scenario"):
        load("nosuch")
    with pytest.raises(ramf.ScenarioError, match="give the dataset's folder"):
        load("victoria:")
    with pytest.raises(ramf.ScenarioError, match=str(tmp_path)):
        load(f"freiburg:{tmp_path}")
