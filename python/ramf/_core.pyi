"""Type stubs of the native module ramf._core (Rust, PyO3)."""

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

__version__: str
HUBER_THRESHOLD_2D: float

Array = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
ArrayLike = npt.ArrayLike  # converted to float64 by numpy
BoolArray = npt.NDArray[np.bool_]
# A pose (x, y, θ) or a 2-vector: any sequence of floats, a numpy array among them.
Vec2 = Sequence[float] | npt.NDArray[np.floating]
Vec3 = Sequence[float] | npt.NDArray[np.floating]

class MotionModel:
    @staticmethod
    def paper_step(sigma_distance: float, sigma_turn: float) -> MotionModel: ...
    @staticmethod
    def unicycle(sigma_velocity: float, sigma_angular_velocity: float) -> MotionModel: ...
    @staticmethod
    def odometry(sigma_rotation: float, sigma_translation: float) -> MotionModel: ...
    @staticmethod
    def ackermann(
        sigma_speed: float,
        sigma_steering: float,
        wheelbase: float | None = None,
        encoder_offset: float | None = None,
        laser_forward: float | None = None,
        laser_left: float | None = None,
    ) -> MotionModel: ...
    @property
    def kind(self) -> str: ...
    @property
    def control_sigmas(self) -> Array: ...
    def apply(self, pose: Vec3, control: Vec3) -> Array: ...
    def jacobians(self, pose: Vec3, control: Vec3) -> tuple[Array, Array]: ...

class RangeBearingSensor:
    def __init__(
        self,
        *,
        max_range: float,
        sigma_range: float,
        sigma_bearing: float,
        min_range: float = 0.0,
        field_of_view: float = ...,
        beam_resolution: float = 0.0,
        offset: Vec3 = (0.0, 0.0, 0.0),
        detection_probability: float = 1.0,
        clutter_rate: float = 0.0,
        huber_threshold: float | None = None,
        landmark_radius: float = 0.0,
    ) -> None: ...
    @property
    def detection_probability(self) -> float: ...
    @property
    def clutter_rate(self) -> float: ...
    @property
    def huber_threshold(self) -> float | None: ...
    @property
    def landmark_radius(self) -> float: ...
    def with_huber_threshold(self, k: float | None) -> RangeBearingSensor: ...
    def replace(
        self,
        *,
        max_range: float | None = None,
        sigma_range: float | None = None,
        sigma_bearing: float | None = None,
        min_range: float | None = None,
        field_of_view: float | None = None,
        beam_resolution: float | None = None,
        offset: Vec3 | None = None,
        detection_probability: float | None = None,
        clutter_rate: float | None = None,
        landmark_radius: float | None = None,
    ) -> RangeBearingSensor: ...
    @property
    def max_range(self) -> float: ...
    @property
    def min_range(self) -> float: ...
    @property
    def field_of_view(self) -> float: ...
    @property
    def beam_resolution(self) -> float: ...
    @property
    def sigma_range(self) -> float: ...
    @property
    def sigma_bearing(self) -> float: ...
    @property
    def offset(self) -> Array: ...
    def predict(self, pose: Vec3, landmark: Vec2) -> Array: ...
    def in_view(self, poses: ArrayLike, landmarks: ArrayLike) -> BoolArray: ...
    def inverse(self, pose: Vec3, z: Vec2) -> Array: ...

class Path:
    @staticmethod
    def circle(
        center: Vec2, radius: float, step_length: float, laps: float = 1.0, dt: float = 1.0
    ) -> Path: ...
    @staticmethod
    def waypoints(
        points: ArrayLike, step_length: float, max_turn: float, laps: int = 1, dt: float = 1.0
    ) -> Path: ...
    @staticmethod
    def controls(initial_pose: ArrayLike, controls: ArrayLike) -> Path: ...

class World:
    def __init__(
        self,
        name: str,
        landmarks: ArrayLike,
        path: Path,
        motion: MotionModel,
        sensor: RangeBearingSensor,
        steps: int | None = None,
        *,
        scan_at_start: bool = False,
    ) -> None: ...
    def replace(
        self,
        *,
        name: str | None = None,
        motion: MotionModel | None = None,
        sensor: RangeBearingSensor | None = None,
        scan_at_start: bool | None = None,
    ) -> World: ...
    @property
    def name(self) -> str: ...
    @property
    def motion(self) -> MotionModel: ...
    @property
    def sensor(self) -> RangeBearingSensor: ...
    @property
    def scan_at_start(self) -> bool: ...
    def simulate(self, seed: int) -> Scenario: ...

def paper_world(sim: int) -> World: ...

class Scenario:
    @staticmethod
    def from_arrays(
        name: str,
        initial_pose: ArrayLike,
        controls: ArrayLike,
        observations: ArrayLike,
        motion: MotionModel,
        sensor: RangeBearingSensor,
        landmarks: ArrayLike | None = None,
        true_poses: ArrayLike | None = None,
    ) -> Scenario: ...
    @property
    def name(self) -> str: ...
    @property
    def steps(self) -> int: ...
    @property
    def landmarks(self) -> Array: ...
    @property
    def true_poses(self) -> Array: ...
    @property
    def initial_pose(self) -> Array: ...
    @property
    def controls(self) -> Array: ...
    @property
    def observations(self) -> Array: ...
    @property
    def motion(self) -> MotionModel: ...
    @property
    def sensor(self) -> RangeBearingSensor: ...

class RunResult:
    @property
    def estimator(self) -> str: ...
    @property
    def poses(self) -> Array: ...
    @property
    def pose_covs(self) -> Array: ...
    @property
    def landmark_ids(self) -> IntArray: ...
    @property
    def landmark_means(self) -> Array: ...
    @property
    def landmark_covs(self) -> Array: ...
    @property
    def associations(self) -> IntArray: ...
    @property
    def diagnostics(self) -> dict[str, float]: ...
    @property
    def step_seconds(self) -> Array: ...

def run(
    scenario: Scenario,
    name: str,
    *,
    ramf_options: dict[str, object] | None = None,
    progress: Callable[[int], object] | None = None,
    **options: object,
) -> RunResult: ...
def estimators() -> list[str]: ...
def option_defaults(estimator: str | None = None) -> dict[str, object]: ...
def check_options(
    name: str, *, ramf_options: dict[str, object] | None = None, **options: object
) -> None: ...
def ramf_defaults(name: str, known_correspondences: bool = False) -> dict[str, object]: ...
def option_docs() -> dict[str, dict[str, str]]: ...

class Filter:
    def __init__(
        self,
        name: str,
        motion: MotionModel,
        sensor: RangeBearingSensor,
        initial_pose: ArrayLike,
        *,
        ramf_options: dict[str, object] | None = None,
        **options: object,
    ) -> None: ...
    @property
    def name(self) -> str: ...
    def predict(self, control: ArrayLike) -> None: ...
    def update(self, observations: ArrayLike) -> IntArray: ...
    def pose(self) -> tuple[Array, Array]: ...
    def estimate(self) -> dict[str, Array]: ...
    def diagnostics(self) -> dict[str, float]: ...
