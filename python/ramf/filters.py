"""The estimators as classes with typed, documented options (INTERFACE.md).

::

    import ramf
    s = ramf.paper_scenario(sim=2, seed=1)
    result = ramf.RAMF(particles=200, seed=0).run(s)           # = ramf.run(s, "ramf", ...)
    f = ramf.UKFSLAM(s.motion, s.sensor, s.initial_pose, association="ml")
    f.predict(s.controls[0]); f.update(readings); f.estimate()   # the step interface

One class per name of :func:`ramf.estimators` (:data:`CLASSES`). An instance holds its
options, checked when it is made (an unknown key or a bad value raises
:class:`~ramf.InputError`); an option left out takes the estimator's own default
(:func:`ramf.option_defaults`), which :attr:`Estimator.options` shows. Given a motion model
and a sensor it is also a filter to step through (:class:`ramf.Filter`'s
``predict``/``update``/``pose``/``estimate``/``diagnostics``); :meth:`Estimator.run` runs it
over a whole scenario with the scenario's own models. The options' meanings are
:func:`ramf.run`'s (``help(ramf.run)``); keys, defaults and documentation come from the core.
"""

from __future__ import annotations

import textwrap
from typing import Any, ClassVar, Literal, TypedDict, Unpack

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from .errors import InputError
from .runner import check_options, option_defaults, options_help, ramf_defaults, run


class EstimatorOptions(TypedDict, total=False):
    """The estimator options (:func:`ramf.run`'s keywords; ``help(ramf.run)``)."""

    seed: int
    particles: int
    known_correspondences: bool
    known_gate_probability: float | None
    association: Literal["ml", "jcbb"]
    jcbb_max_nodes: int
    constellation: bool
    gate_probability: float
    new_landmark_probability: float
    landmark_existence: Literal["counts", "evidence"]
    existence_concentration: float | None
    confirm_after: int
    drop_after: int
    resample_threshold: float
    unscented: tuple[float, float, float]
    bearing_quantization: bool
    joint_max_landmarks: int
    joint_max_scan_readings: int


class RamfSettings(TypedDict, total=False):
    """A RAMF profile's settings (``ramf_options``; :func:`ramf.ramf_defaults`)."""

    prediction: Literal["retained", "redraw", "unscented"]
    redraw_below: float | None
    covariance_floor: float
    unscented: tuple[float, float, float]
    map_update: Literal["independent", "floor", "intersection", "correlated"]
    window_steps: int | None
    pose_update: Literal["bayes", "intersection"]
    pose_floor: bool
    pose_floor_gap: int
    scan_split: Literal["shared", "alternate"]
    fusion: Literal["loop", "periodic", "end", "never"]
    fusion_model: Literal["distances", "scans", "scans_odometry", "scans_odometry_output"]
    scans_per_landmark: int
    fusion_every: int
    loop_gap: int
    feedback: Literal["retain", "replace"]
    fusion_unscented: tuple[float, float, float]
    fusion_gate_sigmas: float | None


