"""One experiment: a scenario, several estimators, their metrics and output files.

This is what ``ramf run`` does; it is here so that scripts can do the same.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import __version__, _core
from .datasets import Recording
from .errors import InputError, RamfError
from .metrics import METRICS, evaluate, landmarks_observed
from .output import (
    RUN_MARKER,
    check_run_folder,
    map_csv_text,
    replacing,
    summary_json,
    tum_text,
    write_atomic,
    write_run_folder,
)
from .runner import check_options, option_defaults, run

REFERENCE = "gtsam"
"""The smoothing reference's name in filter lists (optional extra ``ramf[gtsam]``)."""


def parse_filters(text: str | Sequence[str]) -> list[str]:
    """A comma list (or sequence) of estimator names, checked, duplicates refused."""
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    known = [*_core.estimators(), REFERENCE]
    if not names or any(not n for n in names):
        raise InputError("--filters: empty filter name")
    for n in names:
        if n not in known:
            raise InputError(f"--filters: unknown filter '{n}' (available: {', '.join(known)})")
    if len(set(names)) != len(names):
        raise InputError("--filters: a filter is listed twice")
    if REFERENCE in names:
        from .smoothing import INSTALL_HINT, available

        if not available():
            raise InputError(f"--filters: {INSTALL_HINT}")
    return names


def run_experiment(
    source: _core.Scenario | Recording,
    filters: Sequence[str],
    *,
    seed: int,
    particles: int | None = None,
    known_correspondences: bool = False,
    association: str | None = None,
    constellation: bool | None = None,
    landmark_existence: str | None = None,
    out: Path | None = None,
    plot: bool = True,
    progress: bool = False,
    rerun: Path | None = None,
) -> dict[str, Any]:
    """Runs each filter on a scenario or a recorded dataset; writes the output files to
    ``out`` if given, and a Rerun recording to ``rerun`` (:mod:`ramf.recording`).
    ``progress`` shows a bar per filter on runs of 10,000 steps or more.

    ``particles`` None takes the core's default, ``association`` (``"ml"`` or ``"jcbb"``),
    ``constellation`` and ``landmark_existence`` (``"counts"`` or ``"evidence"``) None each
    filter's own; each filter's entry in the summary says which it used.
    Returns the summary (the content of summary.json).
    """
    if particles is None:
        particles = int(option_defaults()["particles"])  # type: ignore[call-overload]
    if isinstance(source, Recording):
        recording, scenario = source, source.scenario
    else:
        recording, scenario = None, source
    has_ids = bool((scenario.observations[:, 3] >= 0).any())
    if known_correspondences and not has_ids:
        raise InputError(f"--known-correspondences: {scenario.name} has no landmark ids")
    for name in filters:
        if name != REFERENCE:
            check_options(
                name,
                seed=seed,
                particles=particles,
                **_association(association, constellation, landmark_existence),
            )
    if out is not None:
        check_run_folder(out)
    if rerun is not None:
        from . import recording as rerun_recording

        rerun_recording.check(rerun)
    times = recording.times if recording else None
    reference = recording.reference if recording else None
    results, metrics = [], {}
    for name in filters:
        # One filter's failure is recorded, and never costs the others their results.
        try:
            options = {
                "particles": particles,
                "known_correspondences": known_correspondences,
                **_association(association, constellation, landmark_existence),
            }
            r = _run_one(scenario, name, seed, options, progress)
        except Exception as e:  # noqa: BLE001 - stored in summary.json, reported by the CLI
            metrics[name] = {**dict.fromkeys(m.key for m in METRICS), "error": _message(e)}
            continue
        results.append(r)
        metrics[name] = {
            **evaluate(r, scenario, times=times, reference=reference),
            "association": _method(name, association, known_correspondences),
            "constellation": _constellation(name, constellation, known_correspondences),
            **_existence(name, landmark_existence, known_correspondences),
            "diagnostics": r.diagnostics,
            "error": None,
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
    }
    if recording is not None:
        summary["source"] = recording.source
        summary["dropped"] = recording.dropped
        summary["corrections"] = recording.corrections
        summary["reference"] = "gps" if reference is not None else None
    summary["filters"] = metrics

    def write(folder: Path) -> None:
        for r in results:
            write_atomic(folder / f"{r.estimator}.tum", tum_text(r, times))
            write_atomic(folder / f"{r.estimator}_map.csv", map_csv_text(r))
        if plot and results:
            from .plot import figure

            figure(
                scenario, results, metrics, folder / "figure.png", reference=reference, times=times
            )
        write_atomic(folder / RUN_MARKER, summary_json(summary))

    if out is not None:
        write_run_folder(out, write)
    if rerun is not None:
        with replacing(rerun) as tmp:
            rerun_recording.record(tmp, scenario, results)
    return summary


