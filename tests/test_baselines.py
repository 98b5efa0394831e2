"""The baseline SLAM estimators on the paper's world, against bounds from the scenario's
physics: the sensor noise bounds a noise-free run's map error, dead reckoning's drift is
what SLAM must beat, and 20 m landmark spacing leaves no room for association errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import ramf

SLAM = ["ekf", "ukf", "fastslam1", "fastslam2"]


def single_reading_error(sensor: ramf.RangeBearingSensor) -> float:
    """RMS position error of a landmark placed from one reading at the farthest range:
    sqrt(σ_r² + r_max² (σ_b² + res²/12)). Any filter that averages readings does better."""
    bearing_var = sensor.sigma_bearing**2 + sensor.beam_resolution**2 / 12
    return math.sqrt(sensor.sigma_range**2 + sensor.max_range**2 * bearing_var)


@pytest.mark.parametrize("known", [True, False])
@pytest.mark.parametrize("name", SLAM)
def test_noise_free_motion_maps_within_sensor_noise(name, known):
    s = ramf.paper_scenario(0, 1)
    m = ramf.evaluate(ramf.run(s, name, known_correspondences=known, particles=50), s)
    bound = single_reading_error(s.sensor)
    assert bound == pytest.approx(0.496, abs=1e-3)
    assert m["map_rmse_m"] < bound
    assert m["landmarks_matched"] == ramf.metrics.landmarks_observed(s)
    # Exact odometry: the pose error is the filters' own, far below a landmark spacing.
    assert m["ate_rmse_m"] < bound


@pytest.mark.parametrize("seed", range(4))
def test_slam_beats_dead_reckoning_on_sim1(seed):
    s = ramf.paper_scenario(1, seed)
    dr = ramf.evaluate(ramf.run(s, "dr"), s)["ate_rmse_m"]
    for name in SLAM:
        m = ramf.evaluate(ramf.run(s, name, known_correspondences=True, seed=seed), s)
        assert m["ate_rmse_m"] < dr, f"{name}: {m['ate_rmse_m']} vs dead reckoning {dr}"


@pytest.mark.parametrize("name", SLAM)
def test_unknown_association_on_sim1(name):
    # Landmarks 20 m apart against position errors of a few σ ≈ 1 m: a wrong pairing
    # needs a > 10σ error, so at most 1% of the observations may go to a wrong landmark.
    s = ramf.paper_scenario(1, 2)
    r = ramf.run(s, name, seed=2)
    m = ramf.evaluate(r, s)
    used = int(np.sum(r.associations >= 0))
    assert used > 0.9 * len(s.observations)
    assert m["association_errors"] is not None
    assert m["association_errors"] <= 0.01 * used
    unmatched = m["landmarks_estimated"] - m["landmarks_matched"]
    assert m["landmarks_spurious"] == unmatched - m["landmarks_duplicate"] >= 0
    assert m["landmarks_matched"] >= 0.9 * ramf.metrics.landmarks_observed(s)


@pytest.mark.parametrize("name", SLAM)
def test_same_seed_same_result(name):
    s = ramf.paper_scenario(2, 3)
    a, b = ramf.run(s, name, seed=5), ramf.run(s, name, seed=5)
    assert np.array_equal(a.poses, b.poses)
    assert np.array_equal(a.landmark_means, b.landmark_means)
    assert np.array_equal(a.associations, b.associations)


def test_particle_filters_report_their_spread():
    # FastSLAM's pose covariance is the particles' weighted spread: positive definite.
    s = ramf.paper_scenario(1, 1)
    r = ramf.run(s, "fastslam2", particles=100)
    eig = np.linalg.eigvalsh(r.pose_covs[10:])
    assert np.all(eig > 0)


def test_step_interface_runs_slam():
    s = ramf.paper_scenario(1, 1)
    f = ramf.Filter("ekf", s.motion, s.sensor, s.initial_pose, known_correspondences=True)
    obs = s.observations
    for k, u in enumerate(s.controls, start=1):
        f.predict(u)
        scan = obs[obs[:, 0] == k]
        assoc = f.update(scan[:, [1, 2, 3]])
        assert len(assoc) == len(scan) and np.all(assoc >= 0)
    batch = ramf.run(s, "ekf", known_correspondences=True)
    est = f.estimate()
    assert np.allclose(est["pose"], batch.poses[-1])
    assert np.allclose(est["landmark_means"], batch.landmark_means)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gate_probability": 1.5}, "gate_probability"),
        ({"new_landmark_probability": 0.5}, "new_landmark_probability"),
        ({"known_gate_probability": 1.0}, "known_gate_probability"),
        ({"resample_threshold": 0.0}, "resample_threshold"),
        ({"confirm_after": 0}, "confirm_after"),
        ({"unscented": (0.0, 2.0, 0.0)}, "alpha"),
    ],
)
def test_bad_options_are_refused(kwargs, message):
    s = ramf.paper_scenario(1, 1)
    with pytest.raises(ramf.InputError, match=message):
        ramf.run(s, "ukf", **kwargs)


def test_ekf_with_known_ids_holds_where_readings_have_no_direction():
    # tests/data/dense-close-grid.toml (from shared/worlds): the robot starts on a
    # landmark with a min_range 0 sensor, so the first scans read it at 2-36 mm, far
    # inside σ_r = 5 cm. EKF-SLAM with known ids linearized those bearings (Jacobian
    # ∝ 1/r ≈ 500) and ended 4 m and 28° off on seed 0, while UKF-SLAM (which sees the
    # spread) and ML association (which gates them out) stayed within 0.1 m. Readings
    # within 2σ_r of zero range are now discarded by every filter (Frontend::directionless);
    # the EKF then agrees with the UKF, an independent linearization, on every seed.
    world = ramf.load_world(Path(__file__).parent / "data" / "dense-close-grid.toml")
    assert (world.simulate(0).observations[:, 1] < 0.05).sum() >= 3
    for seed in range(5):
        s = world.simulate(seed)
        ekf = ramf.evaluate(ramf.run(s, "ekf", known_correspondences=True), s)
        ukf = ramf.evaluate(ramf.run(s, "ukf", known_correspondences=True), s)
        assert ekf["ate_rmse_m"] <= 1.5 * ukf["ate_rmse_m"], (seed, ekf, ukf)