class Estimator:
    """An estimator with its options; subclasses name one of :func:`ramf.estimators`."""

    name: ClassVar[str]

    def __init__(
        self,
        motion: _core.MotionModel | None = None,
        sensor: _core.RangeBearingSensor | None = None,
        initial_pose: ArrayLike | None = None,
        **options: Unpack[EstimatorOptions],
    ) -> None:
        self._setup(motion, sensor, initial_pose, dict(options), None)

    def _setup(
        self,
        motion: _core.MotionModel | None,
        sensor: _core.RangeBearingSensor | None,
        initial_pose: ArrayLike | None,
        options: dict[str, Any],
        settings: dict[str, Any] | None,
    ) -> None:
        check_options(self.name, ramf_options=settings, **options)
        self._given, self._settings = options, settings
        self._filter: _core.Filter | None = None
        if (motion is None) != (sensor is None):
            raise InputError(f"{type(self).__name__}: give both motion and sensor, or neither")
        if motion is not None and sensor is not None:
            pose = np.zeros(3) if initial_pose is None else initial_pose
            self._filter = _core.Filter(
                self.name, motion, sensor, pose, ramf_options=settings, **options
            )
        elif initial_pose is not None:
            raise InputError(f"{type(self).__name__}: an initial pose needs motion and sensor")

    @classmethod
    def for_scenario(cls, scenario: _core.Scenario, **options: Any) -> Estimator:
        """This estimator as a filter on ``scenario``'s models, from its start pose."""
        return cls(scenario.motion, scenario.sensor, scenario.initial_pose, **options)

    @property
    def options(self) -> dict[str, object]:
        """Every estimator option as this instance runs with it (its defaults filled in)."""
        return {**option_defaults(self.name), **self._given}

    def run(self, scenario: _core.Scenario, *, progress: Any | None = None) -> _core.RunResult:
        """:func:`ramf.run` of this estimator and its options over ``scenario`` (its own
        motion model, sensor and start pose)."""
        return run(
            scenario, self.name, ramf_options=self._settings, progress=progress, **self._given
        )

    # --- the step interface ---------------------------------------------------------------

    def _stepped(self) -> _core.Filter:
        if self._filter is None:
            raise InputError(
                f"{type(self).__name__} was made without a motion model and a sensor: give "
                f"them ({type(self).__name__}(motion, sensor, initial_pose, ...) or "
                f"{type(self).__name__}.for_scenario(scenario, ...)) to step it, or run(scenario)"
            )
        return self._filter

    def predict(self, control: ArrayLike) -> None:
        """Propagates the belief with one control (:meth:`ramf.Filter.predict`)."""
        self._stepped().predict(control)

    def update(self, observations: ArrayLike) -> np.ndarray:
        """One scan's (m, 2) range-bearing rows, or (m, 3) with true ids; the landmark each
        reading went to, -1 for none (:meth:`ramf.Filter.update`)."""
        return self._stepped().update(observations)

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The pose mean (3,) and covariance (3, 3)."""
        return self._stepped().pose()

    def estimate(self) -> dict[str, np.ndarray]:
        """The pose and the map (:meth:`ramf.Filter.estimate`)."""
        return self._stepped().estimate()

    def diagnostics(self) -> dict[str, float]:
        """The estimator's counters so far."""
        return self._stepped().diagnostics()

    def __repr__(self) -> str:
        given = {**self._given, **({"ramf_options": self._settings} if self._settings else {})}
        args = ", ".join(f"{k}={v!r}" for k, v in given.items())
        return f"{type(self).__name__}({args})"


class DeadReckoning(Estimator):
    """``dr``: the motion model alone, no correction."""

    name = "dr"


class EKFSLAM(Estimator):
    """``ekf``: EKF-SLAM, the joint Gaussian over the pose and every landmark."""

    name = "ekf"


class UKFSLAM(Estimator):
    """``ukf``: UKF-SLAM, the joint Gaussian by unscented transforms."""

    name = "ukf"


class FastSLAM1(Estimator):
    """``fastslam1``: FastSLAM 1.0, particles drawn from the motion model."""

    name = "fastslam1"


class FastSLAM2(Estimator):
    """``fastslam2``: FastSLAM 2.0, particles drawn from the proposal that has seen the scan."""

    name = "fastslam2"


class _RamfProfile(Estimator):
    """A RAMF profile: the estimator options and the profile's settings (``ramf_options``,
    :func:`ramf.ramf_defaults`; docs/ramf.md)."""

    def __init__(
        self,
        motion: _core.MotionModel | None = None,
        sensor: _core.RangeBearingSensor | None = None,
        initial_pose: ArrayLike | None = None,
        *,
        ramf_options: RamfSettings | None = None,
        **options: Unpack[EstimatorOptions],
    ) -> None:
        settings = dict(ramf_options) if ramf_options else None
        self._setup(motion, sensor, initial_pose, dict(options), settings)

    @property
    def settings(self) -> dict[str, object]:
        """The profile's settings as this instance runs with them (defaults filled in, for
        its ``known_correspondences``)."""
        known = bool(self.options["known_correspondences"])
        return {**ramf_defaults(self.name, known), **(self._settings or {})}


class RAMF(_RamfProfile):
    """``ramf``: the Relative-Absolute Map Filter with its faults repaired (docs/ramf.md)."""

    name = "ramf"


class RAMFPaper(_RamfProfile):
    """``ramf-paper``: the Relative-Absolute Map Filter as Chung & Huang print it."""

    name = "ramf-paper"


CLASSES: dict[str, type[Estimator]] = {
    c.name: c for c in (DeadReckoning, EKFSLAM, UKFSLAM, FastSLAM1, FastSLAM2, RAMF, RAMFPaper)
}
"""The class of each estimator name."""

for _class in CLASSES.values():
    _class.__doc__ = f"{_class.__doc__}\n\n{textwrap.indent(options_help(), '    ')}"
