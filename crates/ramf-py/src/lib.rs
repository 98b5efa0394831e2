//! PyO3 bindings of ramf-core: the native module `ramf._core`.
//!
//! Conversions only: numpy arrays in and out, core errors raised as the exception classes of
//! `ramf.errors`. No estimation logic lives here.

use nalgebra::{Matrix3, Vector2, Vector3};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyDict};
use ramf_core::filters::{self, Estimator, EstimatorOptions, RunResult, Setup};
use ramf_core::models::{
    Ackermann, MotionModel, Observation, Odometry, PaperStep, RangeBearing, Unicycle,
};
use ramf_core::options::{Value, ESTIMATOR_FIELDS, RAMF_FIELDS};
use ramf_core::sim::{self, PaperSim, Path, Scenario, World};
use ramf_core::{Error, Pose2};
use std::sync::Arc;

/// Raises a core error as the matching class of `ramf.errors`.
fn to_py_err(err: Error) -> PyErr {
    let class = match err.cause() {
        Error::InvalidScenario(_) => "ScenarioError",
        Error::Internal(_) => "InternalError",
        Error::NotPositiveDefinite { .. } | Error::Diverged(_) => "NumericalError",
        _ => "InputError",
    };
    Python::attach(
        |py| match py.import("ramf.errors").and_then(|m| m.getattr(class)) {
            Ok(cls) => PyErr::from_type(
                cls.cast_into().expect("an exception class"),
                err.to_string(),
            ),
            Err(e) => e,
        },
    )
}

/// A caught panic as `ramf.errors.InternalError`.
fn internal_error(panic: Box<dyn std::any::Any + Send>) -> PyErr {
    let what = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    Python::attach(|py| {
        match py
            .import("ramf.errors")
            .and_then(|m| m.getattr("InternalError"))
        {
            Ok(cls) => PyErr::from_type(
                cls.cast_into().expect("an exception class"),
                format!("internal error: {what}"),
            ),
            Err(e) => e,
        }
    })
}

/// A malformed scenario (world, path, recorded arrays): `ramf.ScenarioError`.
fn scenario_error(message: String) -> PyErr {
    to_py_err(Error::InvalidScenario(message))
}

/// A malformed argument of a step-API call: `ramf.InputError`.
fn argument_error(message: String) -> PyErr {
    to_py_err(Error::InvalidArgument(message))
}

trait IntoPy<T> {
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for ramf_core::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py_err)
    }
}

fn pose_of(v: [f64; 3]) -> Pose2 {
    Pose2::new(v[0], v[1], v[2])
}

/// A small vector as a numpy array (every array-valued result is numpy).
fn vector<'py, const N: usize>(py: Python<'py>, v: [f64; N]) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(v.to_vec()).into_pyarray(py)
}

fn array_of_pose(x: &Pose2) -> [f64; 3] {
    [x.x, x.y, x.theta]
}

/// Any array-like of numbers (ints, float32, lists, object arrays of numbers) as a float64
/// numpy array, converted by numpy; anything else an `InputError` naming `what`.
fn float_array<'py>(what: &str, obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    np.call_method1("asarray", (obj, "float64"))
        .map_err(|e| argument_error(format!("{what}: expected an array of numbers ({e})")))
}

/// A 2-D float64 array from an array-like; an empty sequence is a (0, k) array, k the
/// number of `columns` (the first k of them when trailing ones are optional).
fn matrix<'py>(
    what: &str,
    obj: &Bound<'py, PyAny>,
    columns: &[&str],
) -> PyResult<PyReadonlyArray2<'py, f64>> {
    let a = float_array(what, obj)?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    let a = if shape == [0] {
        a.call_method1("reshape", (0, columns.len()))?
    } else {
        a
    };
    let a = a.cast_into::<PyArray2<f64>>().map_err(|_| {
        argument_error(format!(
            "{what}: expected a 2-D array of rows ({}), got shape {shape:?}",
            columns.join(", ")
        ))
    })?;
    Ok(a.readonly())
}

/// Three numbers (a pose or a control) from an array-like.
fn triple(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<[f64; 3]> {
    let a = float_array(what, obj)?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    if shape != [3] {
        return Err(argument_error(format!(
            "{what}: expected 3 numbers, got shape {shape:?}"
        )));
    }
    let v: Vec<f64> = a.call_method0("tolist")?.extract()?;
    Ok([v[0], v[1], v[2]])
}

/// Reads an (n, k) float array, checking the column count and that every value is finite.
fn rows<const K: usize>(
    what: &str,
    a: &PyReadonlyArray2<'_, f64>,
) -> Result<Vec<[f64; K]>, String> {
    let a = a.as_array();
    if a.ncols() != K {
        return Err(format!(
            "{what}: expected an (n, {K}) array, got shape {:?}",
            a.shape()
        ));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(format!("{what}: contains NaN or infinity"));
    }
    Ok(a.rows()
        .into_iter()
        .map(|r| std::array::from_fn(|j| r[j]))
        .collect())
}

fn matrix_rows<'py, const K: usize>(
    py: Python<'py>,
    data: &[[f64; K]],
) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = data.iter().flatten().copied().collect();
    Array2::from_shape_vec((data.len(), K), flat)
        .expect("rows of K")
        .into_pyarray(py)
}

