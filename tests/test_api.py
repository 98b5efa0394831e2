"""The Python API of INTERFACE.md: scenarios as numpy arrays, run, evaluate, the step
interface, and clear errors on bad arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ramf
from ramf import _core


def test_paper_scenario_arrays(paper2):
    s = paper2
    assert s.name == "paper-sim2" and s.steps == 144
    assert s.landmarks.shape == (81, 2) and s.landmarks.dtype == np.float64
    assert s.true_poses.shape == (145, 3)
    assert s.controls.shape == (144, 3)
    obs = s.observations
    assert obs.shape[1] == 4 and obs.shape[0] > 144
    assert set(np.unique(obs[:, 0])) <= set(range(1, 145))
    # Ranges inside the sensor's [2, 25] m; bearings in (-π, π].
    assert obs[:, 1].min() > 1.0 and obs[:, 1].max() < 26.0
    assert np.all(np.abs(obs[:, 2]) <= math.pi)
    assert s.motion.kind == "paper_step"
    assert s.motion.control_sigmas[0] == 1.0
    assert s.motion.control_sigmas[1] == pytest.approx(math.radians(10))
    assert s.sensor.max_range == 25.0 and s.sensor.min_range == 2.0


def test_same_seed_same_scenario():
    a, b = ramf.paper_scenario(1, 7), ramf.paper_scenario(1, 7)
    assert np.array_equal(a.controls, b.controls)
    assert np.array_equal(a.observations, b.observations)
    assert not np.array_equal(a.controls, ramf.paper_scenario(1, 8).controls)


def test_run_result_arrays(paper2):
    r = ramf.run(paper2, "dr")
    assert r.estimator == "dr"
    assert r.poses.shape == (145, 3) and r.pose_covs.shape == (145, 3, 3)
    assert np.array_equal(r.poses[0], paper2.true_poses[0])
    assert r.associations.shape == (len(paper2.observations),)
    assert np.all(r.associations == -1)
    assert r.landmark_means.shape == (0, 2) and r.landmark_covs.shape == (0, 2, 2)
    assert r.step_seconds.shape == (144,)
    # Covariances symmetric PSD; with 2-dof step noise P₁ has rank 2 and P₂ on full rank.
    assert np.allclose(r.pose_covs, np.transpose(r.pose_covs, (0, 2, 1)))
    eig = np.linalg.eigvalsh(r.pose_covs)
    assert np.all(eig >= -1e-12)
    assert np.sum(eig[1] > 1e-12) == 2
    assert np.all(eig[2:, 0] > 0)


def test_step_interface_equals_batch_run(paper2):
    s = paper2
    f = ramf.Filter("dr", s.motion, s.sensor, s.initial_pose)
    obs = s.observations
    for k, u in enumerate(s.controls, start=1):
        f.predict(u)
        assoc = f.update(obs[obs[:, 0] == k][:, 1:3])
        assert np.all(assoc == -1)
    batch = ramf.run(s, "dr")
    mean, cov = f.pose()
    assert np.allclose(mean, batch.poses[-1], atol=1e-12)
    assert np.allclose(cov, batch.pose_covs[-1], atol=1e-12)
    est = f.estimate()
    assert est["pose_cov"].shape == (3, 3) and est["landmark_means"].shape == (0, 2)


def test_from_arrays_round_trip(paper2):
    s = paper2
    copy = ramf.Scenario.from_arrays(
        "copy",
        s.initial_pose,
        s.controls,
        s.observations,
        s.motion,
        s.sensor,
        landmarks=s.landmarks,
        true_poses=s.true_poses,
    )
    assert np.array_equal(copy.observations, s.observations)
    assert np.array_equal(ramf.run(copy, "dr").poses, ramf.run(s, "dr").poses)
    # Without ground truth only x₀ is known, and the metrics say so with None.
    bare = ramf.Scenario.from_arrays(
        "bare", s.initial_pose, s.controls, s.observations, s.motion, s.sensor
    )
    m = ramf.evaluate(ramf.run(bare, "dr"), bare)
    assert m["ate_rmse_m"] is None and m["nees_pose_mean"] is None


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda s: ramf.run(s, "nope"), "unknown estimator 'nope'"),
        (lambda s: ramf.run(s, "dr", particles=0), "particles"),
        (
            lambda s: ramf.Scenario.from_arrays(
                "x", [0, 0, 0], np.zeros((3, 2)), np.zeros((0, 4)), s.motion, s.sensor
            ),
            "expected an (n, 3) array",
        ),
        (
            lambda s: ramf.Scenario.from_arrays(
                "x", [0, 0, 0], np.full((3, 3), np.nan), np.zeros((0, 4)), s.motion, s.sensor
            ),
            "NaN",
        ),
        (
            lambda s: ramf.Scenario.from_arrays(
                "x", [0, 0, 0], np.zeros((3, 3)), np.array([[4.0, 1, 0, -1]]), s.motion, s.sensor
            ),
            "step 4 is not an integer in 0..=3",
        ),
        (
            lambda s: ramf.Scenario.from_arrays(
                "x",
                [0, 0, 0],
                np.zeros((3, 3)),
                np.array([[1.0, 1, 0, 99]]),
                s.motion,
                s.sensor,
                landmarks=np.zeros((2, 2)),
            ),
            "landmark id 99",
        ),
        (
            lambda s: ramf.Scenario.from_arrays(
                "x", [0, 0, 0], np.zeros((0, 3)), np.zeros((0, 4)), s.motion, s.sensor
            ),
            "no steps",
        ),
        (lambda s: ramf.MotionModel.paper_step(-1.0, 0.1), "sigma_distance"),
        (
            lambda s: ramf.RangeBearingSensor(
                max_range=5, min_range=6, sigma_range=0.1, sigma_bearing=0.1
            ),
            "min_range",
        ),
        (lambda s: ramf.paper_world(3), "sim"),
        (lambda s: ramf.paper_world(-1), "sim"),
        (lambda s: ramf.paper_scenario(2**40), "sim"),
        (
            lambda s: ramf.Filter("dr", s.motion, s.sensor, s.initial_pose).predict(
                [math.nan, 0, 0]
            ),
            "control",
        ),
        (
            lambda s: ramf.Filter("dr", s.motion, s.sensor, s.initial_pose).update(
                np.zeros((2, 5))
            ),
            "(m, 2) or (m, 3)",
        ),
    ],
)
def test_bad_input_raises_input_error(paper2, call, message):
    with pytest.raises(ramf.InputError, match=None) as info:
        call(paper2)
    assert message in str(info.value)
    assert isinstance(info.value, ValueError)


def test_the_estimators_refuse_a_sensor_without_noise_and_dead_reckoning_runs(paper2):
    # A simulation may read without noise; an estimator weighs each reading by its noise
    # covariance, which must then be positive definite: a clear error before the first
    # step, not a failed factorization at some step.
    from ramf.scenarios import replaced

    for key in ("sigma_range", "sigma_bearing"):
        s = replaced(paper2, sensor=paper2.sensor.replace(**{key: 0.0}))
        assert len(ramf.run(s, "dr").poses) == s.steps + 1
        for name in ("ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper"):
            with pytest.raises(ramf.InputError, match=key):
                ramf.run(s, name, particles=10)


def test_models_are_reachable_from_python():
    m = ramf.MotionModel.unicycle(0.1, 0.01)
    # A quarter circle of radius 2: v = 1, ω = 0.5, Δt = π.
    x = m.apply([0, 0, 0], [1.0, 0.5, math.pi])
    assert np.allclose(x, [2.0, 2.0, math.pi / 2])
    j_x, j_u = m.jacobians([0, 0, 0], [1.0, 0.5, 1.0])
    assert j_x.shape == (3, 3) and j_u.shape == (3, 3)
    sensor = ramf.RangeBearingSensor(max_range=10, sigma_range=0.1, sigma_bearing=0.01)
    z = sensor.predict([1, 1, math.pi / 2], [1, 4])
    assert np.allclose(z, [3.0, 0.0])
    assert np.allclose(sensor.inverse([1, 1, math.pi / 2], z), [1, 4])
    assert "dr" in ramf.estimators()
    assert _core.__version__ == ramf.__version__


def test_in_view_is_the_sensors_range_and_field_of_view_from_its_mount():
    # Mounted 1 m ahead, looking left: from the origin it sits at (1, 0) facing +y.
    mounted = {"max_range": 5, "min_range": 1, "field_of_view": math.pi, "sigma_range": 0.1}
    mounted |= {"sigma_bearing": 0.01, "offset": [1.0, 0.0, math.pi / 2]}
    sensor = ramf.RangeBearingSensor(**mounted)
    landmarks = [[1, 3], [1, -3], [1, 0.5], [1, 6], [4, 0], [1, 5]]
    # ahead; behind; too near; too far; at the view's right edge; at max range
    view = sensor.in_view([[0, 0, 0], [0, 0, math.pi]], landmarks)
    assert view.dtype == bool and view.shape == (2, 6)
    assert view[0].tolist() == [True, False, False, False, True, True]
    # Turned around, the sensor sits at (-1, 0) facing -y: (1, -3) ahead, (4, 0) 5 m off at
    # its left edge.
    assert view[1].tolist() == [False, True, False, False, True, False]
    with pytest.raises(ValueError, match="poses: expected an \\(n, 3\\) array"):
        sensor.in_view([[0, 0]], landmarks)
    # Trunks of 0.2 m: from the first pose (1, 5) lies behind (1, 3), hidden; so do both
    # behind the trunk at (1, 0.5), too near to be read but not to hide.
    trunks = ramf.RangeBearingSensor(**mounted, landmark_radius=0.2)
    hidden = trunks.in_view([[0, 0, 0], [0, 0, math.pi]], landmarks)
    assert hidden[0].tolist() == [False, False, False, False, True, False]
    assert hidden[1].tolist() == view[1].tolist()
    three = trunks.in_view([[0, 0, 0]], [[1, 3], [1, 5], [4, 0]])
    assert three.tolist() == [[True, False, True]]


def test_sensor_replace_changes_what_it_is_given_and_keeps_the_rest():
    base = {"max_range": 5.0, "min_range": 1.0, "field_of_view": math.pi, "sigma_range": 0.1}
    base |= {"sigma_bearing": 0.01, "beam_resolution": 0.002, "offset": (1.0, 0.5, 0.25)}
    base |= {"detection_probability": 0.9, "clutter_rate": 2.0, "landmark_radius": 0.2}
    sensor = ramf.RangeBearingSensor(**base, huber_threshold=1.856)
    other = {"max_range": 8.0, "min_range": 0.5, "field_of_view": 2.0, "sigma_range": 0.3}
    other |= {"sigma_bearing": 0.02, "beam_resolution": 0.01, "offset": (0.0, -1.0, 0.0)}
    other |= {"detection_probability": 0.5, "clutter_rate": 0.0, "landmark_radius": 0.0}

    def fields(s: ramf.RangeBearingSensor) -> dict:
        return {k: tuple(getattr(s, k)) if k == "offset" else getattr(s, k) for k in base}

    assert fields(sensor) == base
    for key, value in other.items():
        changed = sensor.replace(**{key: value})
        assert fields(changed) == base | {key: value}, key
        assert changed.huber_threshold == 1.856
    assert sensor.with_huber_threshold(None).huber_threshold is None
    with pytest.raises(ramf.InputError, match="landmark_radius"):
        sensor.replace(landmark_radius=-1.0)
    with pytest.raises(ramf.InputError, match="min_range"):
        sensor.replace(min_range=6.0)


def test_every_array_valued_result_is_numpy(paper2):
    # INTERFACE.md: "ramf.Filter.pose() and every array-valued result are numpy arrays".
    m, s = paper2.motion, paper2.sensor
    x0 = paper2.initial_pose
    values = [m.control_sigmas, m.apply(x0, [5.0, 0.1, 0.0]), *m.jacobians(x0, [5.0, 0.1, 0.0])]
    values += [s.offset, s.predict(x0, [10.0, 5.0]), s.inverse(x0, [10.0, 0.3]), x0]
    values += [paper2.landmarks, paper2.true_poses, paper2.controls, paper2.observations]
    f = ramf.Filter("ukf", m, s, x0)
    values += [*f.pose(), *f.estimate().values(), f.update(np.array([[10.0, 0.3]]))]
    r = ramf.run(paper2, "ukf")
    values += [r.poses, r.pose_covs, r.landmark_ids, r.landmark_means, r.landmark_covs]
    values += [r.associations, r.step_seconds]
    assert all(isinstance(v, np.ndarray) for v in values), [type(v) for v in values]


# --- the typed estimator classes --------------------------------------------------------


def test_every_estimator_has_one_typed_class_with_the_cores_options():
    import typing

    from ramf import filters

    assert set(filters.CLASSES) == set(ramf.estimators())
    assert all(getattr(ramf, c.__name__) is c for c in filters.CLASSES.values())
    # the typed keys are the core's keys, and each choice the core's choices
    assert set(filters.EstimatorOptions.__annotations__) == set(ramf.option_defaults())
    assert set(filters.RamfSettings.__annotations__) == set(ramf.ramf_defaults())
    hints = {
        **{("", k): v for k, v in typing.get_type_hints(filters.EstimatorOptions).items()},
        **{("ramf", k): v for k, v in typing.get_type_hints(filters.RamfSettings).items()},
    }
    for (scope, key), hint in hints.items():
        if typing.get_origin(hint) is not typing.Literal:
            continue
        options = {"ramf_options": {key: "nope"}} if scope else {key: "nope"}
        with pytest.raises(ramf.InputError) as info:
            ramf.runner.check_options("ramf", **options)
        choices = str(info.value).rsplit("is not one of ", 1)[1].split(", ")
        assert set(typing.get_args(hint)) == set(choices), key
    assert "gate_probability (default 0.99)" in ramf.EKFSLAM.__doc__


def test_a_typed_estimator_runs_and_steps_as_run_and_filter_do(paper2):
    s = paper2
    options = {"seed": 3, "particles": 30, "association": "jcbb"}
    settings = {"fusion_model": "distances"}
    batch = ramf.run(s, "ramf", ramf_options=settings, **options)
    typed = ramf.RAMF(ramf_options=settings, **options)
    np.testing.assert_array_equal(typed.run(s).poses, batch.poses)
    assert typed.options["association"] == "jcbb" and typed.options["constellation"] is True
    assert typed.settings["fusion_model"] == "distances" and typed.settings["fusion"] == "loop"
    for cls in (ramf.UKFSLAM, ramf.FastSLAM2):
        f = cls.for_scenario(s, seed=3, particles=30)
        obs = s.observations
        for k, u in enumerate(s.controls, start=1):
            f.predict(u)
            f.update(obs[obs[:, 0] == k][:, 1:3])
        whole = cls(seed=3, particles=30).run(s)
        np.testing.assert_array_equal(f.pose()[0], whole.poses[-1])
        np.testing.assert_array_equal(f.estimate()["landmark_means"], whole.landmark_means)


def test_a_typed_estimator_refuses_what_it_cannot_do(paper2):
    with pytest.raises(ramf.InputError, match="unknown key 'particle'"):
        ramf.FastSLAM1(particle=10)
    with pytest.raises(ramf.InputError, match="ramf_options: fusion"):
        ramf.RAMF(ramf_options={"fusion": "sometimes"})
    with pytest.raises(ramf.InputError, match="without a motion model and a sensor"):
        ramf.EKFSLAM().predict([1.0, 0.0, 1.0])
    with pytest.raises(ramf.InputError, match="both motion and sensor"):
        ramf.EKFSLAM(paper2.motion)
