"""FastSLAM's resampling threshold: the evidence and the rule (docs/results.md, "FastSLAM's
resampling threshold").

Reads the two sweeps' results (experiments/sweeps/fastslam-resampling.toml and
fastslam-resampling-suite.toml), pairs each candidate threshold with the default 0.5 by
seed in every cell (world × ids) and prints the mean difference ± its paired standard
error in ATE and aligned map; runs the recordings (MR.CLAM dataset 7 robots 1-5, Victoria
Park; default association, seeds 1-4) and prints each candidate's geometric-mean aligned
ATE ratio to 0.5; then applies the rule written in the sweep files before the numbers.

    ramf sweep experiments/sweeps/fastslam-resampling.toml --out A
    ramf sweep experiments/sweeps/fastslam-resampling-suite.toml --out B
    RAMF_DATA=DIR python experiments/fastslam_resampling.py A B [--recording-seeds 4]
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import ramf
from ramf import datasets as D
from ramf import sources
from ramf.sweep import read_rows

DEFAULT = 0.5
FILTERS = ("fastslam1", "fastslam2")
METRICS = {"ate": "ate_rmse_m", "map": "map_rmse_aligned_m"}
SIGNIFICANT = 2.0  # paired standard errors


def paired(rows: list[dict]) -> dict[tuple, dict[float, dict[int, dict[str, float]]]]:
    """{(filter, world, ids): {threshold: {seed: {metric: value}}}}; failed runs as inf."""
    out: dict[tuple, dict[float, dict[int, dict[str, float]]]] = {}
    for r in rows:
        cell = (r["estimator"], Path(r["scenario"]).stem, bool(r["known_correspondences"]))
        values = {k: math.inf if r["error"] else r[c] for k, c in METRICS.items()}
        out.setdefault(cell, {}).setdefault(r["resample_threshold"], {})[r["seed"]] = values
    return out


def difference(
    candidate: dict[int, dict[str, float]], default: dict[int, dict[str, float]], metric: str
) -> tuple[float, float, int]:
    """Mean paired difference candidate − default, its standard error, and the pairs."""
    seeds = sorted(set(candidate) & set(default))
    d = np.array([candidate[s][metric] - default[s][metric] for s in seeds])
    if not np.all(np.isfinite(d)):
        return math.inf, 0.0, len(seeds)
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(len(d))), len(seeds)


def resampling_rates(world: str, seed: int) -> list[float]:
    """Each filter's fraction of the run's scans with readings after which its particles
    resampled, at the threshold 0.5."""
    scenario = sources.load(world, seed)
    scans = len(np.unique(scenario.observations[:, 0]))
    runs = (ramf.run(scenario, f, seed=seed, resample_threshold=DEFAULT) for f in FILTERS)
    return [r.diagnostics["resamplings"] / scans for r in runs]


@functools.cache  # a worker runs many jobs on each recording: read it once
def recording(directory: str, robot: int) -> D.Recording:
    """MR.CLAM robot `robot` of `directory`, or Victoria Park for robot 0."""
    return D.load_victoria(directory) if robot == 0 else D.load_mrclam(directory, robot)


def recording_ate(job: tuple[str, int, str, float, int]) -> float:
    """Aligned ATE of one recorded run (MR.CLAM: against its motion capture; Victoria Park:
    against GPS at the laser)."""
    directory, robot, name, threshold, seed = job
    rec = recording(directory, robot)
    try:
        r = ramf.run(rec.scenario, name, seed=seed, resample_threshold=threshold)
    except ramf.errors.RamfError:
        return math.inf
    ate = ramf.evaluate(r, rec.scenario, times=rec.times, reference=rec.reference)
    return ate["ate_rmse_aligned_m"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path, help="the sweeps' --out folders")
    parser.add_argument("--recording-seeds", type=int, default=4, help="0: the sweeps only")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    data = Path(os.environ.get("RAMF_DATA", ""))
    if not (data / "mrclam-dataset7").is_dir() or not (data / "victoria-park").is_dir():
        print(
            "set RAMF_DATA to the folder holding mrclam-dataset7/, victoria-park/", file=sys.stderr
        )
        return 2
    rows = [r for d in args.results for r in read_rows(d / "results.parquet")]
    cells = paired(rows)
    thresholds = sorted({t for c in cells.values() for t in c} - {DEFAULT})

    print("Mean paired difference against 0.5 (± s.e.), m; * beyond 2 s.e.\n")
    print(
        "| filter | world | ids | n | "
        + " | ".join(f"{t:g} ATE | {t:g} map" for t in thresholds)
        + " |"
    )
    print("|---" * (4 + 2 * len(thresholds)) + "|")
    worse = {(f, t): [] for f in FILTERS for t in thresholds}
    better = {(f, t): [] for f in FILTERS for t in thresholds}
    for (name, world, known), by_threshold in sorted(cells.items()):
        entries, n = [], 0
        for t in thresholds:
            for metric in METRICS:
                mean, se, n = difference(by_threshold[t], by_threshold[DEFAULT], metric)
                flag = abs(mean) > SIGNIFICANT * se
                if flag:
                    (worse if mean > 0 else better)[name, t].append(f"{world}/{metric}")
                entries.append(f"{mean:+.3f} ± {se:.3f}{'*' if flag else ''}")
        ids = "known" if known else "default"
        print(f"| {name} | {world} | {ids} | {n} | " + " | ".join(entries) + " |")

    worlds = sorted({r["scenario"] for r in rows})
    print(f"\nResamplings per scan with readings at {DEFAULT:g}, seeds 0-4, default association\n")
    print("| world | " + " | ".join(FILTERS) + " |")
    print("|---" * (1 + len(FILTERS)) + "|")
    for world in worlds:
        rates = np.mean([resampling_rates(world, s) for s in range(5)], axis=0)
        print(f"| {Path(world).stem} | " + " | ".join(f"{r:.2f}" for r in rates) + " |")

    if args.recording_seeds == 0:  # no recordings, no rule
        return 0
    seeds = range(1, args.recording_seeds + 1)
    recordings = [(str(data / "mrclam-dataset7"), k) for k in range(1, 6)]
    recordings.append((str(data / "victoria-park"), 0))
    jobs = [
        (d, k, f, t, s)
        for d, k in recordings
        for f in FILTERS
        for t in [DEFAULT, *thresholds]
        for s in seeds
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        ates = dict(zip(jobs, pool.map(recording_ate, jobs), strict=True))
    print(
        f"\nRecordings (default association, seeds 1-{args.recording_seeds}): "
        "aligned ATE, m, mean over seeds\n"
    )
    print("| filter | recording | " + " | ".join(f"{t:g}" for t in [DEFAULT, *thresholds]) + " |")
    print("|---" * (3 + len(thresholds)) + "|")
    ratios = {(f, t): [] for f in FILTERS for t in thresholds}
    for d, k in recordings:
        label = "victoria-park" if k == 0 else f"mrclam7 robot {k}"
        for f in FILTERS:
            mean = {
                t: np.mean([ates[d, k, f, t, s] for s in seeds]) for t in [DEFAULT, *thresholds]
            }
            for t in thresholds:
                ratios[f, t].append(mean[t] / mean[DEFAULT])
            print(
                f"| {f} | {label} | "
                + " | ".join(f"{mean[t]:.3f}" for t in [DEFAULT, *thresholds])
                + " |"
            )

    print("\nThe rule")
    for f in FILTERS:
        adoptable = []
        for t in thresholds:
            geomean = float(np.exp(np.mean(np.log(ratios[f, t]))))
            ok = not worse[f, t] and bool(better[f, t]) and geomean <= 1.0
            print(
                f"- {f} {t:g}: worse in {len(worse[f, t])} ({', '.join(worse[f, t]) or '-'}), "
                f"better in {len(better[f, t])} ({', '.join(better[f, t]) or '-'}), "
                f"recordings geomean ratio {geomean:.3f}: {'adoptable' if ok else 'no'}"
            )
            if ok:
                adoptable.append(t)
        sim2_map = {
            known: {t: np.mean([v["map"] for v in runs.values()]) for t, runs in by_t.items()}
            for known, by_t in ((k, cells[f, "paper-sim2", k]) for k in (False, True))
        }
        for t in [DEFAULT, *thresholds]:
            ml, ids = sim2_map[False][t], sim2_map[True][t]
            print(
                f"  Sim II map at {t:g}: {ml:.3f} m default association, "
                f"{ids:.3f} m ids ({ml / ids:.2f}×)"
            )
        choice = min(adoptable, key=lambda t: sim2_map[False][t], default=DEFAULT)
        print(f"  => {f}: {choice:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
