"""The counts rule's miss allowance from the detection rate, judged on the recordings by
the rule written before its numbers (docs/results.md, "A miss allowance from the
detection rate").

Under `landmark_existence = "counts"` a tentative landmark goes after `drop_after` (3)
misses in view. At a low detection rate P_D that drops a real landmark before it is seen
again most of the time ((1 - P_a)^3 = 0.78 at MR.CLAM's P_a = 0.081). The candidate:
k = max(drop_after, ceil(ln 0.01 / ln(1 - P_a))), P_a = P_D * p_gate, so a real landmark
goes before its second sighting with probability <= 1% — 55 on MR.CLAM, 18 on Victoria
Park, 3 (unchanged) on every simulated world and Freiburg, which therefore cannot judge
it. Adopted for a filter iff over MR.CLAM dataset 7 robots 1-5 and Victoria Park (no ids,
the filter's default association; particle filters averaged over `--seeds`): (i) the
geometric mean of the aligned-ATE ratio k / 3 is <= 0.95, (ii) no recording worse by more
than 25 %, (iii) a filter meeting #17's Victoria Park bounds (<= 10 m, 120-200 landmarks)
still meets them.

    RAMF_DATA=DIR python experiments/miss_allowance_rule.py [--seeds 17,18,19,20]
        [--filters ekf,fastslam1,fastslam2,ramf] [--workers 2]
"""

from __future__ import annotations

import argparse
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import ramf
from ramf.datasets import load_mrclam, load_victoria

SOURCES = ("1", "2", "3", "4", "5", "victoria")
JOINT = ("ekf", "ukf")
FLOOR = 3  # drop_after's default


def allowance(detection: float, gate_probability: float = 0.99) -> int:
    """The misses after which a real landmark's chance of being dropped is <= 1 %."""
    p_a = detection * gate_probability
    return FLOOR if p_a >= 1 else max(FLOOR, math.ceil(math.log(0.01) / math.log(1 - p_a)))


def recording(source: str):
    data = Path(os.environ["RAMF_DATA"])
    if source == "victoria":
        return load_victoria(data / "victoria-park")
    return load_mrclam(data / "mrclam-dataset7", int(source))


def run(source: str, name: str, scaled: bool, seed: int) -> tuple[float, int]:
    rec = recording(source)
    k = allowance(rec.scenario.sensor.detection_probability) if scaled else FLOOR
    r = ramf.run(rec.scenario, name, seed=seed, landmark_existence="counts", drop_after=k)
    m = ramf.evaluate(r, rec.scenario, times=rec.times, reference=rec.reference)
    return m["ate_rmse_aligned_m"], m["landmarks_estimated"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="17,18,19,20")
    parser.add_argument("--filters", default="ekf,fastslam1,fastslam2,ramf")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    seeds = tuple(int(s) for s in args.seeds.split(","))
    filters = args.filters.split(",")
    jobs = [
        (src, n, scaled, s)
        for n in filters
        for src in SOURCES
        for scaled in (False, True)
        for s in ((1,) if n in JOINT else seeds)
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        out = list(pool.map(run, *zip(*jobs, strict=True)))
    cells: dict[tuple[str, str, bool], list[tuple[float, int]]] = {}
    for (src, n, scaled, _), v in zip(jobs, out, strict=True):
        cells.setdefault((n, src, scaled), []).append(v)
    print("| filter | aligned ATE m, 3 → k: MR.CLAM 1-5, Victoria Park | Victoria Park "
          "landmarks | geometric mean | worst | verdict |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- |")
    for n in filters:
        ate = {(src, sc): np.mean([a for a, _ in cells[(n, src, sc)]])
               for src in SOURCES for sc in (False, True)}  # fmt: skip
        vp_lm = [np.mean([m for _, m in cells[(n, "victoria", sc)]]) for sc in (False, True)]
        ratios = [ate[(src, True)] / ate[(src, False)] for src in SOURCES]
        geomean = math.exp(np.mean(np.log(ratios)))
        solved = [ate[("victoria", sc)] <= 10 and 120 <= vp_lm[int(sc)] <= 200
                  for sc in (False, True)]  # fmt: skip
        ok = geomean <= 0.95 and max(ratios) <= 1.25 and (solved[1] or not solved[0])
        pairs = " · ".join(f"{ate[(s, False)]:.3g} → {ate[(s, True)]:.3g}" for s in SOURCES)
        print(
            f"| {n} | {pairs} | {vp_lm[0]:.0f} → {vp_lm[1]:.0f} | {geomean:.3f} "
            f"| {max(ratios):.2f} | {'adopt' if ok else 'keep 3'} |"
        )


if __name__ == "__main__":
    main()
