"""Scale benchmark: per-step cost against map size K and particles N (not a test).

    python benchmarks/scale.py [--largest 100000] [--particles-max 10000] [--big]
                               [--plot docs/figures/scale.png]

Worlds from ``ramf.scenarios.grid_world(K)``: K landmarks 20 m apart and a lawnmower
path that sees them all (so the map holds ≈ K landmarks by the end), Sim I noise, known
correspondences. The per-step figure is the median step time over the last quarter of the
run, when the map is full (small worlds are driven for several laps, MIN_STEPS). Each
estimator-size case runs in its own process, so its peak resident memory is reported too.
``--big`` adds FastSLAM with N = 10,000 particles on K = 10,000 landmarks (≈ 17 minutes).
``--plot`` draws µs per step against K and against N (log-log). One core
(RAYON_NUM_THREADS=1 unless set).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

os.environ.setdefault("RAYON_NUM_THREADS", "1")

MIN_STEPS = 2_000
"""Worlds whose lap is shorter are driven for several laps (the map is full after the
first), so that the last quarter of the run holds at least 500 steps."""


def one(estimator: str, landmarks: int, particles: int, options: dict) -> dict:
    """Runs one case in this process and returns its figures."""
    import numpy as np

    import ramf
    from ramf.scenarios import grid_world

    scenario = grid_world(landmarks).simulate(1)
    if scenario.steps < MIN_STEPS:  # small worlds: repeat the lap so the timing has samples
        scenario = grid_world(landmarks, laps=math.ceil(MIN_STEPS / scenario.steps)).simulate(1)
    started = time.perf_counter()
    result = ramf.run(
        scenario,
        estimator,
        particles=particles,
        known_correspondences=True,
        ramf_options=options or None,
    )
    wall = time.perf_counter() - started
    steps = result.step_seconds
    return {
        "estimator": estimator,
        "options": options,
        "landmarks": landmarks,
        "particles": particles,
        "steps": scenario.steps,
        "map": len(result.landmark_ids),
        "step_us_last_quarter": float(np.median(steps[3 * len(steps) // 4 :]) * 1e6),
        "wall_s": wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def case(estimator: str, landmarks: int, particles: int, options: dict | None = None) -> dict:
    """One case in a fresh process (its own peak memory)."""
    spec = json.dumps([estimator, landmarks, particles, options or {}])
    out = subprocess.run(
        [sys.executable, __file__, "--one", spec], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--largest", type=int, default=100_000, help="largest K")
    parser.add_argument("--particles-max", type=int, default=10_000, help="largest N")
    parser.add_argument("--big", action="store_true", help="add N = 10,000 with K = 10,000")
    parser.add_argument("--plot", help="write the figure to this PNG")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(*json.loads(args.one))))
        return
    sizes = [k for k in (100, 1_000, 10_000, 100_000) if k <= args.largest]
    cases = []
    for k in sizes:
        cases.append(("ramf", k, 100, {"fusion": "never"}))
        cases.append(("fastslam1", k, 100, None))
        if k <= 2_000:  # EKF/UKF-SLAM: O(K²) a step, refused past 5,000 landmarks
            cases.append(("ekf", k, 0, None))
    counts = [n for n in (100, 1_000, 10_000) if n <= args.particles_max]
    for n in counts:
        if not (n == 100 and 1_000 in sizes):  # already among the K cases
            cases.append(("fastslam1", 1_000, n, None))
    if args.big:
        cases.append(("fastslam1", 10_000, 10_000, None))
    print(f"{'estimator':<22} {'K':>7} {'N':>6} {'steps':>7} {'map':>7} "
          f"{'µs/step':>10} {'wall s':>8} {'peak MB':>8}")  # fmt: skip
    results = []
    for estimator, k, n, options in cases:
        r = case(estimator, k, max(n, 1), options)
        results.append(r)
        label = estimator + (" (no fusion)" if options else "")
        print(
            f"{label:<22} {k:>7} {n or '-':>6} {r['steps']:>7} {r['map']:>7} "
            f"{r['step_us_last_quarter']:>10.1f} {r['wall_s']:>8.1f} {r['peak_rss_mb']:>8.0f}",
            flush=True,
        )
    if args.plot:
        plot(results, args.plot)


def plot(results: list[dict], path: str) -> None:
    """µs per step against K (100 particles) and against N (fastslam1, K = 1,000)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (by_k, by_n) = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, fusion in (("ramf", True), ("fastslam1", False), ("ekf", False)):
        rows = [
            r
            for r in results
            if r["estimator"] == name
            and r["particles"] in (1, 100)
            and bool(r["options"]) == fusion
        ]
        if rows:
            label = name + (" (no fusion)" if fusion else "")
            by_k.plot([r["landmarks"] for r in rows], [r["step_us_last_quarter"] for r in rows],
                      marker="o", label=label)  # fmt: skip
    rows = [r for r in results if r["estimator"] == "fastslam1" and r["landmarks"] == 1_000]
    by_n.plot([r["particles"] for r in rows], [r["step_us_last_quarter"] for r in rows],
              marker="o", label="fastslam1, K = 1,000")  # fmt: skip
    for ax, xlabel in ((by_k, "landmarks K"), (by_n, "particles N")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("µs per step (map full)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
