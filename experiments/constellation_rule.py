"""An association option against the rule for rare failures written before its numbers
(docs/results.md, "`constellation = true`"); by default the option `constellation`.

Runs: seeds F..F+N-1 (F = --first-seed) × the association suite's six worlds and paper
Sim I/II × each SLAM filter with its default association, in two arms (`--off`, `--on`:
options as JSON; by default the match off and on) and with the true ids. A run is broken
when its aligned map exceeds 3× the same seed's known-id map. The `--on` arm qualifies as
a filter's default iff broken runs fall, a one-sided sign test on the discordant runs
(broken in one arm only) pooled over the worlds gives p < 0.05, no world gains more than 2
broken runs, and no world's mean ATE or mean map loses by more than 2 paired standard
errors.

    python experiments/constellation_rule.py [--seeds 100] [--first-seed 0] [--workers 2]
        [--filters ekf,ukf] [--off '{}'] [--on '{"constellation": true}'] [--save RUNS.npz]
    (FastSLAM 2.0 alone, 100 seeds: 12 minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from math import comb

import numpy as np

import ramf
from ramf.scenarios import PAPER_SCENARIOS, scenario_by_name, suite_worlds

SUITE = suite_worlds()  # by name, loaded once
WORLDS = (*SUITE, "paper-sim1", "paper-sim2")
FILTERS = ("ekf", "ukf", "fastslam1", "fastslam2", "ramf-paper", "ramf")
ARMS = ("off", "on", "ids")


def scenario(world: str, seed: int) -> ramf.Scenario:
    """A paper world or one of the suite's by name, simulated with `seed`."""
    if world in PAPER_SCENARIOS:
        return scenario_by_name(world, seed)
    return SUITE[world].simulate(seed)


def paired(candidate: np.ndarray, base: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the seed-by-seed differences candidate − base (runs
    with a missing value on either side left out)."""
    d = candidate - base
    d = d[np.isfinite(d)]
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else 0.0


def measure(world: str, name: str, arm: str, seed: int, off: str, on: str) -> tuple[float, float]:
    """(ATE, aligned map) of one run; `off` and `on` the two arms' options as JSON."""
    s = scenario(world, seed)
    arms = {"off": json.loads(off), "on": json.loads(on), "ids": {"known_correspondences": True}}
    options = arms[arm]
    m = ramf.evaluate(ramf.run(s, name, seed=seed, **options), s)
    return m["ate_rmse_m"], np.nan if m["map_rmse_aligned_m"] is None else m["map_rmse_aligned_m"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument(
        "--on",
        default='{"constellation": true}',
        help="the candidate arm's options as JSON",
    )
    parser.add_argument(
        "--off",
        default='{"constellation": false}',
        help="the other arm's options as JSON ('{}': the filter's defaults)",
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--filters", default=",".join(FILTERS), help="comma-separated, default every filter"
    )
    parser.add_argument("--save", help="also write every run's (ATE, aligned map) to this .npz")
    args = parser.parse_args()
    filters = args.filters.split(",")
    if unknown := set(filters) - set(FILTERS):
        parser.error(
            f"--filters: unknown {', '.join(sorted(unknown))}; choose from {', '.join(FILTERS)}"
        )
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs = [
        (w, n, a, s, args.off, args.on)
        for w in WORLDS
        for n in filters
        for a in ARMS
        for s in seeds
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        out = list(pool.map(measure, *zip(*jobs, strict=True), chunksize=8))
    runs = np.array(out).reshape(len(WORLDS), len(filters), len(ARMS), args.seeds, 2)
    if args.save:
        np.savez(args.save, runs=runs, worlds=WORLDS, filters=filters, arms=ARMS, seeds=seeds)
    print("mean ATE / aligned map, m, off | on | ids:")
    for j, name in enumerate(filters):
        for i, world in enumerate(WORLDS):
            means = [
                f"{np.nanmean(runs[i, j, a, :, 0]):.3f} / {np.nanmean(runs[i, j, a, :, 1]):.3f}"
                for a in range(len(ARMS))
            ]
            print(f"  {name} {world}: {' | '.join(means)}")
    print("| filter | broken runs off → on, by world | discordant: fixed / broken | p |", end="")
    print(" worst world | losing cells | verdict |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for j, name in enumerate(filters):
        per, fixed, broke, worst, losing = [], 0, 0, -len(WORLDS), []
        for i, world in enumerate(WORLDS):
            off, on, ids = runs[i, j]
            b_off, b_on = off[:, 1] > 3 * ids[:, 1], on[:, 1] > 3 * ids[:, 1]
            per.append(f"{world} {b_off.sum()} → {b_on.sum()}")
            fixed += int((b_off & ~b_on).sum())
            broke += int((b_on & ~b_off).sum())
            worst = max(worst, int(b_on.sum() - b_off.sum()))
            for k, label in ((0, "ATE"), (1, "map")):
                mean, se = paired(on[:, k], off[:, k])
                if mean > 2 * se and mean > 0:
                    losing.append(f"{world} {label} {mean:+.3f} ± {se:.3f}")
        k = fixed + broke
        p = sum(comb(k, i) for i in range(fixed, k + 1)) / 2**k if k else 1.0
        ok = fixed > broke and p < 0.05 and worst <= 2 and not losing
        print(
            f"| {name} | {'; '.join(per)} | {fixed} / {broke} | {p:.3g} | {worst:+d} "
            f"| {'; '.join(losing) or '–'} | {'qualifies' if ok else 'no'} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