fn stack_3x3<'py>(py: Python<'py>, ms: &[Matrix3<f64>]) -> Bound<'py, PyArray3<f64>> {
    Array3::from_shape_fn((ms.len(), 3, 3), |(k, i, j)| ms[k][(i, j)]).into_pyarray(py)
}

fn matrix3<'py>(py: Python<'py>, m: &Matrix3<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A motion model x' = f(x, u) with its control noise (σ per control component).
#[pyclass(name = "MotionModel", module = "ramf._core", frozen)]
#[derive(Clone)]
struct PyMotionModel(MotionModel);

#[pymethods]
impl PyMotionModel {
    /// The paper's step model, u = (d, α, unused): move d [m], then turn α [rad].
    #[staticmethod]
    fn paper_step(sigma_distance: f64, sigma_turn: f64) -> PyResult<Self> {
        Ok(Self(MotionModel::PaperStep(
            PaperStep::new(sigma_distance, sigma_turn).py()?,
        )))
    }

    /// Unicycle, u = (v [m/s], ω [rad/s], Δt [s]), integrated exactly on the arc.
    #[staticmethod]
    fn unicycle(sigma_velocity: f64, sigma_angular_velocity: f64) -> PyResult<Self> {
        Ok(Self(MotionModel::Unicycle(
            Unicycle::new(sigma_velocity, sigma_angular_velocity).py()?,
        )))
    }

    /// Odometry, u = (δ_rot1 [rad], δ_trans [m], δ_rot2 [rad]).
    #[staticmethod]
    fn odometry(sigma_rotation: f64, sigma_translation: f64) -> PyResult<Self> {
        Ok(Self(MotionModel::Odometry(
            Odometry::new(sigma_rotation, sigma_translation).py()?,
        )))
    }

    /// Ackermann vehicle with laser offset, u = (v_e [m/s], steering [rad], Δt [s]); a
    /// geometry argument left out is the Victoria Park car's (L 2.83, H 0.76, laser 3.78
    /// ahead of the rear axle and 0.5 left [m]).
    #[staticmethod]
    #[pyo3(signature = (sigma_speed, sigma_steering, wheelbase=None, encoder_offset=None, laser_forward=None, laser_left=None))]
    fn ackermann(
        sigma_speed: f64,
        sigma_steering: f64,
        wheelbase: Option<f64>,
        encoder_offset: Option<f64>,
        laser_forward: Option<f64>,
        laser_left: Option<f64>,
    ) -> PyResult<Self> {
        let [l, h, a, b] = Ackermann::VICTORIA_PARK;
        let (wheelbase, encoder_offset) = (wheelbase.unwrap_or(l), encoder_offset.unwrap_or(h));
        let (laser_forward, laser_left) = (laser_forward.unwrap_or(a), laser_left.unwrap_or(b));
        Ok(Self(MotionModel::Ackermann(
            Ackermann::new(
                wheelbase,
                encoder_offset,
                laser_forward,
                laser_left,
                sigma_speed,
                sigma_steering,
            )
            .py()?,
        )))
    }

    /// The model's name: paper_step, unicycle, odometry or ackermann.
    #[getter]
    fn kind(&self) -> &'static str {
        self.0.kind()
    }

    /// σ of each control component (0 for a time step).
    #[getter]
    fn control_sigmas<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector(py, self.0.control_sigmas().into())
    }

    /// x' = f(x, u).
    fn apply<'py>(
        &self,
        py: Python<'py>,
        pose: [f64; 3],
        control: [f64; 3],
    ) -> Bound<'py, PyArray1<f64>> {
        vector(
            py,
            array_of_pose(&self.0.apply(&pose_of(pose), &Vector3::from(control))),
        )
    }

    /// (J_f_x, J_f_u) at (x, u), each 3 × 3.
    fn jacobians<'py>(
        &self,
        py: Python<'py>,
        pose: [f64; 3],
        control: [f64; 3],
    ) -> (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>) {
        let (j_x, j_u) = self.0.jacobians(&pose_of(pose), &Vector3::from(control));
        (matrix3(py, &j_x), matrix3(py, &j_u))
    }

    fn __repr__(&self) -> String {
        format!("MotionModel.{:?}", self.0)
    }
}

/// A range-bearing sensor: limits, noise σ and beam quantization.
#[pyclass(name = "RangeBearingSensor", module = "ramf._core", frozen)]
#[derive(Clone)]
struct PySensor(RangeBearing);

