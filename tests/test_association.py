"""Data association without handed-over ids (issue #17): the ML and JCBB methods on every
filter, their defaults, their bounds, and JCBB's gain where the pose error is shared by
every reading of a scan. The oracle tests of the search itself are the core's
(crates/ramf-core/tests/jcbb.rs: every hypothesis enumerated on a dense covariance)."""

from __future__ import annotations

import numpy as np
import pytest

import ramf
from ramf.errors import InputError

SLAM = ["ekf", "ukf", "fastslam1", "fastslam2", "ramf-paper", "ramf"]


@pytest.mark.parametrize("name", SLAM)
def test_every_filter_takes_both_methods_and_reports_jcbb_work(name, paper2):
    ml = ramf.run(paper2, name, association="ml", particles=20)
    jcbb = ramf.run(paper2, name, association="jcbb", particles=20)
    assert not any(k.startswith("jcbb") for k in ml.diagnostics)
    d = jcbb.diagnostics
    assert d["jcbb_scans"] > 0 and d["jcbb_nodes"] >= d["jcbb_scans"]
    assert d["jcbb_budget_exhausted"] == 0 and d["jcbb_fallbacks"] == 0
    # With the true ids there is nothing to search.
    known = ramf.run(paper2, name, association="jcbb", known_correspondences=True, particles=20)
    assert not any(k.startswith("jcbb") for k in known.diagnostics)


@pytest.mark.parametrize("name", SLAM)
def test_the_default_is_the_documented_one(name, paper2):
    expected = "jcbb" if name in ("ekf", "ukf", "fastslam2") else "ml"
    constellation = name in ("ekf", "ukf", "fastslam2", "ramf")
    assert ramf.option_defaults(name)["association"] == expected
    assert ramf.option_defaults(name)["constellation"] is constellation
    default = ramf.run(paper2, name, particles=20)
    chosen = ramf.run(paper2, name, association=expected, constellation=constellation, particles=20)
    assert np.array_equal(default.poses, chosen.poses)
    assert np.array_equal(default.associations, chosen.associations)


@pytest.mark.parametrize(
    ("options", "key"),
    [
        ({"association": "nn"}, "association"),
        ({"association": 1}, "association"),
        ({"jcbb_max_nodes": 0}, "jcbb_max_nodes"),
        ({"jcbb_max_nodes": -5}, "jcbb_max_nodes"),
        ({"constellation": "yes"}, "constellation"),
    ],
)
def test_bad_association_options_are_refused_naming_them(options, key, paper2):
    with pytest.raises(InputError, match=key) as e:
        ramf.run(paper2, "ekf", **options)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name", ["ekf", "ukf", "fastslam2"])
def test_jcbb_beats_ml_among_clusters(name, suite_world):
    # Clusters of three landmarks 1-3 m apart: after a few steps of Sim I noise the pose
    # error, shared by every reading of a scan, is larger than the gaps, so each reading's
    # nearest landmark is often a neighbour of its own while the scan as a whole fits only
    # the right pairing. Neira & Tardos's case for joint compatibility; measured on seeds
    # 0-29 (docs/results.md) ML makes 6-9x JCBB's errors; here on seeds the sweep did not use.
    world = suite_world("clustered")
    errors = {"ml": 0, "jcbb": 0}
    for seed in range(1000, 1004):
        s = world.simulate(seed)
        for method in errors:
            m = ramf.evaluate(ramf.run(s, name, association=method, seed=seed), s)
            errors[method] += m["association_errors"]
    assert errors["jcbb"] < errors["ml"] / 2, errors


def test_a_tiny_node_budget_keeps_a_hypothesis_and_counts_the_cut(suite_world):
    s = suite_world("clustered").simulate(3)
    r = ramf.run(s, "ekf", association="jcbb", jcbb_max_nodes=1)
    assert r.diagnostics["jcbb_budget_exhausted"] > 0
    # Each cut scan kept its greedy first descent, so the map is still a map.
    m = ramf.evaluate(r, s)
    assert m["association_precision"] > 0.5


