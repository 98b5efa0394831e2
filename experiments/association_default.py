"""The simulated half of the association rule: each filter's JCBB against ML on the suite
and paper sweeps (the real-data half: experiments/datasets_association.py).

    ramf sweep suite --out sweeps/suite
    ramf sweep experiments/sweeps/paper-association.toml --out sweeps/paper-association
    python experiments/association_default.py sweeps/suite sweeps/paper-association
    python experiments/association_default.py --tables sweeps/suite sweeps/paper-association

The rule (docs/results.md, "Association"): for each filter, JCBB against ML paired on
equal seeds, on every world and three measures (association errors, ATE, aligned map),
a paired t-test each, Holm-Bonferroni over the filter's tests at 5%. JCBB is the default
may be the default when no test finds it worse and at least one finds it better (and the
recordings agree); otherwise ML, the simpler method, stays.
"""

from __future__ import annotations

import collections
import sys
from pathlib import Path

from scipy import stats

from ramf.sweep import read_rows

MEASURES = ("association_errors", "ate_rmse_m", "map_rmse_aligned_m")
ALPHA = 0.05


def method(row: dict) -> str:
    return "ids" if row["known_correspondences"] else row["association"]


def read(folders: list[str]) -> dict[tuple[str, str], dict[tuple[str, int], dict]]:
    """(estimator, world) -> (method, seed) -> row."""
    cells: dict[tuple[str, str], dict[tuple[str, int], dict]] = collections.defaultdict(dict)
    for folder in folders:
        for r in read_rows(Path(folder) / "results.parquet"):
            if r["error"] is None and r["estimator"] != "dr":
                world = Path(r["scenario"]).stem
                cells[(r["estimator"], world)][(method(r), r["seed"])] = r
    return cells


def mean(rows: list[dict], key: str) -> float:
    v = [r[key] for r in rows if r[key] is not None]
    return sum(v) / len(v) if v else float("nan")


def tables(folders: list[str]) -> None:
    """Markdown, one table per world: each filter's means with ML, JCBB and the true ids."""
    cells = read(folders)
    worlds = sorted({w for _, w in cells})
    for world in worlds:
        seeds = {s for (e, w), runs in cells.items() if w == world for _, s in runs}
        print(
            f"\n| {world}, {len(seeds)} seeds | ATE m: ML / JCBB / ids | map aligned m: ML / "
            "JCBB / ids | assoc. errors: ML / JCBB | duplicates: ML / JCBB | spurious: ML / "
            "JCBB |"
        )
        print("| --- | --- | --- | --- | --- | --- |")
        for (estimator, w), runs in sorted(cells.items()):
            if w != world:
                continue
            by = {m: [r for (mm, _), r in runs.items() if mm == m] for m in ("ml", "jcbb", "ids")}

            def cols(key: str, methods: tuple[str, ...], digits: str, by: dict = by) -> str:
                return " / ".join(format(mean(by[m], key), digits) for m in methods)

            print(
                f"| {estimator} | {cols('ate_rmse_m', ('ml', 'jcbb', 'ids'), '.2f')} | "
                f"{cols('map_rmse_aligned_m', ('ml', 'jcbb', 'ids'), '.2f')} | "
                f"{cols('association_errors', ('ml', 'jcbb'), '.1f')} | "
                f"{cols('landmarks_duplicate', ('ml', 'jcbb'), '.1f')} | "
                f"{cols('landmarks_spurious', ('ml', 'jcbb'), '.1f')} |"
            )


def main(folders: list[str]) -> None:
    cells = read(folders)
    tests = collections.defaultdict(list)  # filter -> (world, measure, mean diff, p)
    for (estimator, world), runs in sorted(cells.items()):
        seeds = sorted({s for m, s in runs if m == "ml" and ("jcbb", s) in runs})
        for measure in MEASURES:
            pairs = [(runs[("jcbb", s)][measure], runs[("ml", s)][measure]) for s in seeds]
            diff = [a - b for a, b in pairs if a is not None and b is not None]
            if len(diff) < 2 or not any(diff):
                p = 1.0
            else:
                p = float(stats.ttest_1samp(diff, 0).pvalue)
            tests[estimator].append((world, measure, sum(diff) / max(len(diff), 1), p))
    for estimator, rows in tests.items():
        # Holm: the k-th smallest p is compared with alpha / (m - k).
        order = sorted(range(len(rows)), key=lambda i: rows[i][3])
        significant = set()
        for k, i in enumerate(order):
            if rows[i][3] > ALPHA / (len(rows) - k):
                break
            significant.add(i)
        worse = [rows[i] for i in significant if rows[i][2] > 0]
        better = [rows[i] for i in significant if rows[i][2] < 0]
        verdict = "JCBB passes" if better and not worse else "ML stays"
        print(f"{estimator}: {verdict} ({len(rows)} tests)")
        for label, found in (("JCBB better", better), ("JCBB worse", worse)):
            for world, measure, d, p in sorted(found):
                print(f"    {label}: {world} {measure} {d:+.3f} (p = {p:.1e})")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    if sys.argv[1] == "--tables":
        tables(sys.argv[2:])
    else:
        main(sys.argv[1:])
