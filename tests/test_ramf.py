"""RAMF against the baselines over 20 seeds of the paper's Sim II (360°, 200 particles,
known correspondences, as RAMF.md §9 measured). The bounds are the issue's: reachable,
as §9's second pass showed, not tuned to this code's output."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from scipy import stats

import ramf
from ramf.scenarios import suite_worlds

SEEDS = range(20)


@pytest.fixture(scope="module")
def sim2():
    runs: dict[str, list[dict]] = {}
    for seed in SEEDS:
        s = ramf.paper_scenario(2, seed)
        for name, opts in [
            ("ukf", None),
            ("fastslam1", None),
            ("ramf", None),
            ("ramf-paper", None),
            ("ramf-unfused", {"fusion": "never"}),
        ]:
            estimator = "ramf" if name == "ramf-unfused" else name
            r = ramf.run(s, estimator, seed=seed, known_correspondences=True, ramf_options=opts)
            runs.setdefault(name, []).append(ramf.evaluate(r, s))
    return runs


def mean(runs, key):
    return statistics.fmean(m[key] for m in runs)


def paper_scenario_180(sim: int, seed: int) -> ramf.Scenario:
    """The paper's world simulated with a 180° sensor (otherwise the paper's sensor)."""
    world = ramf.paper_world(sim)
    return world.replace(sensor=world.sensor.replace(field_of_view=math.pi)).simulate(seed)


def test_ramf_localizes_at_least_as_well_as_ukf_slam_and_better_than_fastslam(sim2):
    assert mean(sim2["ramf"], "ate_rmse_m") <= mean(sim2["ukf"], "ate_rmse_m")
    assert mean(sim2["ramf"], "ate_rmse_m") < mean(sim2["fastslam1"], "ate_rmse_m")


def test_ramf_map_between_fastslam_and_ukf_slam(sim2):
    ramf_map = mean(sim2["ramf"], "map_rmse_aligned_m")
    assert ramf_map < mean(sim2["fastslam1"], "map_rmse_aligned_m")
    assert ramf_map <= 2.5 * mean(sim2["ukf"], "map_rmse_aligned_m")


def test_ramf_does_not_diverge_with_a_180_degree_sensor():
    # The RAMF issue's divergence: mean ATE over 2× UKF-SLAM's. At 180° the landmarks in
    # view are mostly new; a pose floor taken from them raised P every step and `ramf` ran
    # to 3× UKF-SLAM's ATE (docs/ramf.md; the floor is off by default since session 9).
    # Sim II, known ids, 20 seeds.
    ate: dict[str, list[float]] = {}
    for seed in SEEDS:
        s = paper_scenario_180(2, seed)
        for name in ("ukf", "ramf"):
            r = ramf.run(s, name, seed=seed, known_correspondences=True)
            ate.setdefault(name, []).append(ramf.evaluate(r, s)["ate_rmse_m"])
    assert statistics.fmean(ate["ramf"]) <= 2 * statistics.fmean(ate["ukf"])


def test_scans_chained_by_odometry_reach_the_smoothers_map_at_180_degrees():
    # `fusion_model = "scans_odometry"` solves the scans and the odometry between them, the
    # factors of GTSAM's batch smoother (ramf.smoothing) but for the readings' Cartesian
    # linearization: the two maps estimate one MAP problem, so they must agree far inside
    # the error either makes (seeds 0-4 measured 1.5-2.6 cm apart against 0.39-0.65 m to
    # the truth), while the scans alone, flexible at 180°, stay 4× off (2.5 m).
    # Sim I at 180°, known ids; least squares on both sides.
    pytest.importorskip("gtsam")
    from ramf.metrics import aligned_rmse, match_landmarks
    from ramf.smoothing import smooth

    gaps, errors, alone = [], [], []
    for seed in range(5):
        s = paper_scenario_180(1, seed)
        chained = ramf.run(
            s,
            "ramf",
            seed=seed,
            known_correspondences=True,
            ramf_options={"fusion_model": "scans_odometry"},
        )
        scans = ramf.run(s, "ramf", seed=seed, known_correspondences=True)
        batch = smooth(s, robust=False, marginals=False)
        rows = {t: r for r, t in match_landmarks(chained, s)}
        rows_batch = {t: r for r, t in match_landmarks(batch, s)}
        common = sorted(rows.keys() & rows_batch.keys())
        a = chained.landmark_means[[rows[t] for t in common]]
        b = batch.landmark_means[[rows_batch[t] for t in common]]
        gaps.append(aligned_rmse(a, b))
        errors.append(ramf.evaluate(batch, s)["map_rmse_aligned_m"])
        alone.append(ramf.evaluate(scans, s)["map_rmse_aligned_m"])
    assert statistics.fmean(gaps) <= 0.1 * statistics.fmean(errors)
    assert statistics.fmean(alone) >= 2 * statistics.fmean(errors)


def test_the_chained_scans_link_the_sensor_not_the_robot():
    # The odometry moves the robot; the chain links the sensor's poses, o⁻¹ ⊕ Δ ⊕ o. With
    # exact motion and a sensor of σ_r = 0.1 mm, σ_b = 0.01 mrad the chained map is exact to
    # the sensor's noise, mounting offset or not; linking the robot's poses instead left it
    # 5.4 m off with this offset (measured on a build without the conjugation).
    world = ramf.paper_world(0)
    for offset in ((0.0, 0.0, 0.0), (1.5, -0.5, math.radians(30))):
        exact = ramf.RangeBearingSensor(
            max_range=world.sensor.max_range,
            min_range=world.sensor.min_range,
            field_of_view=math.pi,
            beam_resolution=0.0,
            sigma_range=1e-4,
            sigma_bearing=1e-5,
            offset=offset,
        )
        s = world.replace(sensor=exact).simulate(0)
        r = ramf.run(
            s, "ramf", known_correspondences=True, ramf_options={"fusion_model": "scans_odometry"}
        )
        assert ramf.evaluate(r, s)["map_rmse_aligned_m"] < 1e-3


def test_the_chain_for_the_output_only_leaves_the_run_as_it_was():
    # `fusion_model = "scans_odometry_output"`: the fusions during the run are `scans`' (the
    # association map), so every decision and pose is the scans model's — every scan kept on
    # both sides, so that the two relative maps hold the same multi-reading scans — and the
    # output is the chain's map, which `scans_odometry` outputs too when the association map
    # plays no part (known ids).
    every_scan = {"scans_per_landmark": 100_000}
    for seed in range(3):  # Sim II at 180°: on seed 2 a chained association map moves the run
        s = paper_scenario_180(2, seed)
        for known in (True, False):
            runs = {
                model: ramf.run(
                    s,
                    "ramf",
                    seed=seed,
                    known_correspondences=known,
                    ramf_options={"fusion_model": model, **every_scan},
                )
                for model in ("scans", "scans_odometry_output", "scans_odometry")
            }
            output = runs["scans_odometry_output"]
            np.testing.assert_array_equal(output.poses, runs["scans"].poses)
            np.testing.assert_array_equal(output.associations, runs["scans"].associations)
            if known:
                chained = runs["scans_odometry"].landmark_means
                np.testing.assert_array_equal(output.landmark_means, chained)


def test_ramf_is_no_worse_than_the_printed_method_with_its_default_association():
    # The RAMF issue's first requirement, in the paper's own setting (Sim II, 360°, each
    # profile's default association: ML, and for `ramf` the constellation match): mean
    # ATE and mean aligned map at most `ramf-paper`'s. Over seeds 0-99 (docs/results.md)
    # 12.8 against 15.0 m and 0.80 against 2.91 m; before the match its ATE half failed
    # (seeds 0-49: 17.0 against 15.9 m).
    runs: dict[str, list[dict]] = {}
    for seed in SEEDS:
        s = ramf.paper_scenario(2, seed)
        for name in ("ramf", "ramf-paper"):
            runs.setdefault(name, []).append(ramf.evaluate(ramf.run(s, name, seed=seed), s))
    for key in ("ate_rmse_m", "map_rmse_aligned_m"):
        assert mean(runs["ramf"], key) <= mean(runs["ramf-paper"], key), key


SUITE = tuple(suite_worlds())


def test_ramf_is_not_significantly_worse_than_the_printed_method_on_the_suite(suite_world):
    # The RAMF issue's "not worse than `ramf-paper` on the suite": on every suite world,
    # with known ids and with each profile's default association, seeds 0-19, the paired
    # difference ramf − ramf-paper of mean ATE and of mean aligned map must not exceed
    # t₁₉(1 − 0.05/24) ≈ 3.3 standard errors: no cell where `ramf` is worse at a family-wise
    # 5% level (Bonferroni over the 12 cells × 2 metrics). Measured (docs/ramf.md): at most
    # +1.6 s.e.; with the map floor, the default until session 9, the 180° paper world with
    # ids failed it (map +4.6 s.e.).
    bound = stats.t.ppf(1 - 0.05 / (2 * 2 * len(SUITE)), len(SEEDS) - 1)
    worse = []
    for world_name in SUITE:
        world = suite_world(world_name)
        for known in (True, False):
            diff: dict[str, list[float]] = {"ate_rmse_m": [], "map_rmse_aligned_m": []}
            for seed in SEEDS:
                s = world.simulate(seed)
                m = {
                    name: ramf.evaluate(
                        ramf.run(s, name, seed=seed, known_correspondences=known), s
                    )
                    for name in ("ramf", "ramf-paper")
                }
                for key, d in diff.items():
                    d.append(m["ramf"][key] - m["ramf-paper"][key])
            for key, d in diff.items():
                se = statistics.stdev(d) / math.sqrt(len(d))
                if statistics.fmean(d) > bound * se:
                    worse.append(
                        f"{world_name}, known={known}: {key} +{statistics.fmean(d) / se:.1f} s.e."
                    )
    assert not worse, worse


def test_fusion_improves_the_map_in_90_percent_of_seeds(sim2):
    fused = np.array([m["map_rmse_aligned_m"] for m in sim2["ramf"]])
    unfused = np.array([m["map_rmse_aligned_m"] for m in sim2["ramf-unfused"]])
    assert np.mean(fused < unfused) >= 0.9


def test_ramf_runs_with_association_and_reports_diagnostics():
    s = ramf.paper_scenario(1, 1)
    r = ramf.run(s, "ramf", seed=1)
    m = ramf.evaluate(r, s)
    assert m["association_errors"] is not None and m["landmarks_estimated"] > 0
    d = r.diagnostics
    assert d["rigidity_needed"] == 2 * m["landmarks_estimated"] - 3
    assert d["fusions"] > 0 and d["relative_pairs"] > 0
    # Scans are kept whole only for the scan fusion model (ramf's default).
    pairs_only = ramf.run(s, "ramf", seed=1, ramf_options={"fusion_model": "distances"})
    assert pairs_only.diagnostics["relative_scans"] == 0 < d["relative_scans"]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"fusion": "sometimes"}, "'sometimes' is not one of"),
        ({"fusion_model": "pairs"}, "'pairs' is not one of"),
        ({"scans_per_landmark": 0}, "scans_per_landmark"),
        ({"colour": 1}, "unknown key 'colour'"),
        ({"fusion_every": 0}, "fusion_every"),
        ({"redraw_below": 1.5}, "redraw_below"),
        ({"pose_floor_gap": -1}, "pose_floor_gap"),
        ({"window_steps": -1}, "window_steps"),
        ({"window_steps": "all"}, "window_steps"),
        ({"map_update": "joint"}, "'joint' is not one of"),
        ({"pose_update": "ci"}, "'ci' is not one of"),
        ({"prediction": "kalman"}, "'kalman' is not one of"),
        (
            {"map_update": "correlated", "pose_update": "intersection"},
            "cannot be combined with pose_update",
        ),
        ({"map_update": "correlated", "feedback": "replace"}, "cannot be combined with feedback"),
    ],
)
def test_bad_ramf_options(options, message):
    s = ramf.paper_scenario(1, 1)
    with pytest.raises(ramf.InputError, match=message):
        ramf.run(s, "ramf", ramf_options=options)
    with pytest.raises(ramf.InputError, match="only for ramf"):
        ramf.run(s, "ukf", ramf_options={"fusion": "never"})


def test_the_pose_floor_gap_limits_the_floor_to_reentries():
    # A gap longer than the run leaves no landmark to floor the pose: the run is then the
    # one without the floor, to the bit. Gap 0 and 1 are the same floor (a landmark is never
    # seen at the current step before the update), and a re-entry gap acts less often.
    s = ramf.paper_scenario(2, 0)

    def run(**opts):
        opts = {"pose_floor": True} | opts
        return ramf.run(s, "ramf", seed=1, known_correspondences=True, ramf_options=opts)

    never = run(pose_floor_gap=10**6)
    assert never.diagnostics["pose_floor_events"] == 0
    np.testing.assert_array_equal(never.poses, run(pose_floor=False).poses)
    every, reentry = run(pose_floor_gap=0), run(pose_floor_gap=20)
    np.testing.assert_array_equal(every.poses, run(pose_floor_gap=1).poses)
    assert 0 < reentry.diagnostics["pose_floor_events"] < every.diagnostics["pose_floor_events"]


def test_an_unbounded_window_keeps_the_correlations_a_revisit_needs():
    # Sim I's lap returns to landmarks unseen for far more than 20 steps: a 20-step window
    # has dropped their correlations by then and an unbounded one (None) has not, so the
    # runs part; a window longer than the run is the unbounded one, to the bit.
    s = ramf.paper_scenario(1, 0)

    def run(steps):
        opts = {"map_update": "correlated", "prediction": "unscented", "window_steps": steps}
        return ramf.run(s, "ramf", seed=1, known_correspondences=True, ramf_options=opts).poses

    unbounded = run(None)
    np.testing.assert_array_equal(unbounded, run(10 * s.steps))
    assert not np.array_equal(unbounded, run(20))


def test_the_scan_fusion_does_not_diverge_on_a_wrong_association(suite_world):
    # Found with the correlated window on the clustered world, seed 28 (default
    # association): the whole-map fusion of the output (Gauss-Newton over the scans kept
    # whole) took steps that grew its objective until the fused map lay 1e14 m away, while
    # the absolute map it started from stayed within the world. With the step control a
    # fused map stays in the world: its aligned RMSE below the world's extent.
    world = suite_world("clustered")
    s = world.simulate(28)
    r = ramf.run(
        s, "ramf", seed=28, ramf_options={"map_update": "correlated", "prediction": "unscented"}
    )
    extent = np.ptp(np.asarray(s.landmarks), axis=0).max()
    assert ramf.evaluate(r, s)["map_rmse_aligned_m"] < extent