#[pymethods]
impl PySensor {
    #[new]
    #[pyo3(signature = (*, max_range, sigma_range, sigma_bearing, min_range=0.0, field_of_view=std::f64::consts::TAU, beam_resolution=0.0, offset=[0.0, 0.0, 0.0], detection_probability=1.0, clutter_rate=0.0, huber_threshold=None, landmark_radius=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        max_range: f64,
        sigma_range: f64,
        sigma_bearing: f64,
        min_range: f64,
        field_of_view: f64,
        beam_resolution: f64,
        offset: [f64; 3],
        detection_probability: f64,
        clutter_rate: f64,
        huber_threshold: Option<f64>,
        landmark_radius: f64,
    ) -> PyResult<Self> {
        Ok(Self(
            RangeBearing::new(
                max_range,
                min_range,
                field_of_view,
                beam_resolution,
                sigma_range,
                sigma_bearing,
                pose_of(offset),
            )
            .and_then(|s| s.with_detection(detection_probability, clutter_rate))
            .and_then(|s| s.with_huber_threshold(huber_threshold))
            .and_then(|s| s.with_landmark_radius(landmark_radius))
            .py()?,
        ))
    }

    /// P_D: the probability that a landmark in view is detected at a scan.
    #[getter]
    fn detection_probability(&self) -> f64 {
        self.0.detection_probability
    }
    /// False detections per scan (Poisson mean), uniform over the field of view.
    #[getter]
    fn clutter_rate(&self) -> f64 {
        self.0.clutter_rate
    }
    /// k: the estimators' Huber threshold on a reading's whitened innovation (None: Gaussian).
    #[getter]
    fn huber_threshold(&self) -> Option<f64> {
        self.0.huber_threshold
    }
    /// ρ [m]: landmarks are disks of this radius that hide what lies behind them (0: points).
    #[getter]
    fn landmark_radius(&self) -> f64 {
        self.0.landmark_radius
    }
    /// This sensor with the estimators' Huber threshold k > 0 (None: Gaussian).
    #[pyo3(signature = (k))]
    fn with_huber_threshold(&self, k: Option<f64>) -> PyResult<Self> {
        Ok(Self(self.0.with_huber_threshold(k).py()?))
    }

    /// This sensor with the fields given changed and every other kept, checked as the
    /// constructor checks them. The Huber threshold has its own setter,
    /// `with_huber_threshold` (None there means Gaussian, here "keep").
    #[pyo3(signature = (*, max_range=None, sigma_range=None, sigma_bearing=None, min_range=None, field_of_view=None, beam_resolution=None, offset=None, detection_probability=None, clutter_rate=None, landmark_radius=None))]
    #[allow(clippy::too_many_arguments)]
    fn replace(
        &self,
        max_range: Option<f64>,
        sigma_range: Option<f64>,
        sigma_bearing: Option<f64>,
        min_range: Option<f64>,
        field_of_view: Option<f64>,
        beam_resolution: Option<f64>,
        offset: Option<[f64; 3]>,
        detection_probability: Option<f64>,
        clutter_rate: Option<f64>,
        landmark_radius: Option<f64>,
    ) -> PyResult<Self> {
        let s = &self.0;
        Self::new(
            max_range.unwrap_or(s.max_range),
            sigma_range.unwrap_or(s.sigma_range),
            sigma_bearing.unwrap_or(s.sigma_bearing),
            min_range.unwrap_or(s.min_range),
            field_of_view.unwrap_or(s.field_of_view),
            beam_resolution.unwrap_or(s.beam_resolution),
            offset.unwrap_or_else(|| array_of_pose(&s.offset)),
            detection_probability.unwrap_or(s.detection_probability),
            clutter_rate.unwrap_or(s.clutter_rate),
            s.huber_threshold,
            landmark_radius.unwrap_or(s.landmark_radius),
        )
    }

    #[getter]
    fn max_range(&self) -> f64 {
        self.0.max_range
    }
    #[getter]
    fn min_range(&self) -> f64 {
        self.0.min_range
    }
    #[getter]
    fn field_of_view(&self) -> f64 {
        self.0.field_of_view
    }
    #[getter]
    fn beam_resolution(&self) -> f64 {
        self.0.beam_resolution
    }
    #[getter]
    fn sigma_range(&self) -> f64 {
        self.0.sigma_range
    }
    #[getter]
    fn sigma_bearing(&self) -> f64 {
        self.0.sigma_bearing
    }
    #[getter]
    fn offset<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector(py, array_of_pose(&self.0.offset))
    }

    /// ẑ = h(x, f) = (range, bearing).
    fn predict<'py>(
        &self,
        py: Python<'py>,
        pose: [f64; 3],
        landmark: [f64; 2],
    ) -> Bound<'py, PyArray1<f64>> {
        vector(
            py,
            self.0
                .expected(&pose_of(pose), &Vector2::from(landmark))
                .into(),
        )
    }

    /// Whether each landmark (rows of `landmarks`, (K, 2)) can be read from each pose (rows
    /// of `poses`, (N, 3)): range within [min_range, max_range], bearing within the field
    /// of view, and not hidden behind a nearer one of them (`landmark_radius`), as the
    /// simulator and the filters decide it; an (N, K) bool array.
    fn in_view<'py>(
        &self,
        py: Python<'py>,
        poses: &Bound<'py, PyAny>,
        landmarks: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let poses = rows::<3>("poses", &matrix("poses", poses, &["x", "y", "theta"])?)
            .map_err(argument_error)?;
        let landmarks = rows::<2>("landmarks", &matrix("landmarks", landmarks, &["x", "y"])?)
            .map_err(argument_error)?;
        let poses: Vec<Pose2> = poses.into_iter().map(pose_of).collect();
        let landmarks: Vec<Vector2<f64>> = landmarks.into_iter().map(Vector2::from).collect();
        let mut view = Array2::from_elem((poses.len(), landmarks.len()), false);
        for (x, mut row) in poses.iter().zip(view.rows_mut()) {
            let z: Vec<_> = landmarks.iter().map(|f| self.0.expected(x, f)).collect();
            for ((cell, z), hidden) in row.iter_mut().zip(&z).zip(self.0.hidden(&z)) {
                *cell = !hidden && self.0.in_view(z);
            }
        }
        Ok(view.into_pyarray(py))
    }

    /// f = g(x, z): the landmark that would produce z = (range, bearing) from x.
    fn inverse<'py>(
        &self,
        py: Python<'py>,
        pose: [f64; 3],
        z: [f64; 2],
    ) -> Bound<'py, PyArray1<f64>> {
        vector(py, self.0.inverse(&pose_of(pose), &Vector2::from(z)).into())
    }

    fn __repr__(&self) -> String {
        format!("RangeBearingSensor({:?})", self.0)
    }
}

