"""Timing harness for the baseline estimators (a benchmark, not a test).

    python benchmarks/baselines.py [--repeats 7] [--pythonrobotics DIR]

Case 1 — the popular Python FastSLAM 1.0 teaching script's scenario (PythonRobotics'
SLAM/FastSLAM1/fast_slam1.py): 8 landmarks at (10,-2), (15,10), (15,15), (10,20), (3,15),
(-5,20), (-5,5), (-10,15); unicycle v = 1 m/s, ω = 0.1 rad/s, Δt = 0.1 s, 500 steps; 20 m
range; 100 particles; known ids. With ``--pythonrobotics DIR`` (a checkout of
github.com/AtsushiSakai/PythonRobotics; nothing of it is shipped here) the script itself
runs in this same process, animation off, and the ratio is measured side by side;
without it the ratio is against a stored reference of 36 ms a step, printed as such.

Case 2 — every estimator on paper-sim2 (seed 1), per-step time through the Python API.

Case 3 — RAMF on paper-sim2 with 200 particles: steps per second without fusion
(``fusion = never``), and the whole 2-lap run with its fusions.

Medians over the repeats; one core (RAYON_NUM_THREADS=1 unless set).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("RAYON_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import ramf  # noqa: E402

TEACHING_SCRIPT_STEP_S = 36e-3
"""The teaching script's step on these machines when it was last measured (stored)."""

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


def teaching_script_step(checkout: Path, repeats: int) -> float:
    """Median wall time of a step of PythonRobotics' fast_slam1.main() [s], animation off."""
    sys.path.insert(0, str(checkout))
    spec = importlib.util.spec_from_file_location(
        "fast_slam1", checkout / "SLAM" / "FastSLAM1" / "fast_slam1.py"
    )
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    script.show_animation = False
    inner, steps = script.fast_slam1, [0]

    def counted(*a, **k):
        steps[0] += 1
        return inner(*a, **k)

    script.fast_slam1 = counted
    times = []
    for _ in range(repeats):
        steps[0] = 0
        start = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            script.main()
        times.append((time.perf_counter() - start) / steps[0])
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--pythonrobotics", type=Path, default=None, metavar="DIR")
    args = parser.parse_args()
    print(f"ramf {ramf.__version__}, RAYON_NUM_THREADS={os.environ['RAYON_NUM_THREADS']}")

    s = teaching_scenario()
    step = time_run(s, "fastslam1", args.repeats, particles=100, known_correspondences=True)
    print("\nteaching scenario, fastslam1, 100 particles, known ids, 500 steps")
    if args.pythonrobotics is not None:
        theirs = teaching_script_step(args.pythonrobotics, max(1, args.repeats // 3))
        where = "measured in this run"
    else:
        theirs, where = TEACHING_SCRIPT_STEP_S, "stored reference, not measured in this run"
    print(
        f"  ramf: {step * 1e6:9.1f} µs/step   teaching script: {theirs * 1e3:.1f} ms/step "
        f"({where})   ratio {theirs / step:,.0f}x"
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
