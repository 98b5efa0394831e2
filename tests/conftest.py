"""Shared fixtures: stand-ins for a run's result built from plain arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest


@dataclass
class FakeResult:
    """Anything with a RunResult's attributes can be evaluated."""

    poses: np.ndarray
    pose_covs: np.ndarray
    landmark_ids: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    landmark_means: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    landmark_covs: np.ndarray = field(default_factory=lambda: np.empty((0, 2, 2)))
    associations: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64))
    step_seconds: np.ndarray = field(default_factory=lambda: np.empty(0))
    estimator: str = "fake"


@dataclass
class FakeScenario:
    true_poses: np.ndarray
    landmarks: np.ndarray
    observations: np.ndarray
    name: str = "fake"
    # A sensor whose resolution (3 cm at 1 m) separates every landmark of the fakes.
    sensor: Any = field(
        default_factory=lambda: SimpleNamespace(sigma_range=0.01, sigma_bearing=0.001)
    )


@pytest.fixture
def suite_world():
    """The loader of the association suite's worlds (``ramf.scenarios.suite_worlds``), by name."""
    from ramf.scenarios import suite_worlds

    return suite_worlds().__getitem__


@pytest.fixture
def paper2():
    import ramf

    return ramf.paper_scenario(sim=2, seed=1)