/// A commanded path: a circle, waypoints, or explicit controls.
#[pyclass(name = "Path", module = "ramf._core", frozen)]
#[derive(Clone)]
struct PyPath(Path);

#[pymethods]
impl PyPath {
    /// Steps of `step_length` [m] on a circle, counter-clockwise from its lowest point.
    #[staticmethod]
    #[pyo3(signature = (center, radius, step_length, laps=1.0, dt=1.0))]
    fn circle(
        center: [f64; 2],
        radius: f64,
        step_length: f64,
        laps: f64,
        dt: f64,
    ) -> PyResult<Self> {
        let path = Path::Circle {
            center: Vector2::from(center),
            radius,
            step_length,
            laps,
            dt,
        };
        path.validate().py()?;
        Ok(Self(path))
    }

    /// Steps towards each waypoint (an (n, 2) array) in turn, turning at most `max_turn` [rad].
    #[staticmethod]
    #[pyo3(signature = (points, step_length, max_turn, laps=1, dt=1.0))]
    fn waypoints(
        points: &Bound<'_, PyAny>,
        step_length: f64,
        max_turn: f64,
        laps: usize,
        dt: f64,
    ) -> PyResult<Self> {
        let points = matrix("points", points, &["x", "y"])?;
        let points = rows::<2>("points", &points).map_err(scenario_error)?;
        let path = Path::Waypoints {
            points: points.into_iter().map(Vector2::from).collect(),
            step_length,
            max_turn,
            laps,
            dt,
        };
        path.validate().py()?;
        Ok(Self(path))
    }

    /// Explicit commands (a (T, 3) array) from `initial_pose`.
    #[staticmethod]
    fn controls(initial_pose: &Bound<'_, PyAny>, controls: &Bound<'_, PyAny>) -> PyResult<Self> {
        let initial_pose = triple("initial_pose", initial_pose)?;
        let controls = matrix("controls", controls, &["u0", "u1", "u2"])?;
        let controls = rows::<3>("controls", &controls).map_err(scenario_error)?;
        let path = Path::Controls {
            initial_pose: pose_of(initial_pose),
            controls: controls.into_iter().map(Vector3::from).collect(),
        };
        path.validate().py()?;
        Ok(Self(path))
    }

    fn __repr__(&self) -> String {
        match &self.0 {
            Path::Controls { controls, .. } => format!("Path.controls({} steps)", controls.len()),
            other => format!("Path.{other:?}"),
        }
    }
}

/// A world to simulate: landmarks, path, motion model and sensor.
#[pyclass(name = "World", module = "ramf._core", frozen)]
struct PyWorld(World);

#[pymethods]
impl PyWorld {
    #[new]
    #[pyo3(signature = (name, landmarks, path, motion, sensor, steps=None, *, scan_at_start=false))]
    fn new(
        name: String,
        landmarks: &Bound<'_, PyAny>,
        path: &PyPath,
        motion: &PyMotionModel,
        sensor: &PySensor,
        steps: Option<usize>,
        scan_at_start: bool,
    ) -> PyResult<Self> {
        let landmarks = matrix("landmarks", landmarks, &["x", "y"])?;
        let landmarks = rows::<2>("landmarks", &landmarks).map_err(scenario_error)?;
        Ok(Self(World {
            name,
            landmarks: landmarks.into_iter().map(Vector2::from).collect(),
            path: path.0.clone(),
            motion: motion.0,
            sensor: sensor.0,
            steps,
            scan_at_start,
        }))
    }

    /// Simulates the world: true path, noisy odometry, scans.
    fn simulate(&self, py: Python<'_>, seed: i128) -> PyResult<PyScenario> {
        let seed = u64::try_from(seed).map_err(|_| {
            argument_error(format!(
                "seed: expected an integer in 0..2^64-1, got {seed}"
            ))
        })?;
        let scenario = py.detach(|| guarded(|| self.0.simulate(seed).py()))?;
        Ok(PyScenario(Arc::new(scenario)))
    }

    /// This world with another name, motion model, sensor or start scan (e.g. to sweep the
    /// noise).
    #[pyo3(signature = (*, name=None, motion=None, sensor=None, scan_at_start=None))]
    fn replace(
        &self,
        name: Option<String>,
        motion: Option<&PyMotionModel>,
        sensor: Option<&PySensor>,
        scan_at_start: Option<bool>,
    ) -> Self {
        let mut world = self.0.clone();
        if let Some(name) = name {
            world.name = name;
        }
        if let Some(motion) = motion {
            world.motion = motion.0;
        }
        if let Some(sensor) = sensor {
            world.sensor = sensor.0;
        }
        if let Some(scan_at_start) = scan_at_start {
            world.scan_at_start = scan_at_start;
        }
        Self(world)
    }

