"""Landmark existence by evidence against counts, per filter, by the rule written before
its numbers (docs/results.md, "Landmark existence: counts or evidence").

Evidence replaces counts as a filter's default iff (i) on the association suite's six
worlds and paper Sim I/II (seeds 0..N-1, each filter's default association) no world's
mean ATE or mean aligned map is worse by more than 2 paired standard errors and at least
one is better by more than 2, and (ii) on the recordings (MR.CLAM dataset 7 robots 1-5,
Victoria Park; particle filters over `--particle-seeds`, each run on seeds no earlier look
used: 5-8, then 9-12 and 13-16 for the concentration) the geometric mean of the
aligned-ATE ratio evidence / counts is at most 1. `--candidate` is the evidence arm's
options (by default the sensor-wide evidence).

    RAMF_DATA=DIR python experiments/existence_rule.py [--seeds 30] [--workers 2]
        [--candidate '{"landmark_existence": "evidence", "existence_concentration": 2}']
        [--particle-seeds 5,6,7,8]
"""

from __future__ import annotations

import argparse
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from constellation_rule import FILTERS, WORLDS, paired, scenario

import ramf
from ramf.datasets import load_mrclam, load_victoria

ARMS = ("counts", "evidence")


def options(arm: str, candidate: str) -> dict:
    return {"landmark_existence": "counts"} if arm == "counts" else json.loads(candidate)


def simulated(world: str, name: str, arm: str, seed: int, candidate: str) -> tuple[float, float]:
    s = scenario(world, seed)
    m = ramf.evaluate(ramf.run(s, name, seed=seed, **options(arm, candidate)), s)
    return m["ate_rmse_m"], math.nan if m["map_rmse_aligned_m"] is None else m["map_rmse_aligned_m"]


def recorded(source: str, name: str, arm: str, seed: int, candidate: str) -> float:
    data = Path(os.environ["RAMF_DATA"])
    rec = (
        load_victoria(data / "victoria-park")
        if source == "victoria"
        else load_mrclam(data / "mrclam-dataset7", int(source))
    )
    r = ramf.run(rec.scenario, name, seed=seed, **options(arm, candidate))
    return ramf.evaluate(r, rec.scenario, times=rec.times, reference=rec.reference)[
        "ate_rmse_aligned_m"
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--candidate",
        default='{"landmark_existence": "evidence", "existence_concentration": null}',
        help="the evidence arm's options as JSON (the default: the sensor-wide rate)",
    )
    parser.add_argument(
        "--particle-seeds",
        default="5,6,7,8",
        help="the particle filters' seeds on the recordings (EKF/UKF-SLAM: one run)",
    )
    args = parser.parse_args()
    seeds = tuple(int(k) for k in args.particle_seeds.split(","))
    c = args.candidate
    sims = [
        (w, n, a, s, c) for w in WORLDS for n in FILTERS for a in ARMS for s in range(args.seeds)
    ]
    sources = ("1", "2", "3", "4", "5", "victoria")
    recs = [
        (src, n, a, s, c)
        for src in sources
        for n in FILTERS
        for a in ARMS
        for s in (seeds if n not in ("ekf", "ukf") else (1,))
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        sim_out = list(pool.map(simulated, *zip(*sims, strict=True), chunksize=4))
        rec_out = list(pool.map(recorded, *zip(*recs, strict=True)))
    runs = np.array(sim_out).reshape(len(WORLDS), len(FILTERS), len(ARMS), args.seeds, 2)
    ate: dict[tuple[str, str, str], list[float]] = {}
    for (src, n, a, *_), v in zip(recs, rec_out, strict=True):
        ate.setdefault((src, n, a), []).append(v)
    print("| filter | worse by > 2 s.e. | better by > 2 s.e. | recordings: evidence / counts, "
          "MR.CLAM 1-5, Victoria Park | geometric mean | verdict |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- |")
    for j, name in enumerate(FILTERS):
        worse, better = [], []
        for i, world in enumerate(WORLDS):
            counts, evidence = runs[i, j]
            for k, label in ((0, "ATE"), (1, "map")):
                mean, se = paired(evidence[:, k], counts[:, k])
                cell = f"{world} {label} {mean:+.3g} ± {se:.2g}"
                if mean > 2 * se:
                    worse.append(cell)
                elif mean < -2 * se:
                    better.append(cell)
        ratios = [np.mean(ate[(src, name, "evidence")]) / np.mean(ate[(src, name, "counts")])
                  for src in sources]  # fmt: skip
        geomean = math.exp(np.mean(np.log(ratios)))
        ok = not worse and bool(better) and geomean <= 1
        print(
            f"| {name} | {'; '.join(worse) or '–'} | {'; '.join(better) or '–'} "
            f"| {' '.join(f'{r:.2f}' for r in ratios)} | {geomean:.3f} "
            f"| {'evidence' if ok else 'counts'} |"
        )


if __name__ == "__main__":
    main()
