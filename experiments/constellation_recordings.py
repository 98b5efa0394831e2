"""The recordings' part of the constellation rule: a filter with an option set against its
defaults on MR.CLAM dataset 7 robots 1-5 and Victoria Park, each filter's default
association, particle seeds 1-4 (docs/results.md, "The match in the particle filters").

Per recording the mean aligned ATE (against Vicon or GPS) of each arm, their ratio and the
matches the arm made; then the geometric mean of the ratios and the worst, the keys of the
rule (≤ 1.05, none above 1.25).

    RAMF_DATA=DIR python experiments/constellation_recordings.py [--filter fastslam2]
        [--on '{"constellation": true}'] [--seeds 4] [--workers 2]   (≈ 10 minutes)
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import ramf
from ramf.datasets import Recording, load_mrclam, load_victoria

RECORDINGS = ("mrclam7-robot1", "mrclam7-robot2", "mrclam7-robot3", "mrclam7-robot4")
RECORDINGS += ("mrclam7-robot5", "victoria")


@functools.cache
def recording(name: str) -> Recording:
    data = Path(os.environ["RAMF_DATA"])
    if name == "victoria":
        return load_victoria(data / "victoria-park")
    return load_mrclam(data / "mrclam-dataset7", int(name[-1]))


def measure(name: str, estimator: str, options: str, seed: int) -> tuple[float, float]:
    """(aligned ATE, constellation matches) of one run."""
    rec = recording(name)
    r = ramf.run(rec.scenario, estimator, seed=seed, **json.loads(options))
    metrics = ramf.evaluate(r, rec.scenario, times=rec.times, reference=rec.reference)
    return metrics["ate_rmse_aligned_m"], dict(r.diagnostics).get("constellation_matches", 0.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--filter", default="fastslam2")
    p.add_argument("--on", default='{"constellation": true}', help="the arm's options, JSON")
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = p.parse_args()
    seeds = range(1, args.seeds + 1)
    arms = ("{}", args.on)
    jobs = [(n, args.filter, a, s) for n in RECORDINGS for a in arms for s in seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        out = dict(zip(jobs, pool.map(measure, *zip(*jobs, strict=True)), strict=True))
    print(f"| {args.filter}, seeds 1-{args.seeds} | default m | {args.on} m | ratio | matches |")
    print("| --- | --- | --- | --- | --- |")
    ratios = []
    for n in RECORDINGS:
        off, on = (sum(out[(n, args.filter, a, s)][0] for s in seeds) / len(seeds) for a in arms)
        matches = sum(out[(n, args.filter, args.on, s)][1] for s in seeds)
        ratios.append(on / off)
        print(f"| {n} | {off:.3f} | {on:.3f} | {on / off:.3f} | {matches:.0f} |")
    geomean = math.exp(sum(math.log(r) for r in ratios) / len(ratios))
    print(f"geometric mean {geomean:.3f}, worst {max(ratios):.3f}")


if __name__ == "__main__":
    main()