    #[getter]
    fn name(&self) -> &str {
        &self.0.name
    }

    #[getter]
    fn motion(&self) -> PyMotionModel {
        PyMotionModel(self.0.motion)
    }

    #[getter]
    fn sensor(&self) -> PySensor {
        PySensor(self.0.sensor)
    }

    /// Whether the sensor also scans at x₀, before the first control.
    #[getter]
    fn scan_at_start(&self) -> bool {
        self.0.scan_at_start
    }
}

/// The paper's world: `sim` is 0 (noise-free, Fig. 7), 1 (Sim I) or 2 (Sim II).
#[pyfunction]
fn paper_world(sim: i64) -> PyResult<PyWorld> {
    let sim = match sim {
        0 => PaperSim::Noiseless,
        1 => PaperSim::One,
        2 => PaperSim::Two,
        _ => {
            return Err(to_py_err(Error::InvalidParameter {
                name: "sim",
                value: sim as f64,
                reason: "must be 0 (noise-free), 1 or 2",
            }))
        }
    };
    Ok(PyWorld(sim::paper_world(sim)))
}

/// A scenario: ground truth and what the estimators see, as numpy arrays.
#[pyclass(name = "Scenario", module = "ramf._core", frozen)]
struct PyScenario(Arc<Scenario>);

#[pymethods]
impl PyScenario {
    /// A scenario from recorded data. `observations` is (M, 4): step k (taken after control
    /// k; 0: at the start, before any control), range, bearing, true landmark index (-1 if
    /// unknown).
    #[staticmethod]
    #[pyo3(signature = (name, initial_pose, controls, observations, motion, sensor, landmarks=None, true_poses=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_arrays(
        name: String,
        initial_pose: &Bound<'_, PyAny>,
        controls: &Bound<'_, PyAny>,
        observations: &Bound<'_, PyAny>,
        motion: &PyMotionModel,
        sensor: &PySensor,
        landmarks: Option<&Bound<'_, PyAny>>,
        true_poses: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let initial_pose = triple("initial_pose", initial_pose)?;
        let controls = matrix("controls", controls, &["u0", "u1", "u2"])?;
        let observations = matrix(
            "observations",
            observations,
            &["step", "range", "bearing", "id"],
        )?;
        let landmarks = landmarks
            .map(|l| matrix("landmarks", l, &["x", "y"]))
            .transpose()?;
        let true_poses = true_poses
            .map(|t| matrix("true_poses", t, &["x", "y", "theta"]))
            .transpose()?;
        let controls: Vec<Vector3<f64>> = rows::<3>("controls", &controls)
            .map_err(scenario_error)?
            .into_iter()
            .map(Vector3::from)
            .collect();
        let landmarks: Vec<Vector2<f64>> = match landmarks {
            Some(l) => rows::<2>("landmarks", &l)
                .map_err(scenario_error)?
                .into_iter()
                .map(Vector2::from)
                .collect(),
            None => Vec::new(),
        };
        let mut scans = vec![Vec::new(); controls.len() + 1];
        for (i, [step, range, bearing, id]) in rows::<4>("observations", &observations)
            .map_err(scenario_error)?
            .into_iter()
            .enumerate()
        {
            let k = step as usize;
            if step.fract() != 0.0 || step < 0.0 || k > controls.len() {
                return Err(scenario_error(format!(
                    "observations row {i}: step {step} is not an integer in 0..={}",
                    controls.len()
                )));
            }
            let landmark = if id < 0.0 { None } else { Some(id as usize) };
            scans[k].push(Observation {
                range,
                bearing,
                landmark,
            });
        }
        let true_poses = match true_poses {
            Some(t) => rows::<3>("true_poses", &t)
                .map_err(scenario_error)?
                .into_iter()
                .map(pose_of)
                .collect(),
            None => vec![pose_of(initial_pose)],
        };
        if true_poses[0].residual(&pose_of(initial_pose)).norm() > 1e-9 {
            return Err(scenario_error(
                "true_poses[0] differs from initial_pose".into(),
            ));
        }
        let start_scan = scans.remove(0);
        let scenario = Scenario {
            name,
            landmarks,
            true_poses,
            controls,
            scans,
            start_scan,
            motion: motion.0,
            sensor: sensor.0,
        };
        guarded(|| scenario.validate().py())?;
        Ok(Self(Arc::new(scenario)))
    }

    #[getter]
    fn name(&self) -> &str {
        &self.0.name
    }

    /// Number of steps T.
    #[getter]
    fn steps(&self) -> usize {
        self.0.steps()
    }

    /// True landmark positions, (K, 2).
    #[getter]
    fn landmarks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let l: Vec<[f64; 2]> = self.0.landmarks.iter().map(|f| [f[0], f[1]]).collect();
        matrix_rows(py, &l)
    }

    /// True poses x₀ … x_T, (T + 1, 3); only x₀ for data without ground truth.
    #[getter]
    fn true_poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let p: Vec<[f64; 3]> = self.0.true_poses.iter().map(array_of_pose).collect();
        matrix_rows(py, &p)
    }

    /// The known start pose x₀.
    #[getter]
    fn initial_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector(py, array_of_pose(&self.0.initial_pose()))
    }

    /// Measured controls u₁ … u_T, (T, 3).
    #[getter]
    fn controls<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let u: Vec<[f64; 3]> = self.0.controls.iter().map(|u| (*u).into()).collect();
        matrix_rows(py, &u)
    }

    /// Every observation, (M, 4): step (0: the start scan z₀, k: after control k), range,
    /// bearing, true landmark (-1: unknown).
    #[getter]
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let o: Vec<[f64; 4]> = std::iter::once(&self.0.start_scan)
            .chain(&self.0.scans)
            .enumerate()
            .flat_map(|(k, scan)| {
                scan.iter().map(move |z| {
                    [
                        k as f64,
                        z.range,
                        z.bearing,
                        z.landmark.map_or(-1.0, |id| id as f64),
                    ]
                })
            })
            .collect();
        matrix_rows(py, &o)
    }

    #[getter]
    fn motion(&self) -> PyMotionModel {
        PyMotionModel(self.0.motion)
    }

    #[getter]
    fn sensor(&self) -> PySensor {
        PySensor(self.0.sensor)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario('{}', steps={}, landmarks={})",
            self.0.name,
            self.0.steps(),
            self.0.landmarks.len()
        )
    }
}

