"""Metrics against values computed by hand: truth in gives zeros; a known rigid transform
of the truth gives zero aligned error and an unaligned error equal to its effect."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import ramf
from ramf.metrics import align_se2, evaluate, pose_nees, wrap_angle

from conftest import FakeResult, FakeScenario


def world(n_steps: int = 50, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, n_steps + 1)
    poses = np.stack([20 * np.cos(t), 20 * np.sin(t), wrap_angle(t + np.pi / 2)], axis=1)
    landmarks = rng.uniform(-30, 30, size=(12, 2))
    # Each landmark observed 3 times, at steps 1..36.
    ids = np.repeat(np.arange(12), 3)
    obs = np.column_stack([np.arange(1, 37), np.ones(36), np.zeros(36), ids]).astype(float)
    return FakeScenario(poses, landmarks, obs), ids


def rigid(points: np.ndarray, angle: float, shift: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return points @ np.array([[c, -s], [s, c]]).T + shift


def result_from(poses, landmarks, associations, cov_scale=1.0):
    n = len(poses)
    return FakeResult(
        poses=poses,
        pose_covs=np.tile(np.eye(3) * cov_scale, (n, 1, 1)),
        landmark_ids=np.arange(len(landmarks), dtype=np.int64) + 100,
        landmark_means=landmarks,
        landmark_covs=np.tile(np.eye(2), (len(landmarks), 1, 1)),
        associations=np.asarray(associations, np.int64) + 100,
        step_seconds=np.full(n - 1, 2e-6),
    )


def test_truth_in_gives_zeros():
    scenario, ids = world()
    m = evaluate(result_from(scenario.true_poses, scenario.landmarks, ids), scenario)
    for key in [
        "ate_rmse_m",
        "ate_rmse_aligned_m",
        "heading_rmse_deg",
        "map_rmse_m",
        "map_rmse_aligned_m",
        "nees_pose_mean",
        "nees_pose_median",
    ]:
        assert m[key] == pytest.approx(0.0, abs=1e-9), key
    assert m["association_errors"] == 0
    assert m["landmarks_estimated"] == m["landmarks_matched"] == 12
    assert m["step_mean_us"] == pytest.approx(2.0)
    assert m["runtime_s"] == pytest.approx(50 * 2e-6)


def test_rigid_transform_is_removed_by_alignment_only():
    scenario, ids = world()
    angle, shift = 0.3, np.array([4.0, -2.5])
    poses = scenario.true_poses.copy()
    poses[:, :2] = rigid(poses[:, :2], angle, shift)
    poses[:, 2] = wrap_angle(poses[:, 2] + angle)
    lms = rigid(scenario.landmarks, angle, shift)
    m = evaluate(result_from(poses, lms, ids), scenario)
    assert m["ate_rmse_aligned_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["map_rmse_aligned_m"] == pytest.approx(0.0, abs=1e-9)
    # Unaligned: each point moves by ‖(R - I) p + t‖; the heading by the rotation angle.
    moved = np.linalg.norm(
        rigid(scenario.true_poses[:, :2], angle, shift) - scenario.true_poses[:, :2], axis=1
    )
    assert m["ate_rmse_m"] == pytest.approx(np.sqrt(np.mean(moved**2)), rel=1e-12)
    lm_moved = np.linalg.norm(lms - scenario.landmarks, axis=1)
    assert m["map_rmse_m"] == pytest.approx(np.sqrt(np.mean(lm_moved**2)), rel=1e-12)
    assert m["heading_rmse_deg"] == pytest.approx(np.degrees(angle), rel=1e-12)


def test_alignment_recovers_the_transform():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(30, 2)) * 10
    for angle in [0.0, 1.0, -2.9, np.pi]:
        rot, t = align_se2(p, rigid(p, angle, np.array([1.0, 2.0])))
        recovered = np.arctan2(rot[1, 0], rot[0, 0])
        assert wrap_angle(np.array(recovered - angle)) == pytest.approx(0.0, abs=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        assert np.allclose(p @ rot.T + t, rigid(p, angle, np.array([1.0, 2.0])))


def test_nees_is_the_mahalanobis_distance():
    # e = (1, 2, 0.1) with P = diag(1, 4, 0.01): NEES = 1 + 1 + 1 = 3.
    truth = np.zeros((2, 3))
    est = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.1]])
    covs = np.array([np.zeros((3, 3)), np.diag([1.0, 4.0, 0.01])])
    nees = pose_nees(est, covs, truth)
    assert nees.shape == (1,)  # the singular P₀ is skipped
    assert nees[0] == pytest.approx(3.0)
    # The heading error is wrapped: θ = π - 0.05 against -π + 0.05 is 0.1 apart.
    est2 = np.array([[0.0, 0.0, np.pi - 0.05]])
    truth2 = np.array([[0.0, 0.0, -np.pi + 0.05]])
    assert pose_nees(est2, np.diag([1.0, 1.0, 0.01])[None], truth2)[0] == pytest.approx(1.0)


def test_association_errors_and_duplicates():
    scenario, ids = world()
    assoc = ids.copy()
    assoc[[0, 4]] = [5, 7]  # two observations of landmarks 0 and 1 given to 5 and 7
    # An extra estimated landmark (row 12) taking the third sighting of landmark 2.
    lms = np.vstack([scenario.landmarks, scenario.landmarks[2] + 0.5])
    assoc[8] = 12
    m = evaluate(result_from(scenario.true_poses, lms, assoc), scenario)
    assert m["association_errors"] == 2
    assert m["landmarks_estimated"] == 13
    assert m["landmarks_matched"] == 12  # the duplicate of landmark 2 is not matched


def test_without_ids_matching_is_gated_hungarian():
    scenario, _ = world()
    scenario.observations[:, 3] = -1
    lms = scenario.landmarks + 0.01
    far = np.array([[500.0, 500.0]])
    res = result_from(
        scenario.true_poses, np.vstack([lms[::-1], far]), -np.ones(36, np.int64) - 100
    )
    m = evaluate(res, scenario)
    assert m["landmarks_matched"] == 12  # the far landmark is outside the gate
    assert m["map_rmse_m"] == pytest.approx(0.01 * np.sqrt(2), rel=1e-9)
    assert m["association_errors"] is None


def test_dead_reckoning_has_null_map_metrics(paper2):
    m = ramf.evaluate(ramf.run(paper2, "dr"), paper2)
    assert m["map_rmse_m"] is None and m["map_rmse_aligned_m"] is None
    assert m["association_errors"] is None
    assert m["landmarks_estimated"] == 0
    assert m["ate_rmse_m"] > 0 and m["nees_pose_mean"] > 0


def test_association_precision_recall_and_duplicates_by_hand():
    from ramf.metrics import association_quality

    from conftest import FakeResult, FakeScenario

    # Six readings of true landmarks 0, 0, 1, 1, 2 and one without an id. Estimates: map
    # landmark 10 takes both readings of 0, 11 and 12 split landmark 1 (a duplicate), and
    # the reading of 2 goes to 10 (wrong: 10's majority is 0); the id-less reading is unused.
    obs = np.array(
        [[1, 5, 0, 0], [2, 5, 0, 0], [1, 6, 0, 1], [2, 6, 0, 1], [3, 7, 0, 2], [3, 8, 0, -1]], float
    )
    result = FakeResult(
        poses=np.zeros((4, 3)),
        pose_covs=np.tile(np.eye(3), (4, 1, 1)),
        landmark_ids=np.array([10, 11, 12]),
        landmark_means=np.zeros((3, 2)),
        landmark_covs=np.tile(np.eye(2), (3, 1, 1)),
        associations=np.array([10, 10, 11, 12, 10, -1]),
    )
    scenario = FakeScenario(
        true_poses=np.zeros((4, 3)), landmarks=np.zeros((3, 2)), observations=obs
    )
    precision, recall, duplicates = association_quality(result, scenario)
    assert precision == pytest.approx(4 / 5)  # 5 associated readings with ids, 4 right
    assert recall == pytest.approx(4 / 5)  # 5 readings with ids
    assert duplicates == 1  # 11 and 12 are both landmark 1
    unlabelled = FakeScenario(true_poses=scenario.true_poses, landmarks=scenario.landmarks,
                              observations=np.column_stack([obs[:, :3], -np.ones(6)]))  # fmt: skip
    assert association_quality(result, unlabelled) == (None, None, None)


def test_a_duplicate_is_not_also_spurious_and_clutter_is():
    scenario, ids = world()
    # Row 12: a second estimate of landmark 2 (a duplicate); row 13: a landmark started by
    # readings without an id (clutter: spurious).
    lms = np.vstack([scenario.landmarks, scenario.landmarks[2] + 0.5, [[500.0, 500.0]]])
    assoc = ids.copy()
    assoc[8] = 12
    scenario.observations[35, 3] = -1  # a reading of nothing
    assoc[35] = 13
    m = evaluate(result_from(scenario.true_poses, lms, assoc), scenario)
    assert (m["landmarks_estimated"], m["landmarks_matched"]) == (14, 12)
    assert (m["landmarks_duplicate"], m["landmarks_spurious"]) == (1, 1)


def test_landmarks_closer_than_the_sensor_resolves_score_as_one():
    from conftest import FakeScenario

    # Two true landmarks 0.2 m apart (σ_pos = √(0.2² + (5 · 0.01)²) = 0.21 m at the 5 m
    # readings: 3.03 σ_pos = 0.62 m), a third 10 m away. Estimate 0 took readings of both
    # members of the pair (one is wrong per true id, none per group), estimate 2 the pair's
    # last reading: a landmark of its own per true id, a duplicate per group.
    truth = np.array([[5.0, 0.0], [5.0, 0.2], [15.0, 0.0]])
    obs = np.array([[1, 5, 0, 0], [2, 5, 0, 1], [3, 5, 0, 0], [4, 5, 0, 1], [5, 5, 0, 2]], float)
    s = FakeScenario(
        np.zeros((6, 3)), truth, obs, sensor=SimpleNamespace(sigma_range=0.2, sigma_bearing=0.01)
    )
    assert list(ramf.metrics.resolvable_groups(s)) == [0, 0, 1]
    r = result_from(np.zeros((6, 3)), truth[[0, 2, 0]], [0, 0, 0, 2, 1])
    m = evaluate(r, s)
    assert m["landmarks_resolvable"] == 2
    assert m["association_precision"] == pytest.approx(4 / 5)
    assert m["landmarks_duplicate"] == 0
    assert m["association_precision_resolvable"] == 1.0
    assert m["landmarks_duplicate_resolvable"] == 1
