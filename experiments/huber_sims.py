"""The Huber update on the simulations: every SLAM estimator with its default association
and with the true ids, Gaussian against `huber_threshold = 1.856`, paired on equal seeds.

A wrong association is a gross reading; the update bounds any reading's pull to that of
one at d = k. On the paper's Sim I and Sim II and the six suite worlds (Gaussian noise,
and clutter with missed detections on `clutter`), this measures what the bound buys where
association breaks and what it costs where the noise is Gaussian.

    python experiments/huber_sims.py [--seeds 20]   (≈ 10 minutes on 2 cores)

Per world and filter: mean ATE and mean aligned map RMSE, Gaussian → Huber, each with the
paired mean difference in units of its standard error (t; negative: Huber better).
"""

from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import ramf
from ramf import HUBER_THRESHOLD_2D
from ramf.scenarios import replaced
from ramf.sources import load, scenario_of

SUITE = Path(ramf.__file__).parent / "sweeps" / "suite"
WORLDS = (
    "paper-sim1",
    "paper-sim2",
    *(
        f"{SUITE / w}.toml"
        for w in ("random", "clustered", "sparse-grid-180", "long-loop", "clutter", "paper-180")
    ),
)
FILTERS = ("ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper")


def scenario(world: str, seed: int, huber: float | None) -> ramf.Scenario:
    s = scenario_of(load(world, seed))
    return replaced(s, sensor=s.sensor.with_huber_threshold(huber))


def job(args: tuple) -> tuple[float, float]:
    """(ATE, aligned map RMSE) of one run: (world, filter, seed, known ids, Huber k)."""
    world, name, seed, known, huber = args
    s = scenario(world, seed, huber)
    e = ramf.evaluate(ramf.run(s, name, seed=seed, known_correspondences=known), s)
    return e["ate_rmse_m"], e["map_rmse_aligned_m"] or float("nan")


def t(a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    d = d[np.isfinite(d)]
    se = d.std(ddof=1) / np.sqrt(len(d))
    return float(d.mean() / se) if se > 0 else 0.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    seeds = range(args.seeds)
    keys = [
        (w, f, s, known, k)
        for w in WORLDS
        for known in (False, True)
        for f in FILTERS
        for k in (None, HUBER_THRESHOLD_2D)
        for s in seeds
    ]
    with ProcessPoolExecutor(max_workers=os.cpu_count()) as pool:
        runs = dict(zip(keys, pool.map(job, keys, chunksize=8), strict=True))
    print("| world | ids or default | filter | ATE m: Gaussian → Huber (t) | map aligned m (t) |")
    print("| --- | --- | --- | --- | --- |")
    for w in WORLDS:
        for known in (False, True):
            for f in FILTERS:
                g, h = (
                    np.array([runs[(w, f, s, known, k)] for s in seeds])
                    for k in (None, HUBER_THRESHOLD_2D)
                )
                cells = [
                    f"{np.nanmean(a):.3g} → {np.nanmean(b):.3g} ({t(a, b):+.1f})"
                    for a, b in ((g[:, i], h[:, i]) for i in (0, 1))
                ]
                name = Path(w).stem
                mode = "ids" if known else "default"
                print(f"| {name} | {mode} | {f} | {cells[0]} | {cells[1]} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
