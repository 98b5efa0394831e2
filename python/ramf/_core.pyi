"""Type stubs of the native module ramf._core (Rust, PyO3)."""

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

Array = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
Vec2 = Sequence[float]
Vec3 = Sequence[float]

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
        wheelbase: float = 2.83,
        encoder_offset: float = 0.76,
        laser_forward: float = 0.95,
        laser_left: float = 0.5,
    ) -> MotionModel: ...
    @property
    def kind(self) -> str: ...
    @property
    def control_sigmas(self) -> list[float]: ...
    def apply(self, pose: Vec3, control: Vec3) -> list[float]: ...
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
    ) -> None: ...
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
    def offset(self) -> list[float]: ...
    def predict(self, pose: Vec3, landmark: Vec2) -> list[float]: ...
    def inverse(self, pose: Vec3, z: Vec2) -> list[float]: ...

class Path:
    @staticmethod
    def circle(
        center: Vec2, radius: float, step_length: float, laps: float = 1.0, dt: float = 1.0
    ) -> Path: ...
    @staticmethod
    def waypoints(
        points: Array, step_length: float, max_turn: float, laps: int = 1, dt: float = 1.0
    ) -> Path: ...
    @staticmethod
    def controls(initial_pose: Vec3, controls: Array) -> Path: ...

class World:
    def __init__(
        self,
        name: str,
        landmarks: Array,
        path: Path,
        motion: MotionModel,
        sensor: RangeBearingSensor,
        steps: int | None = None,
    ) -> None: ...
    def replace(
        self,
        *,
        name: str | None = None,
        motion: MotionModel | None = None,
        sensor: RangeBearingSensor | None = None,
    ) -> World: ...
    @property
    def name(self) -> str: ...
    @property
    def motion(self) -> MotionModel: ...
    @property
    def sensor(self) -> RangeBearingSensor: ...
    def simulate(self, seed: int) -> Scenario: ...

def paper_world(sim: int) -> World: ...

class Scenario:
    @staticmethod
    def from_arrays(
        name: str,
        initial_pose: Vec3,
        controls: Array,
        observations: Array,
        motion: MotionModel,
        sensor: RangeBearingSensor,
        landmarks: Array | None = None,
        true_poses: Array | None = None,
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
    def initial_pose(self) -> list[float]: ...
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
    seed: int = 0,
    particles: int = 200,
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
) -> RunResult: ...
def estimators() -> list[str]: ...

class Filter:
    def __init__(
        self,
        name: str,
        motion: MotionModel,
        sensor: RangeBearingSensor,
        initial_pose: Vec3,
        *,
        seed: int = 0,
        particles: int = 200,
        known_correspondences: bool = False,
        gate_probability: float = 0.99,
        new_landmark_probability: float = 0.9999,
        confirm_after: int = 2,
        drop_after: int = 3,
        resample_threshold: float = 0.5,
        unscented: tuple[float, float, float] = (1.0, 2.0, 0.0),
        bearing_quantization: bool = True,
        ramf_options: dict[str, object] | None = None,
    ) -> None: ...
    @property
    def name(self) -> str: ...
    def predict(self, control: Vec3) -> None: ...
    def update(self, observations: Array) -> IntArray: ...
    def pose(self) -> tuple[list[float], Array]: ...
    def estimate(self) -> dict[str, Array]: ...
