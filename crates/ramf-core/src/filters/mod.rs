//! The estimator interface every filter implements, and the batch run loop.
//!
//! A step is `predict(u_k)` then `update(z_k)`; `pose()` is the belief after it and
//! `estimate()` adds the map. `update` reports, per observation, which map landmark it
//! was associated with, so association quality is measured without hidden state.

pub mod amf;
pub mod dead_reckoning;
pub mod ekf;
pub mod fastslam;
pub mod fusion;
pub mod joint;
pub mod kalman;
pub mod particles;
pub mod ramf;
pub mod rmf;
pub mod scan_fusion;
pub mod ugpf;
pub mod ukf;

pub use dead_reckoning::DeadReckoning;
pub use fastslam::{FastSlam, Proposal};
pub use ramf::{Ramf, RamfOptions};

use crate::association::{AssociationOptions, Method};
use crate::error::{at_least_one, Error, Result};
use crate::geometry::Pose2;
use crate::map::{Existence, TrackPolicy};
use crate::models::{Control, MotionModel, Observation, RangeBearing};
use crate::sim::Scenario;
use crate::unscented::UnscentedParameters;
use nalgebra::{Matrix2, Matrix3, Vector2};
use std::time::Instant;

/// A reading paired with a map landmark: the landmark's id, z, and the noise R the reading
/// enters the update with (the sensor's, or its robust inflation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    pub landmark: usize,
    pub z: Vector2<f64>,
    pub noise: Matrix2<f64>,
}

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
    /// For estimators that keep several hypotheses (particles): the associations of every
    /// observation so far as the hypothesis behind [`Estimator::estimate`] made them,
    /// which may differ from what each step's report said.
    fn association_history(&self) -> Option<Vec<Option<usize>>> {
        None
    }
    /// Named counters and figures of the run so far (resamplings, floor events, fusions).
    fn diagnostics(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// Options shared by every estimator, with the defaults of RAMF.md. An estimator ignores
/// the options it has no use for (dead reckoning ignores all but none matter to it).
/// Their keys and user-facing documentation: [`crate::options::ESTIMATOR_FIELDS`].
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorOptions {
    /// Seeds the estimator's own random generator (particle filters), on
    /// [`Stream::Estimator`](crate::random::Stream::Estimator).
    pub seed: u64,
    /// Number of particles (particle filters only); 200 as in the paper.
    pub particles: usize,
    /// Gating, new landmarks, known correspondences.
    pub association: AssociationOptions,
    /// When landmarks are confirmed and dropped.
    pub tracks: TrackPolicy,
    /// FastSLAM resamples when the effective sample size falls below this fraction of the
    /// particles; 0.5 (Doucet et al. 2000's usual choice), FastSLAM 1.0 0.75
    /// ([`default_resample_threshold`]). 1 resamples at every update. (RAMF's UGPF refits a
    /// Gaussian instead: [`RamfOptions`]'s `redraw_below`.)
    pub resample_threshold: f64,
    /// Sigma-point scaling of UKF-SLAM's transforms (each over ≤ 6 states): α = 1, β = 2,
    /// κ = 0, so the points sit at ±√n σ and capture the heading's nonlinearity.
    pub unscented: UnscentedParameters,
    /// Add the beam quantization variance res²/12 to σ_b² (RAMF.md §7); on by default.
    pub bearing_quantization: bool,
    /// RAMF's own settings; None takes the profile's ([`RamfOptions::repaired`] for
    /// `ramf`, [`RamfOptions::paper`] for `ramf-paper`).
    pub ramf: Option<RamfOptions>,
    /// EKF/UKF-SLAM refuse a landmark beyond this many: their step costs O(K²) (30 ms at
    /// K = 1,000 with four sightings a scan, docs/performance.md), so past 5,000 a step
    /// takes about a second and the joint covariance 800 MB.
    pub joint_max_landmarks: usize,
    /// EKF/UKF-SLAM refuse a scan of more readings: each reading's update (or new
    /// landmark) costs O(K²) on the joint covariance, so a scan of m new readings costs
    /// O(m³) (2,000 took over 100 s; 1,000 new readings on an empty map take 7.6 s for
    /// EKF-SLAM and 2.0 s for UKF-SLAM, measured through `ramf.Filter.update`).
    pub joint_max_scan_readings: usize,
}

impl Default for EstimatorOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            particles: 200,
            association: AssociationOptions::default(),
            tracks: TrackPolicy::default(),
            resample_threshold: 0.5,
            unscented: UnscentedParameters {
                alpha: 1.0,
                beta: 2.0,
                kappa: 0.0,
            },
            bearing_quantization: true,
            ramf: None,
            joint_max_landmarks: 5_000,
            joint_max_scan_readings: 1_000,
        }
    }
}

