"""The command line of INTERFACE.md, end to end: files written, their formats, exit codes."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import ramf
from ramf.cli import main

SUMMARY_KEYS = {
    "ate_rmse_m",
    "ate_rmse_aligned_m",
    "heading_rmse_deg",
    "map_rmse_m",
    "map_rmse_aligned_m",
    "landmarks_estimated",
    "landmarks_matched",
    "association_errors",
    "nees_pose_mean",
    "runtime_s",
    "step_mean_us",
}


def test_run_writes_every_file(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "paper-sim2", "--filters", "dr", "--seed", "1", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "paper-sim2, seed 1" in stdout and "ATE m" in stdout
    assert {p.name for p in out.iterdir()} == {"summary.json", "figure.png", "dr.tum", "dr_map.csv"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "paper-sim2" and summary["seed"] == 1
    assert summary["steps"] == 144 and summary["landmarks_true"] == 81
    assert summary["ramf_version"] == ramf.__version__
    assert 0 < summary["landmarks_observed"] <= 81
    dr = summary["filters"]["dr"]
    assert SUMMARY_KEYS <= set(dr)
    assert dr["map_rmse_m"] is None and dr["association_errors"] is None
    # The summary's ATE is the one the API computes for the same seed.
    s = ramf.paper_scenario(2, 1)
    assert dr["ate_rmse_m"] == pytest.approx(
        ramf.evaluate(ramf.run(s, "dr", seed=1), s)["ate_rmse_m"]
    )
    # TUM: t x y z qx qy qz qw, unit quaternion of the yaw.
    tum = np.loadtxt(out / "dr.tum")
    assert tum.shape == (145, 8)
    assert np.allclose(np.linalg.norm(tum[:, 4:], axis=1), 1.0)
    assert np.allclose(2 * np.arctan2(tum[0, 6], tum[0, 7]), s.initial_pose[2])
    assert (out / "dr_map.csv").read_text().splitlines() == ["id,x,y,cov_xx,cov_xy,cov_yy"]
    assert (out / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_json_output_and_no_plot(tmp_path, capsys):
    out = tmp_path / "j"
    assert (
        main(["run", "paper-sim1", "--filters", "dr", "--json", "--no-plot", "--out", str(out)])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["scenario"] == "paper-sim1" and summary["seed"] == 1
    assert not (out / "figure.png").exists()


def test_config_file_sets_options_and_flags_win(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text('scenario = "paper-noiseless"\nfilters = ["dr"]\nseed = 4\nplot = false\n')
    assert (
        main(["run", "--config", str(cfg), "--seed", "5", "--out", str(tmp_path / "c"), "--json"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["scenario"] == "paper-noiseless" and summary["seed"] == 5
    # Noise-free odometry: dead reckoning is exact.
    assert summary["filters"]["dr"]["ate_rmse_m"] == pytest.approx(0.0, abs=1e-9)


def test_constellation_flag_and_config_key_reach_the_filters(tmp_path, capsys):
    def ukf(args: list[str]) -> dict:
        assert main(["run", "--filters", "dr,ukf", "--json", "--no-plot", *args]) == 0
        filters = json.loads(capsys.readouterr().out)["filters"]
        assert filters["dr"]["constellation"] is None  # associates nothing
        return filters["ukf"]

    default = ukf(["--out", str(tmp_path / "d")])
    assert default["constellation"] is True and "constellation_matches" in default["diagnostics"]
    off = ukf(["--constellation", "off", "--out", str(tmp_path / "off")])
    assert off["constellation"] is False and "constellation_matches" not in off["diagnostics"]
    assert off["ate_rmse_m"] != default["ate_rmse_m"]  # seed 1 has scans it matches
    cfg = tmp_path / "run.toml"
    cfg.write_text("constellation = false\n")
    from_config = ukf(["--config", str(cfg), "--out", str(tmp_path / "c")])
    assert from_config["constellation"] is False
    assert from_config["ate_rmse_m"] == off["ate_rmse_m"]
    flag_wins = ukf(["--config", str(cfg), "--constellation", "on", "--out", str(tmp_path / "w")])
    assert flag_wins["ate_rmse_m"] == default["ate_rmse_m"]


def test_landmark_existence_flag_and_config_key_reach_the_filters(tmp_path, capsys):
    def filters(args: list[str]) -> dict:
        assert main(["run", "--filters", "dr,ukf,ekf", "--json", "--no-plot", *args]) == 0
        return json.loads(capsys.readouterr().out)["filters"]

    default = filters(["--out", str(tmp_path / "d")])
    assert default["dr"]["landmark_existence"] is None  # keeps no landmarks
    assert (default["ukf"]["landmark_existence"], default["ukf"]["existence_concentration"]) == (
        "evidence",
        2.0,
    )
    assert (default["ekf"]["landmark_existence"], default["ekf"]["existence_concentration"]) == (
        "counts",
        None,
    )
    counts = filters(["--landmark-existence", "counts", "--out", str(tmp_path / "c")])
    assert counts["ukf"]["landmark_existence"] == "counts"
    assert counts["ukf"]["ate_rmse_m"] != default["ukf"]["ate_rmse_m"]  # seed 1 removes one
    assert counts["ekf"]["ate_rmse_m"] == default["ekf"]["ate_rmse_m"]
    cfg = tmp_path / "run.toml"
    cfg.write_text('landmark_existence = "counts"\n')
    from_config = filters(["--config", str(cfg), "--out", str(tmp_path / "f")])
    assert from_config["ukf"]["ate_rmse_m"] == counts["ukf"]["ate_rmse_m"]
    known = filters(["--known-correspondences", "--out", str(tmp_path / "k")])
    assert known["ukf"]["landmark_existence"] is None  # every landmark is real
    assert main(["run", "--landmark-existence", "often", "--out", str(tmp_path / "x")]) == 2
    assert "--landmark-existence: 'often' is not one of" in capsys.readouterr().err


def test_scenario_file_runs(tmp_path, capsys):
    from test_scenarios import VALID

    world = tmp_path / "w.toml"
    world.write_text(VALID)
    assert main(["run", str(world), "--filters", "dr", "--out", str(tmp_path / "w")]) == 0
    assert "ring, seed 1" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "paper-sim9"], "unknown scenario 'paper-sim9'"),
        (["run", "--filters", "dr,teleport"], "unknown filter 'teleport'"),
        (["run", "--filters", "dr,dr"], "listed twice"),
        (["run", "--particles", "0"], "--particles"),
        (["run", "--seed", "-1"], "--seed"),
        (["run", "--association", "nn"], "--association: 'nn' is not one of ml, jcbb"),
        (["run", "missing.toml"], "missing.toml: cannot read file"),
    ],
)
def test_bad_usage_exits_2_with_one_line(args, message, capsys, tmp_path):
    assert main([*args, "--out", str(tmp_path / "x"), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_bad_config_key(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("sed = 3\n")
    assert main(["run", "--config", str(cfg)]) == 2
    assert "sed: unknown key" in capsys.readouterr().err


def test_installed_entry_point_help_version_and_bad_file(tmp_path):
    exe = [sys.executable, "-m", "ramf"]  # what the `ramf` script runs
    help_text = subprocess.run([*exe, "--help"], capture_output=True, text=True)
    assert help_text.returncode == 0 and "examples:" in help_text.stdout
    for command in ("ramf run", "ramf sweep", "ramf report"):  # an example of each
        assert command in help_text.stdout
    version = subprocess.run([*exe, "--version"], capture_output=True, text=True)
    assert version.stdout.strip() == f"ramf {ramf.__version__}"
    bad = tmp_path / "bad.toml"
    bad.write_text("[motion]\nmodel = 3\n")
    r = subprocess.run([*exe, "run", str(bad)], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr and str(bad) in r.stderr


def test_run_help_names_every_source_from_the_registries(capsys):
    from ramf.datasets import DATASETS
    from ramf.scenarios import PAPER_SCENARIOS

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the help
    for name in [*PAPER_SCENARIOS, *(d.usage for d in DATASETS.values())]:
        assert name in text


def test_default_run_is_paper_sim2(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main([]) == 0
    assert "paper-sim2, seed 1" in capsys.readouterr().out
    summary = json.loads((tmp_path / "runs" / "paper-sim2-seed1" / "summary.json").read_text())
    paper = [f for f in ("dr", "ukf", "fastslam1", "ramf") if f in ramf.estimators()]
    assert list(summary["filters"]) == paper and len(paper) >= 3
    assert math.isfinite(summary["filters"]["dr"]["ate_rmse_m"])
