"""Scenario files: a valid file simulates as written; each kind of bad file is refused with
a message naming the file, the key and the problem."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import ramf
from ramf.errors import ScenarioError

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

VALID = """
name = "ring"
[landmarks]
grid = { x = [-40, 40], y = [-40, 40], spacing = 20 }
[path]
kind = "circle"
radius = 30
step_length = 2
laps = 1
[motion]
model = "paper_step"
sigma_distance = 0.1
sigma_turn_deg = 1
[sensor]
max_range = 20
min_range = 1
beam_resolution_deg = 1
sigma_range = 0.2
sigma_bearing_deg = 1
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "world.toml"
    p.write_text(text)
    return p


def test_valid_file_simulates_as_written(tmp_path):
    s = ramf.load_scenario(write(tmp_path, VALID), seed=2)
    assert s.name == "ring"
    assert s.landmarks.shape == (25, 2)
    # A circle of radius 30 in 2 m chords: turn 2 asin(1/30) per step, 2π/turn steps a lap.
    turn = 2 * math.asin(1 / 30)
    assert s.steps == round(2 * math.pi / turn)
    assert np.allclose(np.linalg.norm(s.true_poses[:, :2], axis=1), 30)
    assert s.sensor.sigma_bearing == pytest.approx(math.radians(1))
    assert s.motion.control_sigmas[1] == pytest.approx(math.radians(1))


def test_steps_override_repeats_the_path(tmp_path):
    s = ramf.load_scenario(write(tmp_path, VALID.replace('name = "ring"', "steps = 200")))
    assert s.steps == 200 and s.name == "world"