impl EstimatorOptions {
    /// Checks every option's range.
    pub fn validate(&self) -> Result<()> {
        at_least_one("particles", self.particles as u64)?;
        if self.particles > MAX_PARTICLES {
            return Err(Error::TooLarge(format!(
                "particles: {}; at most {MAX_PARTICLES}: a FastSLAM particle holds its pose \
                 and map (a few hundred bytes at the start, more as the map grows), so past \
                 10⁶ the memory runs out before the first step",
                self.particles
            )));
        }
        at_least_one("joint_max_landmarks", self.joint_max_landmarks as u64)?;
        at_least_one(
            "joint_max_scan_readings",
            self.joint_max_scan_readings as u64,
        )?;
        let t = self.resample_threshold;
        if !(t > 0.0 && t <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "resample_threshold",
                value: t,
                reason: "must be in (0, 1]",
            });
        }
        self.unscented.validate("unscented")?;
        self.association.validate()?;
        self.tracks.validate()?;
        self.ramf.as_ref().map_or(Ok(()), RamfOptions::validate)
    }
}

/// How estimator `name` associates unless told otherwise: JCBB for EKF-SLAM, UKF-SLAM and
/// FastSLAM 2.0, ML for the others (dead reckoning associates nothing); the constellation
/// match on for EKF-SLAM, UKF-SLAM, FastSLAM 2.0 and `ramf`.
///
/// The method by the two-part rule of docs/results.md ("Association"). (a) On the simulated
/// grid (the suite, 30 seeds, and paper Sim I/II, 100 seeds), JCBB against ML on equal
/// seeds in association errors, ATE and aligned map, paired t-tests Holm-corrected at 5%:
/// none may find JCBB worse and one must find it better; `ramf` fails (sparse 180° grid,
/// ATE +29 m), FastSLAM 1.0 shows no difference (its particle pose is a point, so its JCBB
/// is only a joint χ² over independent readings). (b) On the recordings (MR.CLAM 7 robots
/// 1-5, Victoria Park; particle filters over 4 seeds), JCBB's aligned ATE over ML's,
/// geometric mean, at most 1: `ramf-paper` fails (1.34: its joint gate rests on a map kept
/// independent of the pose), FastSLAM 2.0 passes narrowly (0.99).
///
/// The constellation match by the rare-failure rule of docs/results.md ("Constellation"):
/// over 100 seeds × 8 worlds, fewer broken runs (map > 3× the same seed's known-id map) by
/// a sign test at 5%, no world with more than 2 more, no world's mean worse by 2 standard
/// errors; for a particle filter also the recordings (MR.CLAM 7 robots 1-5, Victoria Park,
/// particle seeds 1-4: geometric mean of the ATE ratios at most 1.05, none above 1.25).
/// FastSLAM 2.0 passes with the quorum and its fit judged against the particles' mixture
/// (session 26; per particle it broke `clustered`), FastSLAM 1.0 showed no difference when
/// last judged (its match could not act then), and `ramf-paper` stays the printed method.
pub fn default_association(name: &str) -> AssociationOptions {
    AssociationOptions {
        method: match name {
            "ekf" | "ukf" | "fastslam2" => Method::Jcbb,
            _ => Method::Ml,
        },
        constellation: matches!(name, "ekf" | "ukf" | "fastslam2" | "ramf"),
        ..AssociationOptions::default()
    }
}