/// What a batch run produced, as numpy arrays.
#[pyclass(name = "RunResult", module = "ramf._core", frozen)]
struct PyRunResult(RunResult);

#[pymethods]
impl PyRunResult {
    /// The estimator's name.
    #[getter]
    fn estimator(&self) -> &str {
        &self.0.estimator
    }

    /// Pose means x̂₀ … x̂_T, (T + 1, 3).
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let p: Vec<[f64; 3]> = self.0.poses.iter().map(array_of_pose).collect();
        matrix_rows(py, &p)
    }

    /// Pose covariances P₀ … P_T, (T + 1, 3, 3).
    #[getter]
    fn pose_covs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        stack_3x3(py, &self.0.pose_covs)
    }

    /// The final map's landmark ids, (K,).
    #[getter]
    fn landmark_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        Array1::from_iter(self.0.last.landmarks.iter().map(|l| l.id as i64)).into_pyarray(py)
    }

    /// The final map's landmark means, (K, 2).
    #[getter]
    fn landmark_means<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let m: Vec<[f64; 2]> = self
            .0
            .last
            .landmarks
            .iter()
            .map(|l| [l.mean[0], l.mean[1]])
            .collect();
        matrix_rows(py, &m)
    }

    /// The final map's landmark covariances, (K, 2, 2).
    #[getter]
    fn landmark_covs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l = &self.0.last.landmarks;
        Array3::from_shape_fn((l.len(), 2, 2), |(k, i, j)| l[k].cov[(i, j)]).into_pyarray(py)
    }

    /// For each observation (in `Scenario.observations` order), the map landmark id it was
    /// associated with, or -1 where it was not used, (M,).
    #[getter]
    fn associations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        Array1::from_iter(
            self.0
                .associations
                .iter()
                .flatten()
                .map(|a| a.map_or(-1, |id| id as i64)),
        )
        .into_pyarray(py)
    }

    /// The estimator's named counters at the end (resamplings, fusions, floor events, ...).
    #[getter]
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.0.diagnostics.iter().copied().into_py_dict(py)
    }

    /// Wall time of each step [s], (T,).
    #[getter]
    fn step_seconds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        Array1::from_vec(self.0.step_seconds.clone()).into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "RunResult('{}', steps={}, landmarks={})",
            self.0.estimator,
            self.0.step_seconds.len(),
            self.0.last.landmarks.len()
        )
    }
}

/// An option's value from Python: bool, int, float, str, None or a 3-sequence of numbers.
fn value_of(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    use pyo3::types::{PyBool, PyFloat, PyInt, PyString};
    Ok(if v.is_none() {
        Value::None
    } else if v.is_instance_of::<PyBool>() {
        Value::Bool(v.extract()?)
    } else if v.is_instance_of::<PyInt>() {
        Value::Int(v.extract().map_err(|_| {
            to_py_err(Error::InvalidOption {
                key: key.into(),
                message: format!("integer {v} out of range"),
            })
        })?)
    } else if v.is_instance_of::<PyFloat>() {
        Value::Float(v.extract()?)
    } else if v.is_instance_of::<PyString>() {
        Value::Text(v.extract()?)
    } else if let Ok(t) = v.extract::<(f64, f64, f64)>() {
        Value::Triple([t.0, t.1, t.2])
    } else {
        return Err(to_py_err(Error::InvalidOption {
            key: key.into(),
            message: format!("unsupported value of type {}", v.get_type().name()?),
        }));
    })
}

fn values_of(d: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, Value)>> {
    d.map_or(Ok(Vec::new()), |d| {
        d.iter()
            .map(|(k, v)| {
                let key: String = k.extract()?;
                let value = value_of(&key, &v)?;
                Ok((key, value))
            })
            .collect()
    })
}

fn py_value(py: Python<'_>, v: &Value) -> PyResult<Py<PyAny>> {
    Ok(match v {
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        Value::Int(i) => i.into_pyobject(py)?.into_any().unbind(),
        Value::Float(x) => x.into_pyobject(py)?.into_any().unbind(),
        Value::Text(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Triple(t) => (t[0], t[1], t[2]).into_pyobject(py)?.into_any().unbind(),
        Value::None => py.None(),
    })
}

fn dict_of<'py>(py: Python<'py>, values: &[(&str, Value)]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in values {
        d.set_item(*k, py_value(py, v)?)?;
    }
    Ok(d)
}

