"""One experiment: a scenario, several estimators, their metrics and output files.

This is what ``ramf run`` does; it is here so that scripts can do the same.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import __version__, _core, run
from .errors import InputError
from .metrics import evaluate, landmarks_observed
from .output import map_csv_text, summary_json, tum_text, write_atomic


def parse_filters(text: str | Sequence[str]) -> list[str]:
    """A comma list (or sequence) of estimator names, checked, duplicates refused."""
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    known = _core.estimators()
    if not names or any(not n for n in names):
        raise InputError("--filters: empty filter name")
    for n in names:
        if n not in known:
            raise InputError(f"--filters: unknown filter '{n}' (available: {', '.join(known)})")
    if len(set(names)) != len(names):
        raise InputError("--filters: a filter is listed twice")
    return names


def run_experiment(
    scenario: _core.Scenario,
    filters: Sequence[str],
    *,
    seed: int,
    particles: int = 200,
    known_correspondences: bool = False,
    out: Path | None = None,
    plot: bool = True,
) -> dict[str, Any]:
    """Runs each filter on ``scenario``; writes the output files to ``out`` if given.

    Returns the summary (the content of summary.json).
    """
    results = [
        run(
            scenario,
            name,
            particles=particles,
            seed=seed,
            known_correspondences=known_correspondences,
        )
        for name in filters
    ]
    metrics = {
        r.estimator: {**evaluate(r, scenario), "diagnostics": r.diagnostics} for r in results
    }
    summary: dict[str, Any] = {
        "ramf_version": __version__,
        "scenario": scenario.name,
        "seed": seed,
        "steps": scenario.steps,
        "landmarks_true": len(scenario.landmarks),
        "landmarks_observed": landmarks_observed(scenario),
        "particles": particles,
        "known_correspondences": known_correspondences,
        "filters": metrics,
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        for r in results:
            write_atomic(out / f"{r.estimator}.tum", tum_text(r))
            write_atomic(out / f"{r.estimator}_map.csv", map_csv_text(r))
        if plot:
            from .plot import figure

            tmp = out / ".figure.png.tmp.png"
            figure(scenario, results, metrics, tmp)
            os.replace(tmp, out / "figure.png")
        write_atomic(out / "summary.json", summary_json(summary))
    return summary
