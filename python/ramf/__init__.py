"""ramf: planar landmark SLAM with the Relative-Absolute Map Filter and its baselines.

Quick start::

    import ramf
    scenario = ramf.paper_scenario(sim=2, seed=1)     # the paper's Sim II
    result = ramf.run(scenario, "dr", seed=0)          # dead reckoning
    metrics = ramf.evaluate(result, scenario)          # the keys of summary.json

Arrays are numpy, lengths metres, angles radians. Estimators: :func:`estimators`.
"""

from __future__ import annotations

from collections.abc import Callable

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
from .errors import InputError, InternalError, NumericalError, RamfError, ScenarioError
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
    gate_probability: float = 0.99,
    new_landmark_probability: float = 0.9999,
    confirm_after: int = 2,
    drop_after: int = 3,
    resample_threshold: float = 0.5,
    unscented: tuple[float, float, float] = (1.0, 2.0, 0.0),
    bearing_quantization: bool = True,
    ramf_options: dict[str, object] | None = None,
    progress: Callable[[int], object] | None = None,
) -> RunResult:
    """Runs one estimator over a whole scenario (the loop runs in Rust).

    Args:
        scenario: from :func:`paper_scenario`, :func:`load_scenario` or
            :meth:`Scenario.from_arrays`.
        estimator: a name from :func:`estimators`.
        particles: particle count of the particle filters (ignored by the others); 200 as
            in the paper.
        seed: seeds the estimator's own random draws (independent of the scenario's noise).
        known_correspondences: give the estimator the observations' true landmark ids
            instead of letting it associate them.
        gate_probability: probability mass of the χ² gate (2 dof) inside which a landmark
            may take an observation; 0.99 rejects one true match in a hundred.
        new_landmark_probability: an observation starts a new landmark only if every
            landmark lies beyond this gate (≥ ``gate_probability``); between the gates it is
            discarded as ambiguous. 0.9999: without the band, the 1% of true matches outside
            the gate each start a duplicate landmark. Equal to ``gate_probability``: no band.
        confirm_after: sightings after which a landmark enters the output map (2: one
            spurious reading never does).
        drop_after: scans in which a tentative landmark was in view but unseen before it
            is removed (3).
        resample_threshold: particle filters resample when the effective sample size falls
            below this fraction of the particles (0.5).
        unscented: (α, β, κ) of UKF-SLAM's unscented transforms, each over at most six
            states; (1, 2, 0) puts the sigma points at ±√n σ.
        bearing_quantization: add the beam quantization variance res²/12 to σ_b².
        ramf_options: overrides of RAMF's settings (``ramf`` and ``ramf-paper`` only),
            on top of the profile's: ``prediction`` ("retained" | "redraw"),
            ``redraw_below`` (N_eff fraction or None), ``covariance_floor``, ``unscented``
            (α, β, κ of the UGPF and map updates), ``map_update`` ("independent" |
            "floor"), ``scan_split`` ("shared" | "alternate"), ``fusion`` ("loop" |
            "periodic" | "end" | "never"), ``fusion_model`` ("distances": the pairs'
            distances by eqs. 10-21 | "scans": whole-map fusions keep each scan whole,
            its pose marginalized, by Gauss-Newton), ``scans_per_landmark`` (the newest
            scans kept per landmark for "scans", 50), ``fusion_every``, ``loop_gap``, ``feedback``
            ("retain" | "replace"), ``fusion_unscented``, ``fusion_gate_sigmas`` (or None).
            docs/ramf.md gives each default and the measurements behind it.
        progress: called with the number of steps done, every 1,000 steps and at the end
            (a progress bar; the CLI shows one on long runs).
    """
    if estimator not in _core.estimators():
        raise InputError(f"unknown estimator '{estimator}' (known: {', '.join(estimators())})")
    return _core.run(
        scenario,
        estimator,
        seed=seed,
        particles=particles,
        known_correspondences=known_correspondences,
        gate_probability=gate_probability,
        new_landmark_probability=new_landmark_probability,
        confirm_after=confirm_after,
        drop_after=drop_after,
        resample_threshold=resample_threshold,
        unscented=unscented,
        bearing_quantization=bearing_quantization,
        ramf_options=ramf_options,
        progress=progress,
    )


__all__ = [
    "PAPER_COMPARISON",
    "Filter",
    "InputError",
    "InternalError",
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