@pytest.mark.parametrize("example", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_examples_load(example):
    s = ramf.load_scenario(example, seed=0)
    assert s.steps > 0 and len(s.observations) > 0


@pytest.mark.parametrize(
    ("edit", "key", "problem"),
    [
        (("radius = 30", "radius = 30\ncolour = 1"), "[path] colour", "unknown key"),
        (
            ("sigma_distance = 0.1", "sigma_distance = -0.1"),
            "[motion] sigma_distance",
            "must be >= 0",
        ),
        (('name = "ring"', "steps = 0"), "steps", "must be > 0"),
        (("max_range = 20", 'max_range = "far"'), "[sensor] max_range", "expected a number"),
        (("laps = 1", "laps = true"), "[path] laps", "expected a number"),
        (('model = "paper_step"', 'model = "teleport"'), "[motion] model", "must be one of"),
        (("sigma_range = 0.2\n", ""), "[sensor] sigma_range", "missing required key"),
        (("min_range = 1", "min_range = 30"), "[sensor] min_range", "must be below max_range"),
        (("step_length = 2", "step_length = 100"), "[path] step_length", "diameter"),
        (("spacing = 20", "spacing = 0"), "[landmarks] grid.spacing", "must be > 0"),
        (("[sensor]", "[sensors]"), "[sensors]", "unknown table"),
        (("sigma_turn_deg = 1", "sigma_turn_deg = nan"), "[motion] sigma_turn_deg", "finite"),
    ],
)
def test_bad_files_name_file_and_key(tmp_path, edit, key, problem):
    old, new = edit
    assert old in VALID
    path = write(tmp_path, VALID.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        ramf.load_scenario(path)
    message = str(info.value)
    assert str(path) in message and key in message and problem in message, message
    assert info.value.key == key


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read file"):
        ramf.load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        ramf.load_scenario(write(tmp_path, "[path\nkind = 1"))
    with pytest.raises(ScenarioError, match="missing required table"):
        ramf.load_scenario(write(tmp_path, 'name = "x"'))
    both = VALID.replace("grid =", "points = [[0, 0]]\ngrid =")
    with pytest.raises(ScenarioError, match="exactly one of 'points' or 'grid'"):
        ramf.load_scenario(write(tmp_path, both))


def test_the_key_reference_is_current():
    # docs/scenarios.md is generated from the schema; regenerate it with the command it names.
    page = (Path(__file__).resolve().parent.parent / "docs" / "scenarios.md").read_text()
    assert page == ramf.scenarios.reference()
    for key in ("sigma_velocity", "wheelbase", "max_turn_deg", "dt", "offset"):
        assert f"| `{key}` |" in page


def test_missed_detections_and_clutter_from_the_file(tmp_path):
    text = VALID.replace(
        "sigma_bearing_deg = 1",
        "sigma_bearing_deg = 1\ndetection_probability = 0.8\nclutter_rate = 2",
    )
    s = ramf.load_scenario(write(tmp_path, text), seed=1)
    assert s.sensor.detection_probability == 0.8 and s.sensor.clutter_rate == 2
    ids = s.observations[:, 3]
    assert (ids < 0).sum() > 0 and (ids >= 0).sum() > 0
    clean = ramf.load_scenario(write(tmp_path, VALID), seed=1)
    assert (clean.observations[:, 3] >= 0).all()
    for edit, message in [("detection_probability = 1.5", "(0, 1]"), ("clutter_rate = -1", ">= 0")]:
        bad = VALID.replace("sigma_bearing_deg = 1", f"sigma_bearing_deg = 1\n{edit}")
        with pytest.raises(
            ScenarioError, match=message.replace("(", r"\(").replace("]", r"\]")
        ) as e:
            ramf.load_scenario(write(tmp_path, bad))
        assert e.value.key == f"[sensor] {edit.split()[0]}"


def test_a_huber_threshold_from_the_file_reaches_the_estimators_not_the_data(tmp_path):
    text = VALID.replace("sigma_bearing_deg = 1", "sigma_bearing_deg = 1\nhuber_threshold = 1.856")
    robust = ramf.load_scenario(write(tmp_path, text), seed=2)
    plain = ramf.load_scenario(write(tmp_path, VALID), seed=2)
    assert robust.sensor.huber_threshold == 1.856 and plain.sensor.huber_threshold is None
    np.testing.assert_array_equal(robust.observations, plain.observations)
    a, b = (ramf.run(s, "ekf", known_correspondences=True).poses for s in (robust, plain))
    assert not np.array_equal(a, b)  # some reading lies beyond k = 1.856 (18 % of them)
    bad = VALID.replace("sigma_bearing_deg = 1", "sigma_bearing_deg = 1\nhuber_threshold = 0")
    with pytest.raises(ScenarioError, match="> 0") as e:
        ramf.load_scenario(write(tmp_path, bad))
    assert e.value.key == "[sensor] huber_threshold"


def test_landmarks_of_a_radius_hide_what_lies_behind_them(tmp_path):
    # Trunks of 1 m on a 10 m grid: from the ring, a tree 5-20 m away often stands within
    # another's shadow, asin(1 / r) of bearing either side of a nearer one.
    dense = VALID.replace("spacing = 20", "spacing = 10")
    trunks = dense.replace("sigma_bearing_deg = 1", "sigma_bearing_deg = 1\nlandmark_radius = 1.0")
    points = ramf.load_scenario(write(tmp_path, dense), seed=4)
    s = ramf.load_scenario(write(tmp_path, trunks), seed=4)
    assert s.sensor.landmark_radius == 1.0 and points.sensor.landmark_radius == 0.0

    def hidden_from_truth(step: int) -> tuple[np.ndarray, np.ndarray]:
        x = s.true_poses[step]
        d = s.landmarks - x[:2]
        r = np.hypot(d[:, 0], d[:, 1])
        b = np.arctan2(d[:, 1], d[:, 0]) - x[2]
        shadow = np.arcsin(np.minimum(1.0, 1.0 / r))
        gap = np.abs(np.angle(np.exp(1j * (b[None, :] - b[:, None]))))  # [i, j]
        hidden = ((r[:, None] < r[None, :]) & (gap < shadow[:, None])).any(axis=0)
        return hidden, (r >= 1) & (r <= 20)

    read = {(int(k), int(j)) for k, j in s.observations[:, [0, 3]]}
    expected, occluded = set(), 0
    for step in range(1, s.steps + 1):
        hidden, in_view = hidden_from_truth(step)
        expected |= {(step, int(j)) for j in np.flatnonzero(in_view & ~hidden)}
        occluded += int(np.sum(in_view & hidden))
    assert occluded > 50, occluded  # the world has something to hide
    assert read == expected  # P_D = 1: every landmark in view and not hidden, no other
    assert len(points.observations) == len(s.observations) + occluded


def test_a_scan_at_the_start_from_the_file(tmp_path):
    plain = ramf.load_scenario(write(tmp_path, VALID), seed=3)
    observed = ramf.load_scenario(write(tmp_path, "scan_at_start = true\n" + VALID), seed=3)
    x0 = observed.true_poses[0, :2]
    distance = np.linalg.norm(observed.landmarks - x0, axis=1)
    at_start = observed.observations[observed.observations[:, 0] == 0]
    in_range = np.flatnonzero((distance >= 1) & (distance <= 20))
    assert sorted(at_start[:, 3].astype(int)) == list(in_range)
    # The steps after it are the same run's, bit for bit (the start scan has its own streams).
    assert np.array_equal(observed.controls, plain.controls)
    assert np.array_equal(observed.observations[len(at_start) :], plain.observations)
    # A run associates the start scan too, in the observations' order.
    r = ramf.run(observed, "ekf", known_correspondences=True)
    assert len(r.associations) == len(observed.observations)
    assert (r.associations[: len(at_start)] >= 0).all()
    assert ramf.evaluate(r, observed)["association_errors"] == 0
    # Recorded data give the start scan as step 0.
    again = ramf.Scenario.from_arrays(
        "again",
        observed.initial_pose,
        observed.controls,
        observed.observations,
        observed.motion,
        observed.sensor,
        observed.landmarks,
        observed.true_poses,
    )
    assert np.array_equal(again.observations, observed.observations)
    with pytest.raises(ScenarioError, match="scan_at_start.*true or false"):
        ramf.load_scenario(write(tmp_path, "scan_at_start = 1\n" + VALID))


def test_a_scan_at_the_start_makes_the_paper_sim2_filters_consistent():
    """The paper's runs never scan at x₀ (z₁ … z_T), so Sim II's first 10° heading step is
    never observed and UKF/EKF-SLAM end far from consistent even with the ids given
    (docs/results.md). With the start observed, a consistent filter's pose NEES is χ²₃:
    the median of per-run median NEES above its 99% quantile (11.34) would be gross
    inconsistency; without the start scan the same runs are above it."""
    bound = 11.34  # χ²₃(0.99)
    world = ramf.paper_world(2)
    for name in ("ekf", "ukf"):
        medians = {False: [], True: []}
        for observed in (False, True):
            for seed in range(10):
                s = world.replace(scan_at_start=observed).simulate(seed)
                r = ramf.run(s, name, known_correspondences=True)
                medians[observed].append(ramf.evaluate(r, s)["nees_pose_median"])
        assert np.median(medians[True]) < bound, (name, medians[True])
        assert np.median(medians[False]) > bound, (name, medians[False])


def test_the_suite_lists_every_world_file():
    # suite_worlds() reads the sweep's own list (sweeps/suite.toml): a world file added to
    # sweeps/suite/ but not listed would silently leave the suite, its tests and experiments.
    from importlib import resources

    from ramf.scenarios import suite_worlds

    folder = resources.files("ramf") / "sweeps" / "suite"
    files = sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )
    worlds = suite_worlds()
    assert sorted(worlds) == files
    assert all(w.simulate(0).steps > 0 for w in worlds.values())


def test_a_replaced_scenario_keeps_every_field_it_is_not_given():
    s = ramf.paper_scenario(1, seed=3)
    robust = s.sensor.with_huber_threshold(1.856)
    r = ramf.scenarios.replaced(s, sensor=robust, name="variant")
    assert r.name == "variant" and r.sensor.huber_threshold == 1.856
    for field in ("initial_pose", "controls", "observations", "landmarks", "true_poses"):
        np.testing.assert_array_equal(getattr(r, field), getattr(s, field))
    with pytest.raises(ramf.InputError, match="no scenario field speed"):
        ramf.scenarios.replaced(s, speed=1.0)
