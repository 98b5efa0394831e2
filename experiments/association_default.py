"""Chooses each filter's default association method from the suite and paper sweeps.

    ramf sweep suite --out sweeps/suite
    ramf sweep experiments/sweeps/paper-association.toml --out sweeps/paper-association
    python experiments/association_default.py sweeps/suite sweeps/paper-association

The rule (docs/results.md, "Association"): for each filter, JCBB against ML paired on
equal seeds, on every world and three measures (association errors, ATE, aligned map),
a paired t-test each, Holm-Bonferroni over the filter's tests at 5%. JCBB is the default
when no test finds it worse and at least one finds it better; otherwise ML, the simpler
method, stays.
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


def main(folders: list[str]) -> None:
    cells: dict[tuple[str, str], dict[tuple[str, int], dict]] = collections.defaultdict(dict)
    for folder in folders:
        for r in read_rows(Path(folder) / "results.parquet"):
            if r["error"] is None and r["estimator"] != "dr":
                world = Path(r["scenario"]).stem
                cells[(r["estimator"], world)][(method(r), r["seed"])] = r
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
        choice = "jcbb" if better and not worse else "ml"
        print(f"{estimator}: default {choice} ({len(rows)} tests)")
        for label, found in (("JCBB better", better), ("JCBB worse", worse)):
            for world, measure, d, p in sorted(found):
                print(f"    {label}: {world} {measure} {d:+.3f} (p = {p:.1e})")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