/// Each particle filter's resampling threshold, chosen by the rule of docs/results.md
/// ("FastSLAM's resampling threshold", written before the numbers: no cell of Sim I/II and
/// the suite worse by 2 paired s.e., one better, the recordings' geometric-mean ATE ratio
/// at most 1). FastSLAM 1.0 at 0.75: no cell worse, its clutter map better, recordings
/// 0.90; it resamples after 99 % of the scans either way, so its Sim I/II runs are the
/// same. FastSLAM 2.0 stays at 0.5: every candidate worse somewhere (clutter ATE).
pub fn default_resample_threshold(name: &str) -> f64 {
    match name {
        "fastslam1" => 0.75,
        _ => 0.5,
    }
}

/// When estimator `name` keeps a landmark it found (without ids; known correspondences
/// need no track rule): by evidence with each landmark's own detection rate (κ = 2) for
/// UKF-SLAM, by counts for the others.
///
/// By the existence rule of docs/results.md ("Landmark existence", written before its
/// runs): the suite and paper Sim I/II, 30 seeds, no world's mean ATE or aligned map worse
/// by 2 paired s.e. and one better; the recordings (MR.CLAM 7 robots 1-5, Victoria Park)
/// at fresh particle seeds, geometric-mean ATE ratio at most 1. UKF-SLAM passes (`random`
/// map better, recordings 0.955) and holds on seeds 30-59; EKF-SLAM improves no world,
/// the particle filters and RAMF lose on `clutter` or the recordings.
pub fn default_tracks(name: &str) -> TrackPolicy {
    let mut policy = TrackPolicy::default();
    if name == "ukf" {
        policy.existence = Existence::Evidence;
        policy.concentration = Some(2.0);
    }
    policy
}

impl EstimatorOptions {
    /// The defaults of estimator `name`: [`EstimatorOptions::default`] with its
    /// [`default_association`], [`default_tracks`] and [`default_resample_threshold`].
    pub fn of(name: &str) -> Self {
        Self {
            association: default_association(name),
            tracks: default_tracks(name),
            resample_threshold: default_resample_threshold(name),
            ..Self::default()
        }
    }
    /// What a filter runs with: the options validated, the track policy weighted for its
    /// sensor ([`TrackPolicy::for_sensor`]).
    pub fn for_filter(mut self, sensor: &RangeBearing) -> Result<Self> {
        self.validate()?;
        self.tracks = self.tracks.for_sensor(sensor, &self.association);
        Ok(self)
    }
}

/// The RAMF profile an estimator name stands for: [`RamfOptions::repaired`] for `ramf`,
/// [`RamfOptions::paper`] for `ramf-paper`, None for the other estimators.
pub fn ramf_profile(name: &str, known_correspondences: bool) -> Option<RamfOptions> {
    match name {
        "ramf" => Some(RamfOptions::repaired(known_correspondences)),
        "ramf-paper" => Some(RamfOptions::paper(known_correspondences)),
        _ => None,
    }
}

/// The most particles a particle filter may have (checked before any is allocated).
pub const MAX_PARTICLES: usize = 1_000_000;

