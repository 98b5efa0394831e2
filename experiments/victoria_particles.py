"""The particle filters on Victoria Park against their particle count: FastSLAM 1.0/2.0 and
both RAMF profiles, each with its default association, over estimator seeds 1..S.

On Victoria Park a particle filter's ATE against GPS swings by seed (FastSLAM 1.0 with
200 particles: 4.9-20 m over seeds 1-4): a particle whose association breaks once starts
duplicates, and whether a particle near the truth survives to the next revisit is luck
when the particles are few. This prints, for each particle count, the mean and the worst
aligned ATE over the seeds, the landmarks kept (≈ 150 trees; EKF-SLAM keeps 156) and the
seconds a run, so the docs can say what count a user needs and what it costs.

    RAMF_DATA=DIR python experiments/victoria_particles.py [--seeds 8] [--particles 100,200,400,800]
        [--filters ...] [--variant NAME=JSON ...]

A variant is `ramf` with those `ramf_options` (the keys `association` and `constellation`
go to the estimator's options: variants.py). Ends with each seed's ATE.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import variants

import ramf
from ramf import datasets as D
from ramf.metrics import reference_ate

FILTERS = ("fastslam1", "fastslam2", "ramf-paper", "ramf")


def measure(
    directory: str, name: str, options: str | None, particles: int, seed: int
) -> tuple[float, int, float]:
    """(aligned ATE against GPS, landmarks, seconds) of one run; `options` a variant's JSON."""
    rec = D.load_victoria(directory)
    estimator, ramf_options = variants.split(options)
    start = time.perf_counter()
    r = ramf.run(
        rec.scenario, name, seed=seed, particles=particles, ramf_options=ramf_options, **estimator
    )
    seconds = time.perf_counter() - start
    ate = reference_ate(r.poses, rec.times, rec.reference)
    return float("nan") if ate is None else ate, len(r.landmark_ids), seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--particles", default="100,200,400,800")
    parser.add_argument("--filters", default=",".join(FILTERS))
    parser.add_argument("--variant", action="append", default=[], metavar="NAME=JSON")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    data = os.environ.get("RAMF_DATA")
    if not data or not (Path(data) / "victoria-park").is_dir():
        print("set RAMF_DATA to the folder that holds victoria-park/", file=sys.stderr)
        return 2
    directory = str(Path(data) / "victoria-park")
    counts = [int(c) for c in args.particles.split(",")]
    runs: dict[str, tuple[str, str | None]] = {f: (f, None) for f in args.filters.split(",")}
    for label, options in variants.parse(args.variant).items():
        runs[label] = ("ramf", options)
    filters = list(runs)
    seeds = range(1, args.seeds + 1)
    jobs = [(label, n, s) for label in filters for n in counts for s in seeds]
    calls = [(directory, *runs[label], n, s) for label, n, s in jobs]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(measure, *zip(*calls, strict=True)))
    by_cell: dict[tuple[str, int], list[tuple[float, int, float]]] = {}
    for (name, n, _), r in zip(jobs, results, strict=True):
        by_cell.setdefault((name, n), []).append(r)
    header = " | ".join(f"{n} particles" for n in counts)
    print(f"ATE vs GPS m: mean (worst) · landmarks · s a run, seeds 1-{args.seeds}\n")
    print(f"| filter | {header} |")
    print("| --- |" + " --- |" * len(counts))
    for name in filters:
        cells = []
        for n in counts:
            ate, lms, secs = (np.array(c) for c in zip(*by_cell[(name, n)], strict=True))
            cell = f"{ate.mean():.1f} ({ate.max():.1f}) · {lms.mean():.0f} · {secs.mean():.0f}"
            cells.append(cell)
        print(f"| {name} | " + " | ".join(cells) + " |")
    print(f"\nEach seed's ATE vs GPS m, seeds 1-{args.seeds}:\n")
    for (name, n), runs_ in by_cell.items():
        print(f"{name}, {n} particles: " + ", ".join(f"{ate:.1f}" for ate, _, _ in runs_))
    return 0


if __name__ == "__main__":
    sys.exit(main())
