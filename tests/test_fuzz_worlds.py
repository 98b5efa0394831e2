"""Fuzzing the estimators on valid worlds (hypothesis): whatever the layout, path, noise,
view, missed detections and clutter, every estimator with every association either runs
to a finite result or stops with a ramf error that names its step — never a crash, a
panic caught as InternalError, or NaN.

CI runs a short budget; for a long run:
    RAMF_FUZZ_EXAMPLES=2000 pytest tests/test_fuzz_worlds.py
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ramf
from ramf.errors import InternalError, RamfError

EXAMPLES = max(1, int(os.environ.get("RAMF_FUZZ_EXAMPLES", "300")) // 30)
ESTIMATORS = ("dr", "ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper")
ASSOCIATIONS = (
    {"known_correspondences": True},
    {"association": "ml"},
    {"association": "jcbb"},
    {"association": "jcbb", "constellation": True},
)

coordinate = st.floats(-60, 60).map(lambda v: round(v, 3))
point = st.lists(coordinate, min_size=2, max_size=2)
landmarks = st.lists(point, min_size=1, max_size=40)
# Some layouts hold a landmark twice: two true landmarks at one place.
landmarks = landmarks | landmarks.map(lambda pts: pts + pts[:1])
circle = st.fixed_dictionaries(
    {
        "kind": st.just("circle"),
        "radius": st.sampled_from([1.0, 5.0, 20.0]),
        "step_length": st.sampled_from([0.3, 1.0, 1.9]),
        "laps": st.sampled_from([0.5, 1.0, 2.0]),
    }
)
waypoints = st.fixed_dictionaries(
    {
        "kind": st.just("waypoints"),
        "points": st.lists(point, min_size=2, max_size=4),
        "step_length": st.sampled_from([0.5, 2.0]),
        "max_turn_deg": st.sampled_from([5.0, 30.0, 90.0]),
    }
)
motion = st.one_of(
    st.fixed_dictionaries(
        {
            "model": st.just("odometry"),
            "sigma_rotation_deg": st.sampled_from([0.01, 1.0, 10.0, 30.0]),
            "sigma_translation": st.sampled_from([0.001, 0.1, 1.0]),
        }
    ),
    st.fixed_dictionaries(
        {
            "model": st.just("unicycle"),
            "sigma_velocity": st.sampled_from([0.001, 0.05, 0.5]),
            "sigma_angular_velocity_deg": st.sampled_from([0.01, 1.0, 10.0]),
        }
    ),
)
sensor = st.fixed_dictionaries(
    {
        "max_range": st.sampled_from([2.0, 10.0, 30.0]),
        "min_range": st.sampled_from([0.0, 0.5]),
        "field_of_view_deg": st.sampled_from([10.0, 90.0, 180.0, 360.0]),
        "sigma_range": st.sampled_from([0.001, 0.1, 1.0]),
        "sigma_bearing_deg": st.sampled_from([0.01, 1.0, 10.0]),
        "detection_probability": st.sampled_from([0.3, 0.9, 1.0]),
        "clutter_rate": st.sampled_from([0.0, 0.5, 2.0]),
    }
)


def scenario_file(landmarks, path, motion, sensor, steps) -> str:
    def table(name: str, body: dict) -> str:
        return f"[{name}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in body.items())

    return (
        f'name = "fuzz"\nsteps = {steps}\n'
        + table("landmarks", {"points": landmarks})
        + table("path", path)
        + table("motion", motion)
        + table("sensor", sensor)
    )


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    landmarks=landmarks,
    path=circle | waypoints,
    motion=motion,
    sensor=sensor,
    steps=st.integers(1, 40),
    seed=st.integers(0, 2**16),
)
def test_every_estimator_runs_or_says_where_it_stopped(
    tmp_path, landmarks, path, motion, sensor, steps, seed
):
    file = tmp_path / "world.toml"
    file.write_text(scenario_file(landmarks, path, motion, sensor, steps))
    s = ramf.load_scenario(file, seed=seed)  # a valid world: loading must not fail
    for estimator in ESTIMATORS:
        for association in ASSOCIATIONS[: 1 if estimator == "dr" else None]:
            try:
                r = ramf.run(s, estimator, seed=seed, particles=20, **association)
            except InternalError:
                raise
            except RamfError as e:
                assert str(e).startswith("step "), f"{estimator} {association}: {e}"
                continue
            assert np.all(np.isfinite(r.poses)), (estimator, association)
            assert np.all(np.isfinite(r.landmark_means)), (estimator, association)
            metrics = ramf.evaluate(r, s)
            bad = [k for k, v in metrics.items() if isinstance(v, float) and not math.isfinite(v)]
            assert not bad, (estimator, association, bad)
