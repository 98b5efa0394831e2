"""Recorded datasets as scenarios: UTIAS MR.CLAM, Victoria Park, the Freiburg course data.

Command-line names: ``mrclam:DIR[:robotN]`` (robot 1 by default), ``victoria:DIR``,
``freiburg:DIR[:VARIANT]`` (VARIANT: a sub-folder holding another ``sensor_data.dat`` of
the same world, e.g. ``python_kf_variant``). Each loader returns a :class:`Recording`: the
scenario the estimators run on, the time of every estimate, the reference to evaluate
against where the data have one, how many records it left out, by reason, and every
correction it made to a published file (never silently: both go to summary.json). A
malformed file raises :class:`~ramf.errors.ScenarioError` naming the file and the line.

Asynchronous streams (MR.CLAM, Victoria Park) become steps that end at every measurement
time and at least every ``max_step`` seconds; each step's control is the time average of
the zero-order-held odometry over the step, so a scan is taken exactly at the end of its
step. Noise defaults are measured from the data (docs/datasets.md, and
``experiments/calibrate_datasets.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _core
from .errors import ScenarioError

Array = np.ndarray


@dataclass(frozen=True)
class Recording:
    """A recorded run: what the estimators see and what they are judged against."""

    scenario: _core.Scenario
    times: Array  # (T+1,) seconds of x₀ … x_T
    reference: Array | None = None  # (G, 3): t, x, y of a position reference (GPS)
    dropped: dict[str, int] = field(default_factory=dict)  # records left out, by reason
    source: str = ""
    corrections: list[str] = field(default_factory=list)  # changes to the published files


# --- reading ---------------------------------------------------------------------------


def read_table(path: Path, columns: int, *, time_column: int | None = 0) -> Array:
    """The numeric rows of a whitespace-separated file; ``#`` comments and blank lines
    skipped. Refuses a missing file, a row with another column count, a non-numeric or
    non-finite field and (with ``time_column``) time going backwards, naming file and line.
    """
    rows = []
    last_time = -math.inf
    for number, line in enumerate(_lines(path), start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        fields = text.split()
        where = f"{path}, line {number}"
        if len(fields) != columns:
            raise ScenarioError(f"expected {columns} columns, found {len(fields)}", source=where)
        values = _numbers(fields, where)
        if time_column is not None:
            t = values[time_column]
            if t < last_time:
                raise ScenarioError(f"time goes backwards ({t} after {last_time})", source=where)
            last_time = t
        rows.append(values)
    if not rows:
        raise ScenarioError("no data rows", source=str(path))
    return np.asarray(rows, float)


def _lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8", errors="strict").splitlines()
    except FileNotFoundError:
        raise ScenarioError("file not found", source=str(path)) from None
    except OSError as e:
        raise ScenarioError(f"cannot read file ({e.strerror})", source=str(path)) from None
    except UnicodeDecodeError:
        raise ScenarioError("not a text file", source=str(path)) from None


def _numbers(fields: list[str], where: str) -> list[float]:
    """The fields as finite numbers, or a ScenarioError naming the first that is not."""
    values = []
    for text in fields:
        try:
            value = float(text)
        except ValueError:
            raise ScenarioError(f"not a number: {text!r}", source=where) from None
        if not math.isfinite(value):
            raise ScenarioError("a field is NaN or infinite", source=where)
        values.append(value)
    return values


def integer_ids(values: Array, path: Path, *, unique: bool = False) -> list[int]:
    """A column of ids as ints: each a whole number in 0..2³¹-1 (and, with ``unique``,
    none twice), or a ScenarioError naming the file and the data row; never truncated."""
    ids = []
    for row, v in enumerate(values, start=1):
        if v != int(v) or not 0 <= v < 2**31:
            raise ScenarioError(f"data row {row}: id {v:g} is not a whole number in 0..2^31-1",
                                source=str(path))  # fmt: skip
        if unique and int(v) in ids:
            raise ScenarioError(f"data row {row}: id {int(v)} appears twice", source=str(path))
        ids.append(int(v))
    return ids


MAX_STEPS = 10_000_000
"""The most steps a recording may become (the core's limit for a run)."""


def check_span(path: Path, times: Array, max_step: float) -> None:
    """Refuses a record stream whose time span would make more than :data:`MAX_STEPS`
    steps of ``max_step`` — typically one timestamp with a digit too many — naming the
    file and the record after the largest gap, before the step grid is allocated."""
    steps = (times[-1] - times[0]) / max_step
    if steps <= MAX_STEPS:
        return
    gap = int(np.argmax(np.diff(times))) + 1 if len(times) > 1 else 0
    raise ScenarioError(
        f"the records span {times[-1] - times[0]:.6g} s, {steps:.3g} steps of {max_step} s "
        f"(at most {MAX_STEPS:,}); the largest gap is before data row {gap + 1} "
        f"(t = {times[gap]:.6g} s after {times[max(gap - 1, 0)]:.6g} s): a timestamp with a "
        "digit too many?",
        source=str(path),
    )


# --- asynchronous streams → steps --------------------------------------------------------


def step_times(start: float, end: float, events: Array, max_step: float) -> Array:
    """Step boundaries from ``start`` to ``end``: every event time, and a regular grid of
    ``max_step`` between them (grid points closer than 1 ms to an event are merged)."""
    grid = np.arange(start, end, max_step)
    events = np.unique(events[(events > start) & (events <= end)])
    if events.size and grid.size:
        after = np.clip(np.searchsorted(events, grid), 0, events.size - 1)
        before = np.clip(after - 1, 0, events.size - 1)
        nearest = np.minimum(np.abs(events[after] - grid), np.abs(events[before] - grid))
        grid = grid[nearest >= 1e-3]
    knots = np.unique(np.concatenate([[start], grid, events, [end]]))
    return knots[knots >= start]


def held_average(sample_times: Array, values: Array, knots: Array) -> Array:
    """The mean over each [knots[i], knots[i+1]] of the zero-order-held ``values`` (held
    from each sample time to the next); (len(knots) - 1, values.shape[1])."""
    values = np.asarray(values, float).reshape(len(sample_times), -1)
    widths = np.diff(sample_times)
    integral = np.vstack([np.zeros(values.shape[1]), np.cumsum(values[:-1] * widths[:, None], 0)])
    j = np.clip(np.searchsorted(sample_times, knots, side="right") - 1, 0, len(sample_times) - 1)
    at = integral[j] + values[j] * (knots - sample_times[j])[:, None]
    return np.diff(at, axis=0) / np.diff(knots)[:, None]


def interpolate_poses(times: Array, poses: Array, at: Array) -> Array:
    """Poses linearly interpolated at ``at`` (the heading unwrapped first)."""
    theta = np.unwrap(poses[:, 2])
    out = np.column_stack(
        [
            np.interp(at, times, poses[:, 0]),
            np.interp(at, times, poses[:, 1]),
            np.interp(at, times, theta),
        ]
    )
    out[:, 2] = np.mod(out[:, 2] + np.pi, 2 * np.pi) - np.pi
    return out


def observation_rows(knots: Array, times: Array, readings: Array, ids: Array) -> Array:
    """(M, 4) rows of Scenario.from_arrays: the step that ends at each reading's time."""
    step = np.searchsorted(knots, times - 1e-9, side="left")  # knots[step] == time
    return np.column_stack([step, readings[:, 0], readings[:, 1], ids]).astype(float)


def detection_rate(
    scenario: _core.Scenario, result: _core.RunResult | None = None
) -> tuple[float, int, int]:
    """A recording's detection probability per step, the rate landmark existence by evidence
    weighs a miss by: (steps where a landmark in view has a reading) ÷ (steps × landmarks in
    view), in view as the scenario's sensor defines it (range, field of view, not hidden
    behind a nearer landmark: :meth:`RangeBearingSensor.in_view`). From the scenario's truth
    (its true poses, landmarks and labelled readings) or, with ``result``, along an
    estimate's own path, map and associations. Returns
    (P_D, landmark-steps with a reading, landmark-steps in view)."""
    if result is None:
        truth = scenario.true_poses is not None and len(scenario.true_poses) == scenario.steps + 1
        if not truth or scenario.landmarks is None or len(scenario.landmarks) == 0:
            raise ScenarioError(f"{scenario.name}: no truth to measure the rate on; pass a result")
        poses, landmarks = scenario.true_poses, scenario.landmarks
        ids = scenario.observations[:, 3].astype(int)
    else:
        poses, landmarks = result.poses, result.landmark_means
        index = {int(i): k for k, i in enumerate(result.landmark_ids)}
        ids = np.array([index.get(int(a), -1) for a in result.associations], int)
    labelled = ids >= 0
    steps, ids = scenario.observations[labelled, 0].astype(int), ids[labelled]
    hits = total = 0
    for start in range(0, len(poses), 4096):  # blocks of steps: memory ∝ block × landmarks
        x = poses[start : start + 4096]
        view = scenario.sensor.in_view(x, landmarks)
        seen = np.zeros_like(view)
        here = (steps >= start) & (steps < start + len(x))
        seen[steps[here] - start, ids[here]] = True
        hits, total = hits + int(np.sum(seen & view)), total + int(view.sum())
    return hits / max(total, 1), hits, total


# --- UTIAS MR.CLAM -----------------------------------------------------------------------

MRCLAM_MOTION = (0.02, math.radians(8.0))
"""σ_v [m/s], σ_ω [rad/s] over a 0.1 s step: the standard deviation of the commanded minus
the Vicon velocities over the five robots of dataset 7 (0.018-0.021 m/s, 6.8-9.3°/s;
``experiments/calibrate_datasets.py``)."""
MRCLAM_SENSOR = (0.2, math.radians(2.5))
"""σ_r [m], σ_b [rad]: the standard deviation of the sightings about Vicon and the survey
over the five robots of dataset 7 (0.13-0.28 m, 0.7-5.1°, heavy-tailed)."""
MRCLAM_DETECTION = 0.082
"""P_D per 0.1 s step: the share of (step, landmark in view and not hidden) pairs with a
reading of it, from Vicon, the survey and the labels of dataset 7's five robots pooled
(0.060-0.100; ``experiments/detection_rates.py``; 0.079 counting the hidden ones as in
view). Only landmark existence by evidence reads it."""
MRCLAM_LANDMARK_RADIUS = 0.066
"""ρ [m]: the barcoded cylinders hide each other. From Vicon, the survey and the labels of
dataset 7's five robots: a landmark whose line of sight passes within 1 cm of a nearer one
is never read, and the rate reaches half its clear-view rate at this lateral offset
(``experiments/occlusion.py``; docs/datasets.md)."""


MRCLAM_SURVEY_ERRATA = (
    # Dataset 1 as published: subjects 11 and 17 at each other's places.
    ((11, 3.15071999, 2.38294871), (17, 0.03596156, -2.84396626)),
)
"""Pairs of landmark-survey rows (subject, x [m], y [m], as published) that hold each other's
positions; a survey with both rows of a pair (to 1e-6 m) gets the two positions exchanged.
Dataset 1: with the true ids every robot's map (EKF-SLAM, seed 1) puts 11 and 17 each within
0.2 m of the other's surveyed place and 6 m from its own, the other 13 landmarks within
0.28 m (aligned map RMSE 2.2 m as published, 0.04-0.12 m exchanged; docs/datasets.md)."""


def _survey_corrections(survey: Array) -> tuple[Array, list[str]]:
    """The survey with MRCLAM_SURVEY_ERRATA applied, and a note for each exchange made."""
    survey, notes = survey.copy(), []
    row_of = {int(s): i for i, s in enumerate(survey[:, 0])}
    for pair in MRCLAM_SURVEY_ERRATA:
        found = [row_of.get(subject) for subject, _, _ in pair]
        rows = [r for r in found if r is not None]
        if len(rows) < len(found) or any(
            np.max(np.abs(survey[r, 1:3] - (x, y))) > 1e-6
            for r, (_, x, y) in zip(rows, pair, strict=True)
        ):
            continue
        a, b = rows
        survey[[a, b], 1:3] = survey[[b, a], 1:3]
        notes.append(
            f"Landmark_Groundtruth.dat: the positions of subjects {pair[0][0]} and {pair[1][0]} "
            "exchanged (as published they hold each other's; ramf.datasets.MRCLAM_SURVEY_ERRATA)"
        )
    return survey, notes


def load_mrclam(
    directory: str | Path, robot: int = 1, *, max_step: float = 0.1, correct_survey: bool = True
) -> Recording:
    """MR.CLAM (Leung et al. 2011): one robot, its commanded velocities as a unicycle,
    barcodes mapped to subjects, other robots' sightings left out (counted), the landmark
    survey as the map, Vicon interpolated at every step time as the truth (where the
    dataset has it; else the start pose is the origin and only the map is evaluated).
    With ``correct_survey`` the survey's known errata (:data:`MRCLAM_SURVEY_ERRATA`,
    dataset 1) are corrected and listed in the recording's ``corrections``; the estimators
    never see the survey, only the scores do.
    """
    d = Path(directory)
    if robot not in range(1, 6):
        raise ScenarioError(f"robot must be 1-5, got {robot}", source=str(d))
    barcodes = read_table(d / "Barcodes.dat", 2, time_column=None)
    subjects_listed = integer_ids(barcodes[:, 0], d / "Barcodes.dat", unique=True)
    codes = integer_ids(barcodes[:, 1], d / "Barcodes.dat", unique=True)
    subject_of = dict(zip(codes, subjects_listed, strict=True))
    survey = read_table(d / "Landmark_Groundtruth.dat", 5, time_column=None)
    survey = survey[np.argsort(survey[:, 0])]
    surveyed = integer_ids(survey[:, 0], d / "Landmark_Groundtruth.dat", unique=True)
    survey, corrections = _survey_corrections(survey) if correct_survey else (survey, [])
    index_of = {s: i for i, s in enumerate(surveyed)}
    odometry = read_table(d / f"Robot{robot}_Odometry.dat", 3)
    check_span(d / f"Robot{robot}_Odometry.dat", odometry[:, 0], max_step)
    readings = read_table(d / f"Robot{robot}_Measurement.dat", 4)
    truth_file = d / f"Robot{robot}_Groundtruth.dat"
    truth = read_table(truth_file, 4) if truth_file.exists() else None

    start, end = odometry[0, 0], odometry[-1, 0]
    if truth is not None:
        start, end = max(start, truth[0, 0]), min(end, truth[-1, 0])
    dropped = {
        "measurements_outside_odometry_or_truth": 0,
        "measurements_of_robots": 0,
        "measurements_unknown_barcode": 0,
    }
    inside = (readings[:, 0] > start) & (readings[:, 0] <= end)
    dropped["measurements_outside_odometry_or_truth"] = int(np.sum(~inside))
    readings = readings[inside]
    barcode = readings[:, 1]
    whole = barcode == np.round(barcode)  # a fractional barcode is no barcode
    subjects = np.array(
        [subject_of.get(int(b), -1) if w else -1 for b, w in zip(barcode, whole, strict=True)]
    )
    dropped["measurements_unknown_barcode"] = int(np.sum(subjects < 0))
    robots = (subjects >= 1) & (subjects <= 5)
    dropped["measurements_of_robots"] = int(np.sum(robots))
    keep = (subjects >= 0) & ~robots & np.isin(subjects, list(index_of))
    dropped["measurements_unknown_barcode"] += int(np.sum((subjects >= 0) & ~robots & ~keep))
    readings, subjects = readings[keep], subjects[keep]

    knots = step_times(start, end, readings[:, 0], max_step)
    average = held_average(odometry[:, 0], odometry[:, 1:3], knots)
    controls = np.column_stack([average, np.diff(knots)])
    ids = np.array([index_of[s] for s in subjects], float)
    observations = observation_rows(knots, readings[:, 0], readings[:, 2:4], ids)
    true_poses = None if truth is None else interpolate_poses(truth[:, 0], truth[:, 1:4], knots)
    initial = true_poses[0] if true_poses is not None else np.zeros(3)
    bearings = np.abs(readings[:, 3]) if len(readings) else np.zeros(1)
    sensor = _core.RangeBearingSensor(
        max_range=8.0,
        sigma_range=MRCLAM_SENSOR[0],
        sigma_bearing=MRCLAM_SENSOR[1],
        field_of_view=max(2 * float(bearings.max()) + math.radians(2), math.radians(60)),
        detection_probability=MRCLAM_DETECTION,
        landmark_radius=MRCLAM_LANDMARK_RADIUS,
    )
    scenario = _core.Scenario.from_arrays(
        f"{d.name if 'mrclam' in d.name.lower() else 'mrclam-' + d.name}-robot{robot}",
        initial,
        controls,
        observations,
        _core.MotionModel.unicycle(*MRCLAM_MOTION),
        sensor,
        landmarks=survey[:, 1:3],
        true_poses=true_poses,
    )
    return Recording(scenario, knots - knots[0], None, dropped, str(d), corrections)


# --- Victoria Park ----------------------------------------------------------------------

VICTORIA_MOTION = (0.5, math.radians(2.0))
"""σ of the encoder speed [m/s] and of the steering [rad]. Session 17 chose (0.5 m/s, 1°) of
108 settings by EKF-SLAM alone (experiments/victoria_noise.py: the best worst path against
GPS over a setting and its grid neighbours, 3.2 m); session 24 raised the steering σ to 2°
by a rule over every SLAM filter written before its runs on unseen particle seeds 9-24
(docs/datasets.md, "The motion noise for every filter"): each within the association
issue's bounds, the five filters' geometric-mean ATE 4.96 → 4.89 m, none worse by > 25 %."""
VICTORIA_SENSOR = (1.0, math.radians(1.0))
"""σ_r [m], σ_b [rad] of a tree detection (chosen in session 17 with VICTORIA_MOTION's 1° of
steering noise; kept when session 24 raised it to 2°)."""
VICTORIA_RANGE = (1.0, 20.0)
"""Detections kept: range in [1, 20] m, the span of the landmark sightings in GTSAM's
Victoria Park graph (4.6-20.7 m); farther trunks are a few 0.5° beams wide and their
extracted centres scatter."""
VICTORIA_DIAMETER = (0.1, 0.6)
"""Detections kept: trunk diameter in [0.1, 0.6] m; wider blobs are mostly merged trunks
and bushes, thinner ones poles and noise (docs/datasets.md)."""
VICTORIA_DETECTION = 0.239
"""P_D per step: the share of (step, landmark in view and not hidden behind a trunk) pairs
with a reading of it, along EKF-SLAM's own path, map and associations
(``experiments/detection_rates.py``; no landmark truth; 0.237 with session 17's 1° of
steering noise). Only landmark existence by evidence reads it."""
VICTORIA_TRUNK_RADIUS = 0.164
"""ρ [m]: half the median diameter of the detections kept (0.329 m): a trunk hides what lies
behind it, so a tree in its shadow is not counted as missed (docs/datasets.md)."""


def load_victoria(directory: str | Path, *, max_step: float = 0.2) -> Recording:
    """Victoria Park (Guivant & Nebot 2001) from the RFS-SLAM text files: the Ackermann
    model with the car's parameters, tree detections filtered by range and diameter
    (counted), the laser's 0-180° bearings turned to ±90° about the heading, GPS as the
    position reference (aligned; it is shifted and rotated, and has gaps)."""
    d = Path(directory)
    pre = d / "rfsslam_preprocessed" if (d / "rfsslam_preprocessed").is_dir() else d
    inputs = read_table(pre / "inputs.dat", 3)
    check_span(pre / "inputs.dat", inputs[:, 0], max_step)
    detections = read_table(pre / "measurements.dat", 4)
    gps = read_table(pre / "gps.dat", 3)
    start, end = inputs[0, 0], inputs[-1, 0]
    dropped: dict[str, int] = {}
    inside = (detections[:, 0] > start) & (detections[:, 0] <= end)
    dropped["detections_outside_inputs"] = int(np.sum(~inside))
    detections = detections[inside]
    r, diameter = detections[:, 1], detections[:, 3]
    in_range = (r >= VICTORIA_RANGE[0]) & (r <= VICTORIA_RANGE[1])
    dropped["detections_out_of_range"] = int(np.sum(~in_range))
    trunk = in_range & (diameter >= VICTORIA_DIAMETER[0]) & (diameter <= VICTORIA_DIAMETER[1])
    dropped["detections_by_diameter"] = int(np.sum(in_range & ~trunk))
    detections = detections[trunk]

    knots = step_times(start, end, detections[:, 0], max_step)
    average = held_average(inputs[:, 0], inputs[:, 1:3], knots)
    controls = np.column_stack([average, np.diff(knots)])
    readings = np.column_stack([detections[:, 1], detections[:, 2] - math.pi / 2])
    observations = observation_rows(knots, detections[:, 0], readings, -np.ones(len(readings)))
    sensor = _core.RangeBearingSensor(
        max_range=VICTORIA_RANGE[1],
        min_range=VICTORIA_RANGE[0],
        sigma_range=VICTORIA_SENSOR[0],
        sigma_bearing=VICTORIA_SENSOR[1],
        field_of_view=math.pi,
        detection_probability=VICTORIA_DETECTION,
        landmark_radius=VICTORIA_TRUNK_RADIUS,
    )
    scenario = _core.Scenario.from_arrays(
        "victoria-park",
        np.zeros(3),
        controls,
        observations,
        _core.MotionModel.ackermann(*VICTORIA_MOTION),
        sensor,
    )
    return Recording(
        scenario, knots, gps[(gps[:, 0] >= start) & (gps[:, 0] <= end)], dropped, str(d)
    )


# --- Freiburg course data ---------------------------------------------------------------

FREIBURG_MOTION = (0.005, 0.01)
"""σ of each rotation [rad] and of the translation [m]. With FREIBURG_SENSOR, the noise
for which the smoothed solution is consistent: its χ² (2206) matches its degrees of freedom
(2414); of the nine settings tried (docs/datasets.md), the others are 0.3-10× off."""
FREIBURG_SENSOR = (0.1, 0.05)
"""σ_r [m], σ_b [rad] (as FREIBURG_MOTION)."""
FREIBURG_DETECTION = 0.81
"""P_D per step along EKF-SLAM's path and map with the known ids (no pose truth;
``experiments/detection_rates.py``). Only landmark existence by evidence reads it."""


def load_freiburg(directory: str | Path, *, variant: str | None = None) -> Recording:
    """The Freiburg Robot Mapping course data: ``ODOMETRY r1 t r2`` steps, each followed
    by its ``SENSOR id range bearing`` lines (known ids 1…9 of world.dat), start pose at
    the origin; no pose ground truth. ``variant="python_kf_variant"`` reads the second
    noise realization."""
    d = Path(directory)
    if not (d / "world.dat").exists() and (d.parent / "world.dat").exists():
        raise ScenarioError(
            f"no world.dat here; a noise realization beside the course data is read as "
            f"freiburg:{d.parent}:{d.name} (load_freiburg(..., variant={d.name!r}))",
            source=str(d),
        )
    world = read_table(d / "world.dat", 3, time_column=None)
    index_of = {i: k for k, i in enumerate(integer_ids(world[:, 0], d / "world.dat", unique=True))}
    path = (d / variant if variant else d) / "sensor_data.dat"
    controls: list[list[float]] = []
    observations: list[list[float]] = []
    dropped = {"readings_with_range_not_positive": 0}
    for number, line in enumerate(_lines(path), start=1):
        fields = line.split()
        if not fields:
            continue
        where = f"{path}, line {number}"
        kind, values = fields[0], fields[1:]
        if kind not in ("ODOMETRY", "SENSOR"):
            raise ScenarioError(f"expected ODOMETRY or SENSOR, found {kind!r}", source=where)
        if len(values) != 3:
            raise ScenarioError(f"{kind} takes 3 values, found {len(values)}", source=where)
        numbers = _numbers(values, where)
        if kind == "ODOMETRY":
            controls.append(numbers)
            continue
        if not controls:
            raise ScenarioError("SENSOR before the first ODOMETRY", source=where)
        landmark = int(numbers[0])
        if landmark != numbers[0] or landmark not in index_of:
            raise ScenarioError(f"landmark id {values[0]} is not in world.dat", source=where)
        if numbers[1] <= 0:  # the course data hold one negative range (step 331)
            dropped["readings_with_range_not_positive"] += 1
            continue
        observations.append([len(controls), numbers[1], numbers[2], index_of[landmark]])
    if not controls:
        raise ScenarioError("no ODOMETRY lines", source=str(path))
    ranges = [o[1] for o in observations] or [1.0]
    sensor = _core.RangeBearingSensor(
        max_range=float(max(ranges)) * 1.05,
        sigma_range=FREIBURG_SENSOR[0],
        sigma_bearing=FREIBURG_SENSOR[1],
        detection_probability=FREIBURG_DETECTION,
    )
    scenario = _core.Scenario.from_arrays(
        f"freiburg-{variant or 'course'}",
        np.zeros(3),
        np.asarray(controls, float),
        np.asarray(observations, float).reshape(-1, 4),
        _core.MotionModel.odometry(*FREIBURG_MOTION),
        sensor,
        landmarks=world[:, 1:3],
    )
    return Recording(scenario, np.arange(len(controls) + 1, dtype=float), None, dropped, str(d))


# --- by name -------------------------------------------------------------------------------


def _freiburg_by_name(rest: str, name: str) -> Recording:
    head, _, tail = rest.rpartition(":")
    if head and tail and (Path(head) / tail).is_dir():
        return load_freiburg(head, variant=tail)
    return load_freiburg(rest)


def _mrclam_by_name(rest: str, name: str) -> Recording:
    folder, robot = rest, 1
    head, _, tail = rest.rpartition(":")
    if head and (tail.isdigit() or tail.startswith("robot")):
        number = tail.removeprefix("robot")
        if not number.isdigit():
            raise ScenarioError(f"'{name}': robot must be robot1-robot5 or 1-5")
        folder, robot = head, int(number)
    return load_mrclam(folder, robot)


@dataclass(frozen=True)
class Dataset:
    """A dataset the command line and :func:`ramf.sources.load` name as ``kind:DIR...``."""

    kind: str
    usage: str
    load: Callable[[str, str], Recording]  # (the name after "kind:", the whole name)


DATASETS: dict[str, Dataset] = {
    d.kind: d
    for d in (
        Dataset("mrclam", "mrclam:DIR[:robotN]", _mrclam_by_name),
        Dataset("victoria", "victoria:DIR", lambda rest, _: load_victoria(rest)),
        Dataset("freiburg", "freiburg:DIR[:VARIANT]", _freiburg_by_name),
    )
}
"""Every dataset loader by its name's prefix: the one registry of datasets."""


def is_dataset_name(name: str) -> bool:
    """Whether ``name`` names a dataset (``kind:...`` with a known kind)."""
    kind, colon, _ = name.partition(":")
    return bool(colon) and kind in DATASETS


def recording_by_name(name: str) -> Recording:
    """A dataset by its command-line name (:data:`DATASETS`: ``mrclam:DIR[:robotN]``,
    ``victoria:DIR``, ``freiburg:DIR[:VARIANT]``)."""
    kind, _, rest = name.partition(":")
    if kind not in DATASETS:
        raise ScenarioError(f"'{name}': unknown dataset (known: {', '.join(DATASETS)})")
    if not rest:
        raise ScenarioError(f"'{name}': give the dataset's folder after '{kind}:'")
    return DATASETS[kind].load(rest, name)
