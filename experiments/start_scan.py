"""The paper's Sim I and Sim II with and without a scan at x₀ (`scan_at_start`): every
SLAM filter with its default association and with the true ids.

The paper's runs scan after each step (z₁ … z_T), so the first step's heading error (10°
a step in Sim II) is never observed and fixes the map's frame. This measures what that
costs: the unaligned ATE, the consistency (median pose NEES; χ²₃'s median is 2.37), and
whether the association failures with the default association (the mean aligned map
against the known-id one) are its consequence. Seeds 200-239 by default: ones no test
uses. With `--suite`, the association suite's six worlds too (their files do not scan at
x₀ either). `--constellation on|off` sets the constellation match of every filter's
default association (by default each filter's own).

    python experiments/start_scan.py [--seeds 200:240] [--suite] [--constellation on|off]
                                     [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import ramf
from ramf.scenarios import PAPER_SCENARIOS, suite_worlds, world_by_name

FILTERS = ("ekf", "ukf", "fastslam1", "fastslam2", "ramf-paper", "ramf")
PAPER = ("paper-sim1", "paper-sim2")
SUITE = suite_worlds()  # by name, loaded once


def world(name: str) -> ramf.World:
    """A paper world or one of the suite's by name."""
    return world_by_name(name) if name in PAPER_SCENARIOS else SUITE[name]


def measure(
    where: str, scan_at_start: bool, name: str, known: bool, seed: int, options: dict
) -> list[float]:
    """ATE, aligned ATE, aligned map, median NEES, association errors of one run."""
    s = world(where).replace(scan_at_start=scan_at_start).simulate(seed)
    extra = {} if known else options
    m = ramf.evaluate(ramf.run(s, name, seed=seed, known_correspondences=known, **extra), s)
    keys = ("ate_rmse_m", "ate_rmse_aligned_m", "map_rmse_aligned_m", "nees_pose_median")
    return [np.nan if m[k] is None else m[k] for k in keys] + [m["association_errors"] or 0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="200:240", help="first:end (end excluded)")
    parser.add_argument("--suite", action="store_true", help="the suite's worlds too")
    parser.add_argument(
        "--constellation", choices=("on", "off"), help="for every filter (default: its own)"
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    first, end = (int(v) for v in args.seeds.split(":"))
    seeds = range(first, end)
    worlds = [*PAPER, *(SUITE if args.suite else ())]
    cells = [
        (where, start, name, known)
        for where in worlds
        for start in (False, True)
        for name in FILTERS
        for known in (False, True)
    ]
    options = {} if args.constellation is None else {"constellation": args.constellation == "on"}
    jobs = [(*c, seed, options) for c in cells for seed in seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        out = list(pool.map(measure, *zip(*jobs, strict=True), chunksize=8))
    runs = np.array(out).reshape(len(cells), len(seeds), 5)
    result = dict(zip(cells, runs, strict=True))

    def row(r: np.ndarray) -> str:
        return (
            f"{r[:, 0].mean():.2f} / {r[:, 1].mean():.2f} / {np.nanmean(r[:, 2]):.3f} / "
            f"{np.nanmedian(r[:, 3]):.0f}"
        )

    for where in worlds:
        print(f"\n{where}, seeds {first}-{end - 1}: ATE / aligned ATE / aligned map m /")
        print("median NEES; errors a run; ratios = default association / true ids\n")
        print(
            "| filter | scan at x₀ | default association | errors | true ids "
            "| ATE ratio | map ratio |"
        )
        print("| --- | --- | --- | --- | --- | --- | --- |")
        for name in FILTERS:
            for start in (False, True):
                d, k = result[(where, start, name, False)], result[(where, start, name, True)]
                ate = d[:, 0].mean() / k[:, 0].mean()
                ratio = np.nanmean(d[:, 2]) / np.nanmean(k[:, 2])
                print(
                    f"| {name} | {'yes' if start else 'no'} | {row(d)} | {d[:, 4].mean():.1f} "
                    f"| {row(k)} | {ate:.2f} | {ratio:.2f} |"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