def _association(
    method: str | None, constellation: bool | None = None, existence: str | None = None
) -> dict[str, Any]:
    """The association keywords: none (each filter's default) for those not chosen."""
    chosen = {
        "association": method,
        "constellation": constellation,
        "landmark_existence": existence,
    }
    return {k: v for k, v in chosen.items() if v is not None}


def _method(name: str, method: str | None, known_correspondences: bool) -> str | None:
    """What filter ``name`` associated with: "known" ids, the chosen or its default
    method, or None for the ones that associate nothing (dr) or smooth (gtsam)."""
    if name in ("dr", REFERENCE):
        return None
    if known_correspondences:
        return "known"
    return method or str(option_defaults(name)["association"])


def _constellation(name: str, chosen: bool | None, known_correspondences: bool) -> bool | None:
    """Whether filter ``name`` matched constellations: None where nothing is associated."""
    if _method(name, None, known_correspondences) in (None, "known"):
        return None
    return bool(option_defaults(name)["constellation"]) if chosen is None else chosen


def _existence(name: str, chosen: str | None, known_correspondences: bool) -> dict[str, Any]:
    """How filter ``name`` kept its landmarks (``landmark_existence`` and its
    ``existence_concentration``): None where nothing is associated."""
    if _method(name, None, known_correspondences) in (None, "known"):
        return {"landmark_existence": None, "existence_concentration": None}
    own = option_defaults(name)
    return {
        "landmark_existence": chosen or own["landmark_existence"],
        "existence_concentration": own["existence_concentration"],
    }


def failed(summary: dict[str, Any]) -> dict[str, str]:
    """The filters of a summary that failed, with their errors."""
    return {n: m["error"] for n, m in summary["filters"].items() if m.get("error")}


def _message(e: Exception) -> str:
    return str(e) if isinstance(e, RamfError) else f"{type(e).__name__}: {e}"


def _run_one(
    scenario: _core.Scenario,
    name: str,
    seed: int,
    options: dict[str, Any],
    progress: bool,
) -> Any:
    """One estimator's run with ``options`` (the smoothing reference included), with a
    progress bar."""
    if name == REFERENCE:
        from .smoothing import final_map_associations, smooth

        if (scenario.observations[:, 3] >= 0).any():
            return smooth(scenario)
        # No true ids: the reference takes EKF-SLAM's associations to the landmarks of its
        # final map (not the tentative ones it dropped) and starts from its path.
        chosen = _association(
            options.get("association"),
            options.get("constellation"),
            options.get("landmark_existence"),
        )
        ekf = run(scenario, "ekf", seed=seed, **chosen)
        labels = final_map_associations(ekf)
        return smooth(scenario, associations=labels, initial_poses=ekf.poses)
    bar = None
    if progress and scenario.steps >= 10_000:
        from tqdm import tqdm

        bar = tqdm(total=scenario.steps, desc=name, unit="step", leave=False)
    try:
        return run(
            scenario,
            name,
            seed=seed,
            **options,
            progress=(lambda k: bar.update(k - bar.n)) if bar is not None else None,
        )
    finally:
        if bar is not None:
            bar.close()
