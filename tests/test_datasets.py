"""Dataset loaders (slices in tests/data; whole datasets from $RAMF_DATA) and the GTSAM
smoothing reference."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import ramf
from ramf import datasets as D
from ramf.cli import main
from ramf.errors import ScenarioError
from ramf.experiment import run_experiment
from ramf.scenarios import suite_worlds
from ramf.smoothing import smooth

DATA = Path(__file__).parent / "data"
FULL = Path(os.environ.get("RAMF_DATA", "/nonexistent"))
SLAM = ("ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper")


def needs(name: str) -> pytest.MarkDecorator:
    return pytest.mark.skipif(
        not (FULL / name).is_dir(), reason=f"$RAMF_DATA/{name} not present (set RAMF_DATA)"
    )


# --- the stream helpers -----------------------------------------------------------------


def test_steps_end_at_every_event_and_at_most_max_step_apart():
    knots = D.step_times(0.0, 1.0, np.array([0.3, 0.3004, 0.55, 1.2]), 0.25)
    assert knots[0] == 0.0 and knots[-1] == 1.0
    assert {0.3, 0.3004, 0.55} <= set(knots.tolist())
    assert np.all(np.diff(knots) <= 0.25 + 1e-12) and np.all(np.diff(knots) > 0)
    assert 0.25 in knots and 0.5 in knots  # grid points more than 1 ms from an event stay


def test_held_average_integrates_the_zero_order_hold():
    t = np.array([0.0, 1.0, 3.0])
    v = np.array([[2.0], [4.0], [10.0]])
    # over [0.5, 2]: 0.5 s of 2 and 1 s of 4 → 5 / 1.5; over [2, 3.5]: 1 s of 4, 0.5 s of 10
    avg = D.held_average(t, v, np.array([0.5, 2.0, 3.5]))
    np.testing.assert_allclose(avg[:, 0], [5 / 1.5, 9 / 1.5])


def test_interpolated_heading_crosses_pi_the_short_way():
    poses = np.array([[0, 0, math.pi - 0.1], [1, 0, -math.pi + 0.1]])
    out = D.interpolate_poses(np.array([0.0, 1.0]), poses, np.array([0.5]))
    assert abs(abs(out[0, 2]) - math.pi) < 1e-9 and out[0, 0] == 0.5


# --- loaders on the committed slices -----------------------------------------------------


def test_mrclam_slice():
    rec = D.load_mrclam(DATA / "mrclam", 1)
    s = rec.scenario
    assert len(s.landmarks) == 15 and s.motion.kind == "unicycle"
    raw = D.read_table(DATA / "mrclam" / "Robot1_Measurement.dat", 4)
    barcodes = dict(D.read_table(DATA / "mrclam" / "Barcodes.dat", 2, time_column=None)[:, ::-1])
    robot_sightings = sum(1 <= barcodes[b] <= 5 for b in raw[:, 1])
    assert rec.dropped["measurements_of_robots"] == robot_sightings > 0
    kept = len(raw) - sum(rec.dropped.values())
    assert len(s.observations) == kept
    # every sighting is taken at the end of its step, and steps are at most 0.1 s
    obs = s.observations
    times = (
        rec.times[obs[:, 0].astype(int)]
        + D.read_table(DATA / "mrclam" / "Robot1_Odometry.dat", 3)[0, 0]
    )
    assert np.all(np.isin(np.round(times, 6), np.round(raw[:, 0], 6)))
    assert np.all(s.controls[:, 2] <= 0.1 + 1e-9)
    # the truth is Vicon at the step times: the first true pose is the start pose
    np.testing.assert_allclose(s.true_poses[0], s.initial_pose)
    assert len(s.true_poses) == s.steps + 1


def test_mrclam_robot_numbers_and_names():
    with pytest.raises(ScenarioError, match="robot must be 1-5"):
        D.load_mrclam(DATA / "mrclam", 6)
    with pytest.raises(ScenarioError, match="Robot2_Odometry.dat"):
        D.recording_by_name(f"mrclam:{DATA / 'mrclam'}:robot2")
    assert D.recording_by_name(f"mrclam:{DATA / 'mrclam'}:1").scenario.steps > 0


def _survey_with(tmp_path: Path, rows: dict[int, tuple[float, float]]) -> Path:
    """The committed MR.CLAM slice with the survey rows of `rows` (subject: x, y) replaced."""
    d = tmp_path / "mrclam"
    shutil.copytree(DATA / "mrclam", d)
    survey = D.read_table(d / "Landmark_Groundtruth.dat", 5, time_column=None)
    for subject, (x, y) in rows.items():
        survey[survey[:, 0] == subject, 1:3] = (x, y)
    lines = [f"{int(s)} {x:.8f} {y:.8f} {sx:.8f} {sy:.8f}" for s, x, y, sx, sy in survey]
    (d / "Landmark_Groundtruth.dat").write_text("\n".join(lines) + "\n")
    return d


def test_dataset1s_exchanged_survey_rows_are_corrected_and_reported(tmp_path):
    (a, xa, ya), (b, xb, yb) = D.MRCLAM_SURVEY_ERRATA[0]
    d = _survey_with(tmp_path, {a: (xa, ya), b: (xb, yb)})
    rec = D.load_mrclam(d, 1)
    # landmarks are subjects 6-20, in order
    np.testing.assert_array_equal(rec.scenario.landmarks[[a - 6, b - 6]], [[xb, yb], [xa, ya]])
    assert len(rec.corrections) == 1 and f"subjects {a} and {b}" in rec.corrections[0]
    published = D.load_mrclam(d, 1, correct_survey=False)
    assert published.corrections == []
    np.testing.assert_array_equal(
        published.scenario.landmarks[[a - 6, b - 6]], [[xa, ya], [xb, yb]]
    )
    # only that survey: one row a millimetre off, and nothing is exchanged
    near = D.load_mrclam(_survey_with(tmp_path / "near", {a: (xa + 1e-3, ya), b: (xb, yb)}), 1)
    assert near.corrections == [] and D.load_mrclam(DATA / "mrclam", 1).corrections == []
    out = tmp_path / "out"
    assert main(["run", f"mrclam:{d}", "--filters", "dr", "--no-plot", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["corrections"] == rec.corrections


@needs("mrclam-dataset1")
def test_dataset1s_maps_with_ids_fit_the_corrected_survey():
    # With the true ids every robot's EKF-SLAM map, aligned, puts each landmark within 1 m
    # of its surveyed place (5 σ_r of a single reading; a landmark is read hundreds of
    # times). As published, subjects 11 and 17 are 6 m from theirs.
    for robot in range(1, 6):
        s = D.load_mrclam(FULL / "mrclam-dataset1", robot).scenario
        r = ramf.run(s, "ekf", known_correspondences=True)
        pairs = ramf.metrics.match_landmarks(r, s)
        assert len(pairs) == 15, robot
        est = r.landmark_means[[e for e, _ in pairs]]
        survey = s.landmarks[[t for _, t in pairs]]
        rotation, shift = ramf.metrics.align_se2(est, survey)
        error = np.linalg.norm(est @ rotation.T + shift - survey, axis=1)
        assert error.max() < 1.0, (robot, error.round(2))


def test_victoria_slice():
    rec = D.load_victoria(DATA / "victoria")
    s = rec.scenario
    assert s.motion.kind == "ackermann" and rec.reference is not None
    raw = D.read_table(DATA / "victoria" / "measurements.dat", 4)
    assert len(s.observations) + sum(rec.dropped.values()) == len(raw)
    assert np.all(s.observations[:, 3] == -1)  # no ids in these data
    r = s.observations[:, 1]
    assert r.min() >= D.VICTORIA_RANGE[0] and r.max() <= D.VICTORIA_RANGE[1]
    assert np.all(np.abs(s.observations[:, 2]) <= math.pi / 2)  # 0-180° turned to ±90°


def test_freiburg_slice():
    rec = D.load_freiburg(DATA / "freiburg")
    s = rec.scenario
    assert s.steps == 40 and len(s.landmarks) == 9 and s.motion.kind == "odometry"
    text = (DATA / "freiburg" / "sensor_data.dat").read_text().splitlines()
    assert len(s.observations) == sum(line.startswith("SENSOR") for line in text)


# --- bad files: an error naming the file and the line -------------------------------------


def broken_copy(tmp_path: Path, name: str) -> Path:
    folder = tmp_path / name
    shutil.copytree(DATA / name, folder)
    return folder


def replace_line(path: Path, number: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[number - 1] = text
    path.write_text("\n".join(lines) + "\n")


def first_data_line(path: Path) -> int:
    lines = path.read_text().splitlines()
    return next(i for i, line in enumerate(lines, 1) if line.strip() and line[0] != "#")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ("missing", "file not found"),
        ("1.0 2.0", "expected 3 columns, found 2"),
        ("1248446190.0 0.1 abc", "not a number: 'abc'"),
        ("1248446190.0 nan 0.1", "NaN or infinite"),
        ("backwards", "time goes backwards"),
    ],
)
def test_a_bad_mrclam_file_names_file_and_line(tmp_path, edit, message):
    folder = broken_copy(tmp_path, "mrclam")
    path = folder / "Robot1_Odometry.dat"
    line = first_data_line(path) + 5
    if edit == "missing":
        path.unlink()
    elif edit == "backwards":
        replace_line(path, line, "1248446100.0 0.1 0.1")
    else:
        replace_line(path, line, edit)
    with pytest.raises(ScenarioError, match=message) as e:
        D.load_mrclam(folder, 1)
    assert "Robot1_Odometry.dat" in str(e.value)
    if edit != "missing":
        assert f"line {line}" in str(e.value)


def test_a_freiburg_noise_realization_is_named_by_its_folder(tmp_path):
    d = tmp_path / "course"
    shutil.copytree(DATA / "freiburg", d)
    (d / "second").mkdir()
    shutil.copy(d / "sensor_data.dat", d / "second" / "sensor_data.dat")
    rec = D.recording_by_name(f"freiburg:{d}:second")
    assert rec.scenario.name == "freiburg-second"
    np.testing.assert_array_equal(
        rec.scenario.observations, D.load_freiburg(d).scenario.observations
    )
    # the realization's own folder has no world.dat: the error says how to name it
    with pytest.raises(ScenarioError, match=f"freiburg:{d}:second"):
        D.recording_by_name(f"freiburg:{d / 'second'}")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("SENSOR 1 2.0", "SENSOR takes 3 values, found 2"),
        ("SENSOR 12 2.0 0.1", "landmark id 12 is not in world.dat"),
        ("ODOMETRY 0.1 x 0.1", "not a number: 'x'"),
        ("MOVE 1 2 3", "expected ODOMETRY or SENSOR"),
        ("SENSOR 1 inf 0.1", "NaN or infinite"),
    ],
)
def test_a_bad_freiburg_line_names_file_and_line(tmp_path, text, message):
    folder = broken_copy(tmp_path, "freiburg")
    replace_line(folder / "sensor_data.dat", 7, text)
    with pytest.raises(ScenarioError, match=message) as e:
        D.load_freiburg(folder)
    assert "sensor_data.dat, line 7" in str(e.value)


def test_a_non_positive_range_is_dropped_and_counted(tmp_path):
    folder = broken_copy(tmp_path, "freiburg")
    replace_line(folder / "sensor_data.dat", 2, "SENSOR 1 -0.5 0.3")
    rec = D.load_freiburg(folder)
    assert rec.dropped == {"readings_with_range_not_positive": 1}


def test_the_cli_reports_a_bad_dataset_in_one_line(tmp_path, capsys):
    assert main(["run", f"freiburg:{tmp_path}", "--no-plot", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "world.dat: file not found" in err and "Traceback" not in err
    assert main(["run", f"victoria:{DATA / 'victoria'}", "--known-correspondences"]) == 2
    assert "has no landmark ids" in capsys.readouterr().err


def test_the_cli_runs_a_dataset_and_writes_dropped_counts(tmp_path):
    out = tmp_path / "out"
    code = main(["run", f"freiburg:{DATA / 'freiburg'}", "--filters", "dr,ekf,gtsam",
                 "--known-correspondences", "--out", str(out)])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dropped"] == {"readings_with_range_not_positive": 0}
    assert set(summary["filters"]) == {"dr", "ekf", "gtsam"}
    assert (out / "figure.png").stat().st_size > 10_000


def test_the_reference_needs_gtsam(monkeypatch, capsys):
    import ramf.smoothing

    monkeypatch.setattr(ramf.smoothing, "available", lambda: False)
    assert main(["run", "paper-sim1", "--filters", "dr,gtsam", "--no-plot"]) == 2
    assert "pip install 'gtsam>=4.2'" in capsys.readouterr().err


# --- the smoothing reference ----------------------------------------------------------------


def test_the_huber_threshold_reaches_the_kernel():
    # Huber's weight is 1 for a whitened residual within the threshold: one beyond every
    # residual is least squares, to the optimizer's precision; the default is not.
    s = ramf.paper_scenario(1, seed=2)
    plain = smooth(s, marginals=False, robust=False).poses
    wide = smooth(s, marginals=False, huber_threshold=1e6).poses
    np.testing.assert_allclose(wide, plain, atol=1e-9)
    assert np.abs(smooth(s, marginals=False).poses - plain).max() > 1e-6
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ramf.InputError, match="huber_threshold"):
            smooth(s, huber_threshold=bad)


def test_the_reference_with_true_ids_leaves_clutter_out():
    # With the true ids a clutter reading (id -1) belongs to no landmark: the smoother
    # leaves it unassociated, as the filters do; data with no ids at all still need
    # associations, and a sensor without noise is refused.
    s = suite_worlds()["clutter"].simulate(0)
    ids = s.observations[:, 3]
    assert (ids < 0).any() and (ids >= 0).any()
    r = smooth(s, marginals=False)
    np.testing.assert_array_equal(r.associations < 0, ids < 0)
    assert len(r.landmark_ids) == len(np.unique(ids[ids >= 0]))
    no_ids = s.observations.copy()
    no_ids[:, 3] = -1
    blind = ramf.Scenario.from_arrays(
        "no-ids", s.initial_pose, s.controls, no_ids, s.motion, s.sensor, landmarks=s.landmarks
    )
    with pytest.raises(ramf.InputError, match="lack true ids"):
        smooth(blind)
    from ramf.scenarios import replaced

    with pytest.raises(ramf.InputError, match="sigma_range and sigma_bearing must be > 0"):
        smooth(replaced(s, sensor=s.sensor.replace(sigma_bearing=0.0)))


@pytest.mark.parametrize("sim", [1, 2])
def test_smoothing_is_consistent_on_the_simulation(sim):
    # The paper's world is simulated by the very models the smoother uses, so at the optimum
    # 2 × GTSAM's error is χ²-distributed with (measurements − unknowns) degrees of freedom.
    s = ramf.paper_scenario(sim, seed=2)
    r = smooth(s, marginals=False, robust=False)
    m = len(s.observations)
    dof = 2 * m - 2 * len(r.landmark_ids)  # the 3T odometry rows meet 3T pose unknowns
    chi2 = 2 * r.diagnostics["final_error"]
    assert stats.chi2.ppf(0.001, dof) < chi2 < stats.chi2.ppf(0.999, dof) * 1.1, (chi2, dof)
    # the 10% margin covers the motion regularizer (smoothing.REGULARIZER)
    assert r.diagnostics["dof"] == dof and r.diagnostics["chi2"] == pytest.approx(chi2)
    assert r.diagnostics["chi2_per_dof"] == pytest.approx(chi2 / dof)
    # Under the Huber kernel (the default) the Gaussian χ² of its solution stays in the
    # band: on data without outliers the kernel changes the solution little.
    robust = smooth(s, marginals=False).diagnostics
    assert robust["dof"] == dof
    assert stats.chi2.ppf(0.001, dof) < robust["chi2"] < stats.chi2.ppf(0.999, dof) * 1.1
    e = ramf.evaluate(r, s)
    assert (
        e["map_rmse_aligned_m"]
        < ramf.evaluate(ramf.run(s, "ekf", known_correspondences=True), s)["map_rmse_aligned_m"]
        * 1.5
    )


def test_smoothing_a_mounted_sensor_is_consistent(tmp_path):
    # A sensor 0.8 m ahead and 0.3 m left of the robot, turned by 10°: the simulation reads
    # from the sensor's pose, and at the smoother's optimum (least squares) 2 × GTSAM's
    # error is χ²-distributed with (measurements − unknowns) degrees of freedom, as on
    # the paper's world (above); reading from the robot's pose instead leaves it far out.
    square = (Path(__file__).parents[1] / "examples" / "square.toml").read_text()
    path = tmp_path / "mounted.toml"
    path.write_text(square.replace("[sensor]", "[sensor]\noffset = [0.8, 0.3, 10]"))
    s = ramf.load_world(path).simulate(2)
    r = smooth(s, marginals=False, robust=False)
    dof = 2 * len(s.observations) - 2 * len(r.landmark_ids)
    assert r.diagnostics["dof"] == dof
    chi2 = r.diagnostics["chi2"]
    assert stats.chi2.ppf(0.001, dof) < chi2 < stats.chi2.ppf(0.999, dof) * 1.1, (chi2, dof)
    ekf = ramf.evaluate(ramf.run(s, "ekf", known_correspondences=True), s)
    assert ramf.evaluate(r, s)["map_rmse_aligned_m"] < 1.5 * ekf["map_rmse_aligned_m"]


def test_smoothing_pose_covariances_cover_the_errors():
    # Monte-Carlo over seeds on Sim I: the mean NEES of the smoothed final poses lies in
    # the 99.9% band of the mean of N χ²(3) draws.
    nees = []
    for seed in range(20):
        s = ramf.paper_scenario(1, seed=seed)
        r = smooth(s)
        e = r.poses[-1] - s.true_poses[-1]
        e[2] = math.remainder(e[2], 2 * math.pi)
        nees.append(float(e @ np.linalg.solve(r.pose_covs[-1], e)))
    n = len(nees)
    low, high = stats.chi2.ppf([0.0005, 0.9995], 3 * n) / n
    assert low < np.mean(nees) < high, np.mean(nees)


# --- whole datasets ---------------------------------------------------------------------------


@needs("mrclam-dataset7")
def test_mrclam_dataset7_robot1_known_ids():
    # Every SLAM filter beats dead reckoning, and its aligned ATE is within 5× GTSAM's
    # smoothed optimum: a filter's estimate at k uses only data up to k, so even a linear
    # Kalman filter's RMSE exceeds the smoother's (by up to √2 where both halves of the
    # data inform a pose equally); 5 leaves room for the linearization and the particle
    # approximations (measured ratios against the Huber-kernel smoother, docs/datasets.md:
    # 1.5-4.0).
    s = D.load_mrclam(FULL / "mrclam-dataset7", 1).scenario
    dr = ramf.evaluate(ramf.run(s, "dr"), s)
    optimum = ramf.evaluate(smooth(s, marginals=False), s)["ate_rmse_aligned_m"]
    for name in SLAM:
        e = ramf.evaluate(ramf.run(s, name, known_correspondences=True, seed=1), s)
        assert e["ate_rmse_m"] < dr["ate_rmse_m"], name
        assert e["ate_rmse_aligned_m"] < dr["ate_rmse_aligned_m"], name
        assert e["ate_rmse_aligned_m"] < 5 * optimum, (name, e["ate_rmse_aligned_m"], optimum)


def test_the_detection_rate_is_the_simulators():
    # The suite's clutter world detects each landmark in view with P_D = 0.8 a step; the
    # rate measured from its truth must agree within three binomial standard errors.
    s = suite_worlds()["clutter"].simulate(0)
    p, hits, total = D.detection_rate(s)
    assert p == hits / total
    assert abs(p - 0.8) <= 3 * math.sqrt(0.8 * 0.2 / total), (p, total)
    with pytest.raises(ScenarioError, match="no truth"):
        D.detection_rate(D.load_victoria(DATA / "victoria").scenario)


@needs("mrclam-dataset7")
def test_mrclam_declares_its_measured_detection_rate():
    # Landmark existence by evidence weighs a miss by the sensor's P_D; MR.CLAM's camera
    # reports a landmark in view in few of its 0.1 s steps, and the loader must say so
    # (with P_D = 1 every step without a reading would count as a miss). The constant is
    # the rate of dataset 7's five robots pooled, to its three decimals.
    hits = total = 0
    for robot in range(1, 6):
        s = D.load_mrclam(FULL / "mrclam-dataset7", robot).scenario
        assert s.sensor.detection_probability == D.MRCLAM_DETECTION
        _, h, n = D.detection_rate(s)
        hits, total = hits + h, total + n
    assert abs(hits / total - D.MRCLAM_DETECTION) < 5e-4, hits / total


@needs("freiburg-course")
def test_freiburg_known_ids_map_within_the_sensor_bound():
    # Each landmark is seen ≈ 130 times; a single reading at the farthest range already
    # locates it within sqrt(σ_r² + r_max² σ_b²). The aligned map RMSE must beat that.
    s = D.load_freiburg(FULL / "freiburg-course").scenario
    sigma_r, sigma_b = D.FREIBURG_SENSOR
    r_max = s.observations[:, 1].max()
    bound = math.sqrt(sigma_r**2 + (r_max * sigma_b) ** 2)
    for name in (*SLAM, "gtsam"):
        r = smooth(s) if name == "gtsam" else ramf.run(s, name, known_correspondences=True)
        e = ramf.evaluate(r, s)
        assert e["landmarks_matched"] == 9, name
        assert e["map_rmse_aligned_m"] < bound, (name, e["map_rmse_aligned_m"], bound)


@needs("victoria-park")
def test_victoria_dead_reckoning_matches_gtsams_odometry_graph():
    # GTSAM's Victoria Park graph chains the same odometry through its own vehicle model;
    # over the 4 km drive the two dead-reckoned end poses must agree to 0.1% of the path.
    # Its poses are of a point 0.95 m ahead of the rear axle, ours of the laser, 3.78 m
    # ahead (car.bmp): the two paths differ by that lever arm, R(θ_T) l - R(θ_0) l.
    rec = D.load_victoria(FULL / "victoria-park")
    ours = ramf.run(rec.scenario, "dr").poses
    x = np.zeros(3)
    length = 0.0
    graph = FULL / "victoria-park" / "gtsam_graph" / "victoria_park.txt"
    for line in graph.read_text().splitlines():
        if line.startswith("ODOMETRY"):
            dx, dy, dth = map(float, line.split()[3:6])
            c, s = math.cos(x[2]), math.sin(x[2])
            x = np.array([x[0] + c * dx - s * dy, x[1] + s * dx + c * dy, x[2] + dth])
            length += math.hypot(dx, dy)
    lever = (3.78 - 0.95) * np.array([[math.cos(x[2]), math.sin(x[2])], [1.0, 0.0]])
    assert np.linalg.norm(ours[-1, :2] - (x[:2] + lever[0] - lever[1])) < 1e-3 * length
    assert abs(math.remainder(ours[-1, 2] - x[2], 2 * math.pi)) < math.radians(1)
    ate = ramf.evaluate(ramf.run(rec.scenario, "dr"), rec.scenario, times=rec.times,
                        reference=rec.reference)["ate_rmse_aligned_m"]  # fmt: skip
    assert ate is not None and ate > 0


@needs("victoria-park")
def test_victoria_park_is_solved_by_the_joint_filters_and_the_smoother():
    # The bounds are the association issue's, from an independent solution: GTSAM's own
    # Victoria Park graph (its known associations, iSAM2 then LM) lies 4.8 m RMS from GPS;
    # EKF/UKF-SLAM without ids within 6 m, the smoother on EKF-SLAM's associations within
    # 1.2 × 4.8 m, and a map of 120-200 landmarks for the park's ≈ 150 trees (the graph has
    # 151). Dead reckoning is 93 m off, so a filter whose association broke cannot pass.
    rec = D.load_victoria(FULL / "victoria-park")
    s = rec.scenario
    for name in ("ekf", "ukf"):
        r = ramf.run(s, name)
        e = ramf.evaluate(r, s, times=rec.times, reference=rec.reference)
        assert e["ate_rmse_aligned_m"] <= 6.0, (name, e["ate_rmse_aligned_m"])
        assert 120 <= e["landmarks_estimated"] <= 200, (name, e["landmarks_estimated"])
    summary = run_experiment(rec, ["gtsam"], seed=1, plot=False)  # as `ramf run` does
    ate = summary["filters"]["gtsam"]["ate_rmse_aligned_m"]
    assert ate <= 1.2 * 4.8, ate


@needs("victoria-park")
def test_victoria_park_is_solved_by_the_particle_filters_once_trunks_hide_trees():
    # The bounds for every estimator (≤ 10 m, 120-200 landmarks), met by FastSLAM
    # 1.0 and 2.0 since a tree behind a trunk is no miss (with points: 8.6 / 8.7 m, 210 /
    # 236 landmarks over seeds 1-4). Means over seeds 1-4, the seeds of docs/datasets.md's
    # table: a particle filter's run turns on single association decisions, and its
    # landmark count is bimodal (≈ 155 or ≈ 200 a seed), so two seeds' mean leaves the
    # bound by chance. (The RAMF profiles meet the 10 m since session 24's steering noise,
    # not the count: 242 over seeds 9-24, docs/datasets.md.)
    rec = D.load_victoria(FULL / "victoria-park")
    s = rec.scenario
    for name in ("fastslam1", "fastslam2"):
        runs = [
            ramf.evaluate(ramf.run(s, name, seed=k), s, times=rec.times, reference=rec.reference)
            for k in (1, 2, 3, 4)
        ]
        ate = np.mean([e["ate_rmse_aligned_m"] for e in runs])
        count = np.mean([e["landmarks_estimated"] for e in runs])
        assert ate <= 10.0 and 120 <= count <= 200, (name, ate, count)


@needs("victoria-park")
def test_victoria_parks_trunk_radius_and_detection_rate_are_measured_from_its_data():
    rec = D.load_victoria(FULL / "victoria-park")
    raw = D.read_table(FULL / "victoria-park" / "rfsslam_preprocessed" / "measurements.dat", 4)
    r, diameter = raw[:, 1], raw[:, 3]
    (low, high), (thin, wide) = D.VICTORIA_RANGE, D.VICTORIA_DIAMETER
    kept = diameter[(r >= low) & (r <= high) & (diameter >= thin) & (diameter <= wide)]
    assert abs(np.median(kept) / 2 - D.VICTORIA_TRUNK_RADIUS) < 1e-3, np.median(kept) / 2
    assert rec.scenario.sensor.landmark_radius == D.VICTORIA_TRUNK_RADIUS
    # Its P_D is the rate along EKF-SLAM's estimate, the hidden trees left out (no truth).
    rate, _, _ = D.detection_rate(rec.scenario, ramf.run(rec.scenario, "ekf"))
    assert abs(rate - D.VICTORIA_DETECTION) < 5e-4, rate


@needs("victoria-park")
def test_victoria_park_keeps_its_trees_under_landmark_existence_by_evidence():
    # Victoria Park's steps end at each tree detection and at least every 0.2 s, and a tree
    # in view is detected in about a quarter of them; with the loader's measured P_D a
    # missed step is weak evidence, and the map keeps the park's trees (GTSAM's graph has
    # 151). With P_D = 1 each such step counted as a confident miss and FastSLAM 1.0 kept
    # 5-8 landmarks, 66-95 m from GPS (docs/datasets.md).
    rec = D.load_victoria(FULL / "victoria-park")
    assert rec.scenario.sensor.detection_probability == D.VICTORIA_DETECTION
    r = ramf.run(rec.scenario, "fastslam1", seed=1, landmark_existence="evidence")
    e = ramf.evaluate(r, rec.scenario, times=rec.times, reference=rec.reference)
    assert e["landmarks_estimated"] >= 151 // 2, e["landmarks_estimated"]


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("1 1.0 2.0", "id 1 appears twice"),
        ("2.5 1.0 2.0", "id 2.5 is not a whole number"),
        ("1e12 1.0 2.0", r"is not a whole number in 0..2\^31-1"),
    ],
)
def test_bad_landmark_ids_are_refused_not_truncated(tmp_path, row, message):
    folder = broken_copy(tmp_path, "freiburg")
    world = folder / "world.dat"
    world.write_text(world.read_text() + row + "\n")
    with pytest.raises(ScenarioError, match=message) as e:
        D.load_freiburg(folder)
    assert "world.dat" in str(e.value)


def test_a_timestamp_with_a_digit_too_many_is_refused_before_allocation(tmp_path):
    folder = broken_copy(tmp_path, "mrclam")
    path = folder / "Robot1_Odometry.dat"
    lines = path.read_text().splitlines()
    t, *rest = lines[-1].split()
    lines[-1] = " ".join([t.replace(".", "0.", 1), *rest])  # 1248446190.0 → 12484461900.0
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ScenarioError, match="a timestamp with a digit too many") as e:
        D.load_mrclam(folder, 1)
    assert "Robot1_Odometry.dat" in str(e.value) and "at most 10,000,000" in str(e.value)