# fastslam2 runs the constellation match by default: its quorum holds every particle's
# proposal at once, trimmed to what the match reads (200 particles on this scan: 734 MB
# peak, against 779 MB without the match; untrimmed the process was killed for memory).
@pytest.mark.parametrize("name", ["fastslam1", "fastslam2", "ramf-paper"])
def test_a_scan_of_thousands_of_readings_falls_back_to_ml(name):
    sensor = ramf.RangeBearingSensor(max_range=100.0, sigma_range=0.1, sigma_bearing=0.01)
    f = ramf.Filter(
        name,
        ramf.MotionModel.paper_step(0.1, 0.02),
        sensor,
        np.zeros(3),
        association="jcbb",
        particles=5,
    )
    rng = np.random.default_rng(0)
    n = 3000
    scan = np.column_stack([rng.uniform(5, 90, n), rng.uniform(-np.pi, np.pi, n)])
    f.update(scan)  # an empty map: nothing to search
    f.predict(np.zeros(3))
    f.update(scan)  # every reading now has a candidate: > 100 of them, so ML
    d = f.diagnostics()
    assert d["jcbb_fallbacks"] >= 1


def test_existence_evidence_removes_the_clutter_that_counts_keep(suite_world):
    # P_D = 0.8 and 2 false detections a scan: with counts a clutter landmark that drew a
    # second reading (clutter, or a true one nearby) is confirmed for good; with the
    # evidence rule the scans that see nothing there outweigh it (measured on seeds 0-19:
    # 5.1 spurious landmarks a run against 0.05 for EKF-SLAM).
    world = suite_world("clutter")
    spurious = {"counts": 0, "evidence": 0}
    for seed in range(1000, 1003):
        s = world.simulate(seed)
        for rule in spurious:
            m = ramf.evaluate(ramf.run(s, "ekf", seed=seed, landmark_existence=rule), s)
            spurious[rule] += m["landmarks_spurious"]
    assert spurious["counts"] >= 6, spurious  # the world makes them
    assert spurious["evidence"] <= spurious["counts"] / 4, spurious


@pytest.mark.parametrize("name", ["ekf", "ukf", "ramf-paper"])
def test_the_constellation_match_repairs_the_broken_sim2_runs(name):
    """Sim II with the start observed, seeds where the association breaks at a 2.7-3.1σ
    turn (docs/results.md: the true landmarks leave the 99% gate, a wrong one enters).
    With `constellation` each map comes within the issue's 1.5× of the same seed's
    known-id map; without it each is beyond."""
    world = ramf.paper_world(2).replace(scan_at_start=True)
    for seed in (201, 239):
        s = world.simulate(seed)
        known = ramf.evaluate(ramf.run(s, name, seed=seed, known_correspondences=True), s)
        bound = 1.5 * known["map_rmse_aligned_m"]
        plain = ramf.run(s, name, seed=seed, constellation=False)
        matched = ramf.run(s, name, seed=seed, constellation=True)
        assert ramf.evaluate(plain, s)["map_rmse_aligned_m"] > bound, (name, seed)
        assert ramf.evaluate(matched, s)["map_rmse_aligned_m"] <= bound, (name, seed)
        assert matched.diagnostics["constellation_matches"] >= 1
        assert "constellation_matches" not in plain.diagnostics


@pytest.mark.parametrize("name", ["ekf", "ukf", "fastslam2"])
def test_the_default_association_maps_sim2_within_the_issues_bound_of_the_true_ids(name):
    """Issue #17's target on paper Sim II: the mean aligned map with the default
    association (JCBB and the constellation match) within 1.5× of the known-id map, over
    the 100 seeds docs/results.md reports (measured 1.45× / 1.44× / 1.48×). The mean is a
    few broken runs: on seeds 300-399 and 500-599 it is 1.02-1.03× for EKF/UKF-SLAM, on
    400-499 1.69-1.89× (two broken runs), FastSLAM 2.0's 1.59× on seeds 100-199, so this
    holds a documented result, not every block of seeds."""
    world = ramf.paper_world(2)
    default, known = [], []
    for seed in range(100):
        s = world.simulate(seed)
        for maps, ids in ((default, False), (known, True)):
            r = ramf.run(s, name, seed=seed, known_correspondences=ids)
            maps.append(ramf.evaluate(r, s)["map_rmse_aligned_m"])
    assert np.mean(default) <= 1.5 * np.mean(known), (np.mean(default), np.mean(known))