/// The estimator names `build` accepts.
pub const ESTIMATORS: &[&str] = &[
    "dr",
    "ekf",
    "ukf",
    "fastslam1",
    "fastslam2",
    "ramf",
    "ramf-paper",
];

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
    options.validate()?;
    // Every estimator but dead reckoning weighs a reading by its noise covariance, which
    // must be positive definite (a simulation may still read without noise).
    for (key, value) in [
        ("sigma_range", setup.sensor.sigma_range),
        ("sigma_bearing", setup.sensor.sigma_bearing),
    ] {
        if name != "dr" && (value.is_nan() || value <= 0.0) {
            return Err(Error::InvalidParameter {
                name: key,
                value,
                reason: "the estimators weigh readings by their noise: it must be > 0",
            });
        }
    }
    let (setup, options) = (*setup, options.clone());
    Ok(match name {
        "dr" => Box::new(DeadReckoning::new(setup.motion, setup.initial_pose)),
        "ekf" => Box::new(ekf::ekf_slam(setup, options)?),
        "ukf" => Box::new(ukf::ukf_slam(setup, options)?),
        "fastslam1" => Box::new(FastSlam::new(Proposal::Motion, setup, options)?),
        "fastslam2" => Box::new(FastSlam::new(Proposal::Measurement, setup, options)?),
        "ramf" | "ramf-paper" => {
            let name = if name == "ramf" { "ramf" } else { "ramf-paper" };
            let known = options.association.known_correspondences;
            let profile = options.ramf.or_else(|| ramf_profile(name, known));
            let profile = profile.ok_or_else(|| Error::Internal(format!("{name}: no profile")))?;
            Box::new(Ramf::new(name, setup, options, profile)?)
        }
        _ => return Err(Error::UnknownEstimator(name.into(), ESTIMATORS.join(", "))),
    })
}

/// What a batch run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub estimator: String,
    /// Pose means x̂₀ … x̂_T (x̂₀ = the known start).
    pub poses: Vec<Pose2>,
    /// Pose covariances P₀ … P_T.
    pub pose_covs: Vec<Matrix3<f64>>,
    /// Per scan z₀ … z_T, the association of each of its observations (z₀ is empty where
    /// the start is not observed).
    pub associations: Vec<Vec<Option<usize>>>,
    /// The final estimate (pose and map).
    pub last: Estimate,
    /// Wall time of each step (predict + update) \[s\].
    pub step_seconds: Vec<f64>,
    /// The estimator's diagnostics at the end ([`Estimator::diagnostics`]).
    pub diagnostics: Vec<(&'static str, f64)>,
}

/// Runs an estimator over a whole scenario: update with the start scan z₀ (if any), then
/// predict with each control and update with each scan.
pub fn run(estimator: &mut dyn Estimator, scenario: &Scenario) -> Result<RunResult> {
    run_observed(estimator, scenario, &mut |_| {})
}

/// [`run`], calling `on_step(k)` after each step k (1-based): a progress report.
pub fn run_observed(
    estimator: &mut dyn Estimator,
    scenario: &Scenario,
    on_step: &mut dyn FnMut(usize),
) -> Result<RunResult> {
    scenario.validate()?;
    let t = scenario.steps();
    let mut poses = Vec::with_capacity(t + 1);
    let mut pose_covs = Vec::with_capacity(t + 1);
    let mut associations = Vec::with_capacity(t + 1);
    let mut step_seconds = Vec::with_capacity(t);
    associations.push(if scenario.start_scan.is_empty() {
        Vec::new()
    } else {
        estimator
            .update(&scenario.start_scan)
            .map_err(|e| e.at_step(0))?
            .associations
    });
    let (x0, p0) = estimator.pose();
    poses.push(x0);
    pose_covs.push(p0);
    for (k, (u, scan)) in scenario.controls.iter().zip(&scenario.scans).enumerate() {
        let start = Instant::now();
        let report = estimator
            .predict(u)
            .and_then(|()| estimator.update(scan))
            .map_err(|e| e.at_step(k + 1))?;
        step_seconds.push(start.elapsed().as_secs_f64());
        let (x, p) = estimator.pose();
        poses.push(x);
        pose_covs.push(p);
        associations.push(report.associations);
        on_step(k + 1);
    }
    if let Some(history) = estimator.association_history() {
        let mut rest = history.into_iter();
        for step in &mut associations {
            for a in step.iter_mut() {
                *a = rest.next().flatten();
            }
        }
    }
    Ok(RunResult {
        estimator: estimator.name().into(),
        poses,
        pose_covs,
        associations,
        last: estimator.estimate(),
        step_seconds,
        diagnostics: estimator.diagnostics(),
    })
}