/// The options of estimator `name` from the keyword arguments (the core checks them).
fn options(
    name: &str,
    options: Option<&Bound<'_, PyDict>>,
    ramf_options: Option<&Bound<'_, PyDict>>,
) -> PyResult<EstimatorOptions> {
    let ramf = ramf_options.map(|d| values_of(Some(d))).transpose()?;
    ramf_core::options::estimator_options(name, &values_of(options)?, ramf.as_deref()).py()
}

/// Checks estimator `name`'s options as `run` would, without running it.
#[pyfunction]
#[pyo3(signature = (name, *, ramf_options=None, **options))]
fn check_options(
    name: &str,
    ramf_options: Option<&Bound<'_, PyDict>>,
    options: Option<&Bound<'_, PyDict>>,
) -> PyResult<()> {
    self::options(name, options, ramf_options).map(drop)
}

/// Every estimator option's default value, by key (`ramf.run`'s keyword arguments): those
/// of `estimator`, or with None the ones every estimator shares (the association method
/// then reads ML, the common base that estimators override).
#[pyfunction]
#[pyo3(signature = (estimator=None))]
fn option_defaults<'py>(py: Python<'py>, estimator: Option<&str>) -> PyResult<Bound<'py, PyDict>> {
    let options = match estimator {
        Some(name) if !filters::ESTIMATORS.contains(&name) => {
            return Err(to_py_err(Error::UnknownEstimator(
                name.into(),
                filters::ESTIMATORS.join(", "),
            )))
        }
        Some(name) => EstimatorOptions::of(name),
        None => EstimatorOptions::default(),
    };
    let values = ramf_core::options::values(&options, ESTIMATOR_FIELDS);
    dict_of(py, &values)
}

/// The default RAMF settings of profile `name` (`ramf` or `ramf-paper`), by key.
#[pyfunction]
#[pyo3(signature = (name, known_correspondences=false))]
fn ramf_defaults<'py>(
    py: Python<'py>,
    name: &str,
    known_correspondences: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let profile = filters::ramf_profile(name, known_correspondences).ok_or_else(|| {
        to_py_err(Error::InvalidArgument(format!(
            "{name}: not a RAMF profile (ramf, ramf-paper)"
        )))
    })?;
    dict_of(py, &ramf_core::options::values(&profile, RAMF_FIELDS))
}

/// The documentation of every option: {"estimator": {key: text}, "ramf": {key: text}}.
#[pyfunction]
fn option_docs(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let estimator = PyDict::new(py);
    for f in ESTIMATOR_FIELDS {
        estimator.set_item(f.key, f.doc)?;
    }
    let ramf = PyDict::new(py);
    for f in RAMF_FIELDS {
        ramf.set_item(f.key, f.doc)?;
    }
    d.set_item("estimator", estimator)?;
    d.set_item("ramf", ramf)?;
    Ok(d)
}

/// Runs `f`, turning a panic into `ramf.errors.InternalError`: a panic is a bug, and it
/// must reach Python as an ordinary exception, never abort the interpreter.
fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|p| Err(internal_error(p)))
}

/// Runs the estimator `name` over the whole scenario (the loop runs in Rust, GIL released).
/// `progress(k)` is called after every `PROGRESS_EVERY`-th step and the last.
#[pyfunction]
#[pyo3(signature = (scenario, name, *, ramf_options=None, progress=None, **options))]
fn run(
    py: Python<'_>,
    scenario: &PyScenario,
    name: &str,
    ramf_options: Option<&Bound<'_, PyDict>>,
    progress: Option<Py<PyAny>>,
    options: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyRunResult> {
    let options = guarded(|| self::options(name, options, ramf_options))?;
    let scenario = Arc::clone(&scenario.0);
    let result = py.detach(|| {
        guarded(|| {
            let mut estimator = filters::build(name, &Setup::of(&scenario), &options).py()?;
            let steps = scenario.steps();
            let mut report = |k: usize| {
                if let Some(callback) = &progress {
                    if k % PROGRESS_EVERY == 0 || k == steps {
                        // A failing progress display must not stop the run.
                        Python::attach(|py| callback.call1(py, (k,)).map(drop).ok());
                    }
                }
            };
            filters::run_observed(estimator.as_mut(), &scenario, &mut report).py()
        })
    });
    Ok(PyRunResult(result?))
}

/// Steps between two progress reports of `run`.
const PROGRESS_EVERY: usize = 1000;

/// The estimator names `run` and `Filter` accept.
#[pyfunction]
fn estimators() -> Vec<&'static str> {
    filters::ESTIMATORS.to_vec()
}

/// A pose belief as numpy arrays: mean (3,) and covariance (3, 3).
type MeanAndCovariance<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

/// One estimator driven step by step: `predict(control)`, `update(observations)`, `estimate()`.
#[pyclass(name = "Filter", module = "ramf._core")]
struct PyFilter {
    estimator: Box<dyn Estimator>,
    motion: MotionModel,
}

