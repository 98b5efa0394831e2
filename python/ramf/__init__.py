"""ramf: planar landmark SLAM with the Relative-Absolute Map Filter and its baselines.

Quick start::

    import ramf
    scenario = ramf.paper_scenario(sim=2, seed=1)     # the paper's Sim II
    result = ramf.run(scenario, "dr", seed=0)          # dead reckoning
    metrics = ramf.evaluate(result, scenario)          # the keys of summary.json

Arrays are numpy, lengths metres, angles radians. Estimators: :func:`estimators`.
"""

from __future__ import annotations

from . import _core
from ._core import (
    Filter,
    MotionModel,
    Path,
    RangeBearingSensor,
    RunResult,
    Scenario,
    World,
    paper_world,
)
from .errors import InputError, NumericalError, RamfError, ScenarioError
from .metrics import evaluate
from .scenarios import load_scenario, load_world, paper_scenario

__version__: str = _core.__version__

PAPER_COMPARISON: tuple[str, ...] = ("dr", "ukf", "fastslam1", "ramf")
"""The filters of the paper's figures, in panel order."""


def estimators() -> list[str]:
    """The names :func:`run` and :class:`Filter` accept."""
    return list(_core.estimators())


def run(
    scenario: Scenario,
    estimator: str = "dr",
    *,
    particles: int = 200,
    seed: int = 0,
    known_correspondences: bool = False,
) -> RunResult:
    """Runs one estimator over a whole scenario (the loop runs in Rust).

    Args:
        scenario: from :func:`paper_scenario`, :func:`load_scenario` or
            :meth:`Scenario.from_arrays`.
        estimator: a name from :func:`estimators`.
        particles: particle count of the particle filters (ignored by the others).
        seed: seeds the estimator's own random draws (independent of the scenario's noise).
        known_correspondences: give the estimator the observations' true landmark ids
            instead of letting it associate them.
    """
    if estimator not in _core.estimators():
        raise InputError(f"unknown estimator '{estimator}' (known: {', '.join(estimators())})")
    return _core.run(
        scenario,
        estimator,
        seed=seed,
        particles=particles,
        known_correspondences=known_correspondences,
    )


__all__ = [
    "PAPER_COMPARISON",
    "Filter",
    "InputError",
    "MotionModel",
    "NumericalError",
    "Path",
    "RamfError",
    "RangeBearingSensor",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "World",
    "estimators",
    "evaluate",
    "load_scenario",
    "load_world",
    "paper_scenario",
    "paper_world",
    "run",
]
