"""The evaluation grid of the RAMF issue (#15): every cell where `ramf` must hold.

    python experiments/ramf_grid.py [--seeds 30] [--first-seed 0] [--variant NAME=JSON ...]
        [--others ekf,fastslam1,fastslam2,dr] [--jobs 2]

Cells: paper Sim I and Sim II × {360°, 180°} × {known ids, default association} (seeds
F..F+N-1, F = --first-seed); the association suite's six worlds × the same two; with
RAMF_DATA set, MR.CLAM dataset 7 robots 1-5 and Freiburg (one run each; particle filters
seed F + 1) × the same two. A fresh --first-seed confirms a verdict on seeds it never saw.
Estimators: UKF-SLAM, `ramf-paper`, `ramf`, and each `--variant` (a name and the
`ramf_options` of `ramf` as JSON, e.g. `--variant 'no-pose-floor={"pose_floor": false}'`;
the keys `association` and `constellation` go to the estimator's own options instead, and
apply to the default-association cells only); `--others` adds estimators as columns, each with
its own defaults, that no test judges.

Per cell: mean ATE (aligned for the recordings), mean aligned map RMSE, the median of the
runs' median pose NEES, runs whose NEES exceeds 1e6; then the issue's tests for `ramf` and
each variant: ATE and map ≤ `ramf-paper`'s, ATE ≤ 1.1× and map ≤ 1.25× UKF-SLAM's, no
divergence (ATE > 2× UKF-SLAM's), median NEES ≤ 3× UKF-SLAM's; last, per estimator, the
keys of the rule that chooses `ramf`'s defaults (docs/ramf.md), in its order; and, for
the simulated cells, whether `ramf` and each variant is worse than `ramf-paper` beyond
chance: the paired difference of each seed's ATE and map, a one-sided paired t-test per
cell and metric, Holm-corrected over all of them at 0.05 (reported, not part of the rule;
a recording cell is one run and is not tested).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import variants
from paper_claim import scenario
from scipy import stats

import ramf
from ramf.datasets import load_freiburg, load_mrclam
from ramf.scenarios import suite_worlds

SUITE = suite_worlds()  # by name, loaded once
BASE = {"ukf": ("ukf", None), "ramf-paper": ("ramf-paper", None), "ramf": ("ramf", None)}


def cells(seeds: int, first: int = 0) -> list[tuple[str, str, int]]:
    """(cell name, source, seed) for every run of the grid."""
    out = []
    block = range(first, first + seeds)
    for known in ("known", "default"):
        for sim in (1, 2):
            for fov in (360, 180):
                out += [(f"sim{sim}-{fov}-{known}", f"paper:{sim}:{fov}", s) for s in block]
        for world in SUITE:
            out += [(f"{world}-{known}", f"suite:{world}", s) for s in block]
        if os.environ.get("RAMF_DATA"):
            out += [(f"mrclam{k}-{known}", f"mrclam:{k}", first + 1) for k in range(1, 6)]
            if known == "known":  # Freiburg's readings carry ids; without them: the same
                out.append(("freiburg-known", "freiburg:", first + 1))
    return out


def load(source: str, seed: int) -> tuple[ramf.Scenario, object, object]:
    kind, _, rest = source.partition(":")
    data = Path(os.environ.get("RAMF_DATA", "."))
    if kind == "paper":
        sim, fov = rest.split(":")
        return scenario(int(sim), seed, float(fov)), None, None
    if kind == "suite":
        return SUITE[rest].simulate(seed), None, None
    rec = load_mrclam(data / "mrclam-dataset7", int(rest)) if kind == "mrclam" else None
    rec = rec or load_freiburg(data / "freiburg-course")
    return rec.scenario, rec.times, rec.reference


def one(job: tuple[str, str, int, str, str, str | None]) -> tuple[str, str, dict]:
    cell, source, seed, label, estimator, options = job
    s, times, reference = load(source, seed)
    known = cell.endswith("-known")
    estimator_options, ramf_options = variants.split(options)
    if known:  # known ids: no association to choose
        estimator_options = {}
    try:
        r = ramf.run(
            s,
            estimator,
            seed=seed,
            known_correspondences=known,
            ramf_options=ramf_options,
            **estimator_options,
        )
        m = ramf.evaluate(r, s, times=times, reference=reference)
    except ramf.errors.RamfError as e:
        return cell, label, {"error": str(e)}
    ate = m["ate_rmse_aligned_m"] if source.startswith(("mrclam", "freiburg")) else m["ate_rmse_m"]
    return cell, label, {"ate": ate, "map": m["map_rmse_aligned_m"], "nees": m["nees_pose_median"]}


def summarize(runs: list[dict]) -> dict:
    def mean(key: str) -> float:
        v = [r[key] for r in runs if r.get(key) is not None]
        return sum(v) / len(v) if v else math.nan

    nees = [r["nees"] for r in runs if r.get("nees") is not None]
    return {
        "ate": mean("ate"),
        "map": mean("map"),
        "nees": statistics.median(nees) if nees else math.nan,
        "collapses": sum(n > 1e6 for n in nees),
        "errors": sum("error" in r for r in runs),
    }


def holds(a: float, b: float) -> bool:
    """a ≤ b, or nothing to compare (a value missing: no truth, no map)."""
    return math.isnan(a) or math.isnan(b) or a <= b


def paired_losses(
    results: dict[tuple[str, str], list[dict]], label: str
) -> list[tuple[str, str, float, float, float]]:
    """(cell, metric, mean difference, its s.e., one-sided p) of `label` against `ramf-paper`
    in every simulated cell and metric whose mean difference is positive (a loss); the runs
    of one cell are in seed order for every estimator."""
    out = []
    for (cell, name), runs in results.items():
        paper = results[(cell, "ramf-paper")]
        if name != label or len(runs) < 2:
            continue
        for metric in ("ate", "map"):
            pairs = [(a.get(metric), b.get(metric)) for a, b in zip(runs, paper, strict=True)]
            d = [a - b for a, b in pairs if a is not None and b is not None]
            if len(d) < 2 or statistics.fmean(d) <= 0:
                continue
            se = statistics.stdev(d) / math.sqrt(len(d))
            p = stats.ttest_1samp(d, 0.0, alternative="greater").pvalue if se > 0 else 0.0
            out.append((cell, metric, statistics.fmean(d), se, float(p)))
    return out


def holm_rejected(p_values: list[float], tests: int, alpha: float = 0.05) -> int:
    """How many of `p_values` Holm's step-down rejects among `tests` tests in all (the
    others, not listed, are not losses and are taken as not rejected)."""
    rejected = 0
    for k, p in enumerate(sorted(p_values)):
        if p > alpha / (tests - k):
            break
        rejected += 1
    return rejected


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=30)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--variant", action="append", default=[], metavar="NAME=JSON")
    p.add_argument(
        "--others",
        default="",
        metavar="LIST",
        help="comma-separated estimators shown beside the three with their defaults, not tested",
    )
    args = p.parse_args()
    others = [n for n in args.others.split(",") if n]
    if unknown := set(others) - set(ramf.estimators()):
        p.error(f"--others: unknown {', '.join(sorted(unknown))}")
    estimators = dict(BASE) | {n: (n, None) for n in others}
    for name, options in variants.parse(args.variant).items():
        estimators[name] = ("ramf", options)
    jobs = [
        (cell, source, seed, label, est, opts)
        for cell, source, seed in cells(args.seeds, args.first_seed)
        for label, (est, opts) in estimators.items()
    ]
    results: dict[tuple[str, str], list[dict]] = {}
    with ProcessPoolExecutor(args.jobs) as pool:
        for cell, label, r in pool.map(one, jobs, chunksize=8):
            results.setdefault((cell, label), []).append(r)
    table = {k: summarize(v) for k, v in results.items()}
    names = list(estimators)
    print("| cell | " + " | ".join(f"{n}: ATE / map / NEES med (>1e6)" for n in names) + " |")
    print("| --- " * (len(names) + 1) + "|")
    # Per variant, (cell, the tests it fails there; or the count of failed runs).
    misses: dict[str, list[tuple[str, list[str] | int]]] = {
        n: [] for n in names if n not in ("ukf", "ramf-paper", *others)
    }
    for cell in dict.fromkeys(c for c, _ in table):
        row = [table[(cell, n)] for n in names]
        cols = [f"{t['ate']:.3g} / {t['map']:.3g} / {t['nees']:.3g} ({t['collapses']})"
                for t in row]  # fmt: skip
        print(f"| {cell} | " + " | ".join(cols) + " |")
        ukf, paper = table[(cell, "ukf")], table[(cell, "ramf-paper")]
        for n in misses:
            t = table[(cell, n)]
            if t["errors"]:
                misses[n].append((cell, t["errors"]))
                continue
            failed = [
                test
                for test, ok in (
                    ("ATE > ramf-paper", holds(t["ate"], paper["ate"])),
                    ("map > ramf-paper", holds(t["map"], paper["map"])),
                    ("ATE > 1.1 UKF", holds(t["ate"], 1.1 * ukf["ate"])),
                    ("map > 1.25 UKF", holds(t["map"], 1.25 * ukf["map"])),
                    ("diverges", holds(t["ate"], 2 * ukf["ate"])),
                    ("NEES > 3 UKF", holds(t["nees"], 3 * ukf["nees"])),
                )
                if not ok
            ]
            if failed:
                misses[n].append((cell, failed))
    for n, cells_missed in misses.items():
        print(f"\n{n}: {len(cells_missed)} of {len(table) // len(names)} cells miss")
        for cell, failed in cells_missed:
            why = f"{failed} runs failed" if isinstance(failed, int) else ", ".join(failed)
            print(f"  {cell}: {why}")
    print("\nThe defaults rule's keys (docs/ramf.md), in its order:\n")
    print(
        "| `ramf` variant | divergent | worse than `ramf-paper` | NEES > 3× UKF-SLAM "
        "| worst ATE ÷ UKF-SLAM |"
    )
    print("| --- | --- | --- | --- | --- |")
    for n, cells_missed in misses.items():
        tests = [failed for _, failed in cells_missed if not isinstance(failed, int)]
        ratios = [
            (table[(cell, n)]["ate"] / table[(cell, "ukf")]["ate"], cell)
            for cell in dict.fromkeys(c for c, _ in table)
            if table[(cell, "ukf")]["ate"] > 0  # nan (no pose truth) compares false
        ]
        ratio, cell = max(ratios, default=(math.nan, "–"))
        print(
            f"| {n} | {sum('diverges' in f for f in tests)} "
            f"| {sum(any(x.endswith('ramf-paper') for x in f) for f in tests)} "
            f"| {sum('NEES > 3 UKF' in f for f in tests)} | {ratio:.2f} ({cell}) |"
        )
    simulated = sum(1 for (c, n), v in results.items() if n == "ramf-paper" and len(v) > 1)
    print("\nWorse than `ramf-paper` beyond chance (simulated cells; paired one-sided t-tests,")
    print(f"Holm over {2 * simulated} tests a variant: ATE and map in {simulated} cells):")
    for n in misses:
        losses = paired_losses(results, n)
        rejected = holm_rejected([p for *_, p in losses], 2 * simulated)
        print(f"\n{n}: {len(losses)} losses on the mean, {rejected} beyond chance")
        for cell, metric, d, se, p in sorted(losses, key=lambda x: x[-1]):
            print(f"  {cell} {metric}: +{d:.3g} ± {se:.2g} m, p = {p:.2g}")


if __name__ == "__main__":
    main()
