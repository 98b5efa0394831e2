"""Timing harness for the baseline estimators (a benchmark, not a test).

    python benchmarks/baselines.py [--repeats 7]

Case 1 — the popular Python FastSLAM 1.0 teaching script's scenario: 8 landmarks at
(10,-2), (15,10), (15,15), (10,20), (3,15), (-5,20), (-5,5), (-10,15); unicycle
v = 1 m/s, ω = 0.1 rad/s, Δt = 0.1 s, 500 steps; 20 m range; 100 particles; known ids.
That script takes about 36 ms a step on these machines (the issue's measurement; the
script itself is not shipped here), so the ratio printed is against 36 ms.

Case 2 — every estimator on paper-sim2 (seed 1), per-step time through the Python API.

Case 3 — RAMF on paper-sim2 with 200 particles: steps per second without fusion
(``fusion = never``), and the whole 2-lap run with its fusions.

Medians over the repeats; one core (RAYON_NUM_THREADS=1 unless set).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

os.environ.setdefault("RAYON_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import ramf  # noqa: E402

TEACHING_SCRIPT_STEP_S = 36e-3

TEACHING_LANDMARKS = [(10, -2), (15, 10), (15, 15), (10, 20), (3, 15), (-5, 20), (-5, 5), (-10, 15)]


def teaching_scenario(seed: int = 0) -> ramf.Scenario:
    controls = np.tile([1.0, 0.1, 0.1], (500, 1))
    world = ramf.World(
        "teaching-fastslam1",
        np.array(TEACHING_LANDMARKS, dtype=float),
        ramf.Path.controls([0.0, 0.0, 0.0], controls),
        ramf.MotionModel.unicycle(0.5, math.radians(10)),
        ramf.RangeBearingSensor(max_range=20.0, sigma_range=0.3, sigma_bearing=math.radians(2)),
    )
    return world.simulate(seed)


def time_run(scenario: ramf.Scenario, name: str, repeats: int, **options) -> float:
    """Median wall time of one whole ramf.run call, per step [s]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        ramf.run(scenario, name, **options)
        times.append(time.perf_counter() - start)
    return statistics.median(times) / scenario.steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    print(f"ramf {ramf.__version__}, RAYON_NUM_THREADS={os.environ['RAYON_NUM_THREADS']}")

    s = teaching_scenario()
    step = time_run(s, "fastslam1", args.repeats, particles=100, known_correspondences=True)
    print("\nteaching scenario, fastslam1, 100 particles, known ids, 500 steps")
    print(
        f"  ramf: {step * 1e6:9.1f} µs/step   teaching script: {TEACHING_SCRIPT_STEP_S * 1e3:.0f} "
        f"ms/step   ratio {TEACHING_SCRIPT_STEP_S / step:,.0f}x"
    )

    s = ramf.paper_scenario(2, 1)
    print("\npaper-sim2 seed 1 (144 steps), per step, unknown association")
    print(f"  {'estimator':<10} {'µs/step':>10}")
    for name in ramf.estimators():
        step = time_run(s, name, args.repeats, particles=200)
        print(f"  {name:<10} {step * 1e6:10.1f}")

    print("\nramf on paper-sim2 seed 1, 200 particles, known correspondences")
    bare = time_run(
        s, "ramf", args.repeats, known_correspondences=True, ramf_options={"fusion": "never"}
    )
    whole = time_run(s, "ramf", args.repeats, known_correspondences=True) * s.steps
    print(f"  without fusion: {1 / bare:,.0f} steps/s (target 20,000)")
    print(f"  whole run with fusions: {whole * 1e3:.1f} ms (target 20 ms)")


if __name__ == "__main__":
    main()
