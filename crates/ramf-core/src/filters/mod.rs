//! The estimator interface every filter implements, and the batch run loop.
//!
//! A step is `predict(u_k)` then `update(z_k)`; `pose()` is the belief after it and
//! `estimate()` adds the map. `update` reports, per observation, which map landmark it
//! was associated with, so association quality is measured without hidden state.

pub mod dead_reckoning;

pub use dead_reckoning::DeadReckoning;

use crate::error::{Error, Result};
use crate::geometry::Pose2;
use crate::models::{Control, MotionModel, Observation, RangeBearing};
use crate::sim::Scenario;
use nalgebra::{Matrix2, Matrix3, Vector2};
use std::time::Instant;

/// One landmark of an estimated map.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkEstimate {
    /// The estimator's own identifier (what [`UpdateReport::associations`] refers to).
    pub id: usize,
    pub mean: Vector2<f64>,
    pub cov: Matrix2<f64>,
}

/// The estimator's belief: pose mean and covariance and the map.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub pose: Pose2,
    pub pose_cov: Matrix3<f64>,
    pub landmarks: Vec<LandmarkEstimate>,
}

/// What an update did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct UpdateReport {
    /// For each observation of the scan, the map landmark it updated or created; None if
    /// it was not used (discarded by a gate, or an estimator without a map).
    pub associations: Vec<Option<usize>>,
}

/// A recursive estimator of the robot pose (and, for SLAM, the map).
pub trait Estimator: Send + Sync {
    /// The name used on the command line.
    fn name(&self) -> &'static str;
    /// Time update with the measured control u_k.
    fn predict(&mut self, control: &Control) -> Result<()>;
    /// Measurement update with one scan.
    fn update(&mut self, scan: &[Observation]) -> Result<UpdateReport>;
    /// The current pose belief (mean, covariance).
    fn pose(&self) -> (Pose2, Matrix3<f64>);
    /// The current pose belief and map.
    fn estimate(&self) -> Estimate;
}

/// Options shared by every estimator, with the defaults of RAMF.md.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorOptions {
    /// Seeds the estimator's own random generator (particle filters), on
    /// [`Stream::Estimator`](crate::random::Stream::Estimator).
    pub seed: u64,
    /// Number of particles (particle filters only).
    pub particles: usize,
    /// Use the observations' true landmark ids instead of data association.
    pub known_correspondences: bool,
}

impl Default for EstimatorOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            particles: 200,
            known_correspondences: false,
        }
    }
}

/// The estimator names `build` accepts.
pub const ESTIMATORS: &[&str] = &["dr"];

/// What every estimator is built from: the models it assumes and the known start pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    pub motion: MotionModel,
    pub sensor: RangeBearing,
    pub initial_pose: Pose2,
}

impl Setup {
    /// The models and start pose of a scenario.
    pub fn of(scenario: &Scenario) -> Self {
        Self {
            motion: scenario.motion,
            sensor: scenario.sensor,
            initial_pose: scenario.initial_pose(),
        }
    }
}

/// Builds the estimator called `name` (one of [`ESTIMATORS`]).
pub fn build(name: &str, setup: &Setup, options: &EstimatorOptions) -> Result<Box<dyn Estimator>> {
    let _ = options;
    match name {
        "dr" => Ok(Box::new(DeadReckoning::new(
            setup.motion,
            setup.initial_pose,
        ))),
        _ => Err(Error::UnknownEstimator(name.into(), ESTIMATORS.join(", "))),
    }
}

/// What a batch run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub estimator: String,
    /// Pose means x̂₀ … x̂_T (x̂₀ = the known start).
    pub poses: Vec<Pose2>,
    /// Pose covariances P₀ … P_T.
    pub pose_covs: Vec<Matrix3<f64>>,
    /// Per step, the association of each observation of that step's scan.
    pub associations: Vec<Vec<Option<usize>>>,
    /// The final estimate (pose and map).
    pub last: Estimate,
    /// Wall time of each step (predict + update) [s].
    pub step_seconds: Vec<f64>,
}

/// Runs an estimator over a whole scenario: predict with each control, update with each scan.
pub fn run(estimator: &mut dyn Estimator, scenario: &Scenario) -> Result<RunResult> {
    scenario.validate()?;
    let t = scenario.steps();
    let (x0, p0) = estimator.pose();
    let mut poses = Vec::with_capacity(t + 1);
    let mut pose_covs = Vec::with_capacity(t + 1);
    let mut associations = Vec::with_capacity(t);
    let mut step_seconds = Vec::with_capacity(t);
    poses.push(x0);
    pose_covs.push(p0);
    for (u, scan) in scenario.controls.iter().zip(&scenario.scans) {
        let start = Instant::now();
        estimator.predict(u)?;
        let report = estimator.update(scan)?;
        step_seconds.push(start.elapsed().as_secs_f64());
        let (x, p) = estimator.pose();
        poses.push(x);
        pose_covs.push(p);
        associations.push(report.associations);
    }
    Ok(RunResult {
        estimator: estimator.name().into(),
        poses,
        pose_covs,
        associations,
        last: estimator.estimate(),
        step_seconds,
    })
}
