"""ramf: planar landmark SLAM with the Relative-Absolute Map Filter and its baselines.

Quick start::

    import ramf
    scenario = ramf.paper_scenario(sim=2, seed=1)     # the paper's Sim II
    result = ramf.run(scenario, "dr", seed=0)          # dead reckoning
    metrics = ramf.evaluate(result, scenario)          # the keys of summary.json

Arrays are numpy, lengths metres, angles radians. Estimators: :func:`estimators`, and as
classes with typed options (``ramf.RAMF(particles=200).run(scenario)``, :mod:`ramf.filters`).
"""

from __future__ import annotations

from . import _core
from ._core import (
    HUBER_THRESHOLD_2D,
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
from .filters import (
    EKFSLAM,
    RAMF,
    UKFSLAM,
    DeadReckoning,
    Estimator,
    FastSLAM1,
    FastSLAM2,
    RAMFPaper,
)
from .metrics import evaluate
from .runner import estimators, option_defaults, ramf_defaults, run
from .scenarios import load_scenario, load_world, paper_scenario

__version__: str = _core.__version__

PAPER_COMPARISON: tuple[str, ...] = ("dr", "ukf", "fastslam1", "ramf")
"""The filters of the paper's figures, in panel order."""


__all__ = [
    "EKFSLAM",
    "HUBER_THRESHOLD_2D",
    "PAPER_COMPARISON",
    "RAMF",
    "UKFSLAM",
    "DeadReckoning",
    "Estimator",
    "FastSLAM1",
    "FastSLAM2",
    "Filter",
    "InputError",
    "InternalError",
    "MotionModel",
    "NumericalError",
    "Path",
    "RAMFPaper",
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
    "option_defaults",
    "paper_scenario",
    "paper_world",
    "ramf_defaults",
    "run",
]