#[pymethods]
impl PyFilter {
    #[new]
    #[pyo3(signature = (name, motion, sensor, initial_pose, *, ramf_options=None, **options))]
    fn new(
        name: &str,
        motion: &PyMotionModel,
        sensor: &PySensor,
        initial_pose: &Bound<'_, PyAny>,
        ramf_options: Option<&Bound<'_, PyDict>>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let initial_pose = triple("initial_pose", initial_pose)?;
        let setup = Setup {
            motion: motion.0,
            sensor: sensor.0,
            initial_pose: pose_of(initial_pose),
        };
        if !setup.initial_pose.is_finite() {
            return Err(to_py_err(Error::NonFinite {
                what: "initial_pose",
            }));
        }
        guarded(|| {
            let options = self::options(name, options, ramf_options)?;
            Ok(Self {
                estimator: filters::build(name, &setup, &options).py()?,
                motion: setup.motion,
            })
        })
    }

    #[getter]
    fn name(&self) -> &'static str {
        self.estimator.name()
    }

    /// Time update with one measured control u = (u₀, u₁, u₂).
    fn predict(&mut self, control: &Bound<'_, PyAny>) -> PyResult<()> {
        let control = triple("control", control)?;
        let u = Vector3::from(control);
        if u.iter().any(|v| !v.is_finite()) {
            return Err(to_py_err(Error::NonFinite { what: "control" }));
        }
        if !self.motion.apply(&self.estimator.pose().0, &u).in_world() {
            return Err(argument_error(format!(
                "control: {control:?} takes the pose out of the world (a coordinate past 1e9 m)"
            )));
        }
        guarded(|| self.estimator.predict(&u).py())
    }

    /// Measurement update with one scan: an (m, 2) array of (range, bearing) or (m, 3) with
    /// the true landmark index (-1 unknown). Returns the map id each observation updated (-1: none).
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        observations: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let observations = matrix("observations", observations, &["range", "bearing"])?;
        let a = observations.as_array();
        let scan: Vec<Observation> = match a.ncols() {
            2 => rows::<2>("observations", &observations)
                .map_err(argument_error)?
                .into_iter()
                .map(|[range, bearing]| Observation {
                    range,
                    bearing,
                    landmark: None,
                })
                .collect(),
            3 => rows::<3>("observations", &observations)
                .map_err(argument_error)?
                .into_iter()
                .map(|[range, bearing, id]| Observation {
                    range,
                    bearing,
                    landmark: (id >= 0.0).then_some(id as usize),
                })
                .collect(),
            _ => {
                return Err(argument_error(format!(
                    "observations: expected an (m, 2) or (m, 3) array, got shape {:?}",
                    a.shape()
                )))
            }
        };
        sim::validate_scan(&scan)
            .map_err(|e| match e {
                Error::InvalidScenario(m) => Error::InvalidArgument(format!("observations: {m}")),
                e => e,
            })
            .py()?;
        let report = guarded(|| self.estimator.update(&scan).py())?;
        Ok(Array1::from_iter(
            report
                .associations
                .iter()
                .map(|a| a.map_or(-1, |id| id as i64)),
        )
        .into_pyarray(py))
    }

    /// The pose belief: (mean (3,), covariance (3, 3)).
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<MeanAndCovariance<'py>> {
        let (x, p) = guarded(|| Ok(self.estimator.pose()))?;
        Ok((
            Array1::from_vec(array_of_pose(&x).to_vec()).into_pyarray(py),
            matrix3(py, &p),
        ))
    }

    /// The belief with its map: a dict of numpy arrays (pose, pose_cov, landmark_ids,
    /// landmark_means, landmark_covs).
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = guarded(|| Ok(self.estimator.estimate()))?;
        let d = PyDict::new(py);
        d.set_item(
            "pose",
            Array1::from_vec(array_of_pose(&e.pose).to_vec()).into_pyarray(py),
        )?;
        d.set_item("pose_cov", matrix3(py, &e.pose_cov))?;
        d.set_item(
            "landmark_ids",
            Array1::from_iter(e.landmarks.iter().map(|l| l.id as i64)).into_pyarray(py),
        )?;
        let means: Vec<[f64; 2]> = e.landmarks.iter().map(|l| [l.mean[0], l.mean[1]]).collect();
        d.set_item("landmark_means", matrix_rows(py, &means))?;
        d.set_item(
            "landmark_covs",
            Array3::from_shape_fn((e.landmarks.len(), 2, 2), |(k, i, j)| {
                e.landmarks[k].cov[(i, j)]
            })
            .into_pyarray(py),
        )?;
        Ok(d)
    }

    /// Named counters of the run so far (as `RunResult.diagnostics`).
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guarded(|| Ok(self.estimator.diagnostics()))?.into_py_dict(py)
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("HUBER_THRESHOLD_2D", ramf_core::models::HUBER_THRESHOLD_2D)?;
    m.add_class::<PyMotionModel>()?;
    m.add_class::<PySensor>()?;
    m.add_class::<PyPath>()?;
    m.add_class::<PyWorld>()?;
    m.add_class::<PyScenario>()?;
    m.add_class::<PyRunResult>()?;
    m.add_class::<PyFilter>()?;
    m.add_function(wrap_pyfunction!(paper_world, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(estimators, m)?)?;
    m.add_function(wrap_pyfunction!(option_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(check_options, m)?)?;
    m.add_function(wrap_pyfunction!(ramf_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(option_docs, m)?)?;
    Ok(())
}
