"""Edge cases every estimator must survive: bearings at ±π, a landmark behind the robot,
a pose on the wrap boundary, huge innovations, degenerate readings refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ramf

SLAM = [e for e in ramf.estimators() if e != "dr"]


def filter_at(name: str, theta: float = 0.0, **options) -> ramf.Filter:
    s = ramf.paper_scenario(1, 1)
    return ramf.Filter(name, s.motion, s.sensor, [0.0, 0.0, theta], particles=50, **options)


def finite(f: ramf.Filter) -> bool:
    mean, cov = f.pose()
    e = f.estimate()
    return bool(
        np.all(np.isfinite(mean))
        and np.all(np.isfinite(cov))
        and np.all(np.isfinite(e["landmark_means"]))
        and np.all(np.isfinite(e["landmark_covs"]))
    )


@pytest.mark.parametrize("name", SLAM)
def test_a_landmark_behind_is_the_same_at_plus_and_minus_pi(name):
    # Straight behind the robot the bearing is π; a reading a hair to the other side is
    # -π + ε. The residual is wrapped, so both are the same landmark, not two.
    f = filter_at(name)
    first = f.update(np.array([[10.0, math.pi]]))
    f.predict([0.01, 0.0, 0.0])
    second = f.update(np.array([[10.01, -math.pi + 1e-9]]))
    assert second[0] == first[0]
    assert finite(f)


@pytest.mark.parametrize("name", SLAM)
def test_a_pose_on_the_wrap_boundary(name):
    # Starting at θ = π and at θ = -π is the same pose: the same estimates follow.
    runs = []
    for theta in (math.pi, -math.pi):
        f = filter_at(name, theta)
        for k in range(5):
            f.predict([1.0, 0.02, 0.0])
            f.update(np.array([[12.0 - k, 0.5], [8.0 + k, -2.0]]))
        runs.append(f.pose()[0])
    assert np.allclose(runs[0][:2], runs[1][:2], atol=1e-6)
    assert abs(ramf.metrics.wrap_angle(np.array(runs[0][2] - runs[1][2]))) < 1e-6


@pytest.mark.parametrize("name", SLAM)
def test_huge_innovations_stay_finite(name):
    f = filter_at(name)
    f.update(np.array([[10.0, 0.2]]))
    for _ in range(3):
        f.predict([1.0, 0.0, 0.0])
        f.update(np.array([[1e6, 0.2], [10.0, 3.0], [5.0, -3.1]]))
    assert finite(f)


@pytest.mark.parametrize(
    ("scan", "message"),
    [
        (np.array([[0.0, 0.3]]), "finite range > 0"),
        (np.array([[-1.0, 0.3]]), "finite range > 0"),
        (np.array([[np.nan, 0.3]]), "NaN"),
        (np.array([[5.0, np.inf]]), "NaN"),
        (np.array([[5.0, 0.1, 3.0], [6.0, 0.2, 3.0]]), "appears twice"),
    ],
)
def test_degenerate_scans_are_refused(scan, message):
    f = filter_at("ekf", known_correspondences=True)
    with pytest.raises(ramf.InputError, match=message):
        f.update(scan)


def test_recorded_scenarios_are_checked_the_same_way():
    s = ramf.paper_scenario(1, 1)
    obs = s.observations.copy()
    obs[1, 3] = obs[0, 3]
    obs[1, 0] = obs[0, 0]
    with pytest.raises(ramf.ScenarioError, match="appears twice"):
        ramf.Scenario.from_arrays("dup", s.initial_pose, s.controls, obs, s.motion, s.sensor)


def test_errors_form_one_hierarchy():
    assert issubclass(ramf.ScenarioError, ramf.InputError)
    assert issubclass(ramf.InputError, ValueError)
    assert issubclass(ramf.InternalError, RuntimeError)
    assert all(
        issubclass(e, ramf.RamfError)
        for e in (ramf.InputError, ramf.NumericalError, ramf.InternalError)
    )


def test_same_seed_same_bits_across_processes():
    # Two fresh interpreters, every estimator, one seed: identical outputs to the bit.
    import hashlib
    import subprocess
    import sys

    code = (
        "import hashlib, ramf\n"
        "h = hashlib.sha256()\n"
        "s = ramf.paper_scenario(2, 4)\n"
        "for e in ramf.estimators():\n"
        "    r = ramf.run(s, e, seed=7, particles=50)\n"
        "    for a in (r.poses, r.pose_covs, r.landmark_means, r.landmark_covs, r.associations):\n"
        "        h.update(a.tobytes())\n"
        "print(h.hexdigest())\n"
    )
    digests = {
        subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            env={**__import__("os").environ, "RAYON_NUM_THREADS": n},
        ).stdout.strip()
        for n in ("1", "2")
    }
    assert len(digests) == 1 and len(hashlib.sha256().hexdigest()) == len(digests.pop())
