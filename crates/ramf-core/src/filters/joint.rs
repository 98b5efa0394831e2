//! Joint-Gaussian SLAM: one N(x, P) over the pose and every landmark,
//! x = (x, y, θ, f₁ₓ, f₁ᵧ, …, f_Kₓ, f_Kᵧ) (Smith, Self & Cheeseman 1990).
//!
//! Everything EKF-SLAM and UKF-SLAM share lives here: the state and its bookkeeping,
//! landmark augmentation and removal, data association and track management. They differ
//! only in how they linearize, which a [`Linearization`] supplies. Each associated reading
//! enters with R, or with the sensor's Huber inflation of it from its innovation now
//! ([`crate::models::RangeBearing::robust_noise`]).

use super::{Estimate, Estimator, EstimatorOptions, LandmarkEstimate, Setup, UpdateReport};
use crate::association::{Decision, Frontend};
use crate::error::{Error, Result};
use crate::geometry::Pose2;
use crate::jcbb::Correlations;
use crate::map::Track;
use crate::models::{Control, Observation};
use crate::spatial::Grid;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Matrix3x2, Vector2};
use std::collections::HashMap;

/// Index of θ in the joint state; the only angle in it.
pub const HEADING: usize = 2;

/// The joint state and its landmark bookkeeping.
#[derive(Debug, Clone)]
pub struct JointState {
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
    /// Slot k holds state rows 3 + 2k and 4 + 2k.
    pub slots: Vec<Slot>,
}

/// One landmark of the joint state.
#[derive(Debug, Clone, Copy)]
pub struct Slot {
    pub id: usize,
    pub track: Track,
}

impl JointState {
    /// The state at the known start pose: P₀ = 0, no landmarks.
    pub fn new(x0: &Pose2) -> Self {
        Self {
            mean: DVector::from_column_slice(x0.to_vector().as_slice()),
            cov: DMatrix::zeros(3, 3),
            slots: Vec::new(),
        }
    }

    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.mean[0], self.mean[1], self.mean[2])
    }

    pub fn pose_cov(&self) -> Matrix3<f64> {
        self.cov.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Replaces the pose mean, its covariance (symmetrized) and its cross-covariance with
    /// the map (3 × 2K): the result of a time update, which moves nothing else.
    pub fn set_pose(&mut self, x: &Pose2, p_xx: &Matrix3<f64>, p_xm: &DMatrix<f64>) {
        let n = self.mean.len();
        self.mean.fixed_rows_mut::<3>(0).copy_from(&x.to_vector());
        self.cov
            .view_mut((0, 0), (3, 3))
            .copy_from(&(0.5 * (p_xx + p_xx.transpose())));
        self.cov.view_mut((0, 3), (3, n - 3)).copy_from(p_xm);
        self.cov
            .view_mut((3, 0), (n - 3, 3))
            .copy_from(&p_xm.transpose());
    }

    /// State indices of the pose and of the landmark in `slot`.
    pub fn pose_and_landmark(slot: usize) -> [usize; 5] {
        [0, 1, 2, 3 + 2 * slot, 4 + 2 * slot]
    }

    pub fn landmark_mean(&self, slot: usize) -> Vector2<f64> {
        Vector2::new(self.mean[3 + 2 * slot], self.mean[4 + 2 * slot])
    }

    pub fn landmark_cov(&self, slot: usize) -> Matrix2<f64> {
        self.cov
            .fixed_view::<2, 2>(3 + 2 * slot, 3 + 2 * slot)
            .into_owned()
    }

    /// Appends a landmark with mean f, covariance P_ff and cross-covariance P_f,: (2 × n)
    /// with the current state.
    pub fn augment(
        &mut self,
        id: usize,
        f: &Vector2<f64>,
        p_ff: &Matrix2<f64>,
        p_fx: &DMatrix<f64>,
    ) {
        let n = self.mean.len();
        let mut mean = self.mean.clone().resize_vertically(n + 2, 0.0);
        mean[n] = f[0];
        mean[n + 1] = f[1];
        let mut cov = self.cov.clone().resize(n + 2, n + 2, 0.0);
        cov.view_mut((n, 0), (2, n)).copy_from(p_fx);
        cov.view_mut((0, n), (n, 2)).copy_from(&p_fx.transpose());
        cov.view_mut((n, n), (2, 2)).copy_from(p_ff);
        self.mean = mean;
        self.cov = cov;
        self.slots.push(Slot {
            id,
            track: Track::first_sighting(),
        });
    }

    /// Removes the landmarks in `drop` (slot indices): their rows and columns go.
    pub fn remove(&mut self, drop: &[usize]) {
        if drop.is_empty() {
            return;
        }
        let keep: Vec<usize> = (0..3)
            .chain(
                (0..self.slots.len())
                    .filter(|s| !drop.contains(s))
                    .flat_map(|s| [3 + 2 * s, 4 + 2 * s]),
            )
            .collect();
        self.mean = DVector::from_iterator(keep.len(), keep.iter().map(|&i| self.mean[i]));
        self.cov = crate::linalg::block(&self.cov, &keep, &keep);
        let mut k = 0;
        self.slots.retain(|_| {
            k += 1;
            !drop.contains(&(k - 1))
        });
    }
}

/// The joint covariance as JCBB reads it, landmarks named by their ids.
struct JointCorrelations<'a> {
    state: &'a JointState,
    slot_of: &'a HashMap<usize, usize>,
}

impl JointCorrelations<'_> {
    fn row(&self, id: usize) -> usize {
        3 + 2 * self.slot_of[&id]
    }
}

impl Correlations for JointCorrelations<'_> {
    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        (self.state.pose(), self.state.pose_cov())
    }
    fn landmark_mean(&self, id: usize) -> Vector2<f64> {
        self.state.landmark_mean(self.slot_of[&id])
    }
    fn landmark_cov(&self, id: usize) -> Matrix2<f64> {
        self.between(id, id)
    }
    fn pose_landmark(&self, id: usize) -> Matrix3x2<f64> {
        self.state
            .cov
            .fixed_view::<3, 2>(0, self.row(id))
            .into_owned()
    }
    fn between(&self, a: usize, b: usize) -> Matrix2<f64> {
        let (i, j) = (self.row(a), self.row(b));
        self.state.cov.fixed_view::<2, 2>(i, j).into_owned()
    }
}

/// How a joint-Gaussian filter propagates and corrects its state.
pub trait Linearization: Send + Sync {
    /// The name used on the command line.
    fn name(&self) -> &'static str;
    /// Time update of the pose block (and its cross-covariances) with control u.
    fn predict(&self, state: &mut JointState, setup: &Setup, control: &Control) -> Result<()>;
    /// (ν, S) of observation z against the landmark in `slot`.
    fn innovation(
        &self,
        state: &JointState,
        setup: &Setup,
        slot: usize,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Result<(Vector2<f64>, Matrix2<f64>)>;
    /// Measurement update with observation z of the landmark in `slot`.
    fn update(
        &self,
        state: &mut JointState,
        setup: &Setup,
        slot: usize,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Result<()>;
    /// The new landmark's (mean, covariance, cross-covariance with the state) from z.
    fn initialize(
        &self,
        state: &JointState,
        setup: &Setup,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Result<(Vector2<f64>, Matrix2<f64>, DMatrix<f64>)>;
    /// Named counters of the linearization (covariance repairs, for one).
    fn diagnostics(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// `error`, met in a step from `state`, said in the linearization's terms where it can
    /// say why.
    fn explain(&self, _state: &JointState, error: Error) -> Error {
        error
    }
}

/// A joint-Gaussian SLAM filter: association, track management and bookkeeping around a
/// [`Linearization`].
pub struct JointSlam<L: Linearization> {
    linearization: L,
    setup: Setup,
    options: EstimatorOptions,
    /// R as the estimator assumes it (σ_b² + res²/12 with beams, by default).
    noise: Matrix2<f64>,
    frontend: Frontend,
    state: JointState,
    grid: Grid,
    slot_of: HashMap<usize, usize>,
    landmark_of_truth: HashMap<usize, usize>,
    next_id: usize,
    /// Largest landmark variance trace at initialization: marginals only shrink after
    /// it, so it bounds every landmark's, for the association search radius.
    max_landmark_trace: f64,
}

impl<L: Linearization> JointSlam<L> {
    pub fn new(linearization: L, setup: Setup, options: EstimatorOptions) -> Result<Self> {
        let options = options.for_filter(&setup.sensor)?;
        let noise = setup.sensor.noise_covariance(options.bearing_quantization);
        Ok(Self {
            frontend: Frontend::new(options.association, setup.sensor, noise),
            linearization,
            grid: Grid::new(setup.sensor.max_range.max(1.0)),
            state: JointState::new(&setup.initial_pose),
            setup,
            options,
            noise,
            slot_of: HashMap::new(),
            landmark_of_truth: HashMap::new(),
            next_id: 0,
            max_landmark_trace: 0.0,
        })
    }

    /// The joint state (for tests and diagnostics).
    pub fn state(&self) -> &JointState {
        &self.state
    }

    fn decide(&self, scan: &[Observation]) -> Result<Vec<Decision>> {
        let correlations = JointCorrelations {
            state: &self.state,
            slot_of: &self.slot_of,
        };
        self.frontend.associate(
            scan,
            &self.landmark_of_truth,
            &correlations,
            self.max_landmark_trace,
            |p, radius| self.grid.near(p, radius),
            |id, z| {
                let slot = self.slot_of[&id];
                self.linearization
                    .innovation(&self.state, &self.setup, slot, z, &self.noise)
            },
        )
    }

    /// R for reading z of the landmark in `slot`, robust to the sensor's tails
    /// ([`crate::models::RangeBearing::robust_noise`]) from its innovation now.
    fn reading_noise(&self, slot: usize, z: &Vector2<f64>) -> Result<Matrix2<f64>> {
        if self.setup.sensor.huber_threshold.is_none() {
            return Ok(self.noise);
        }
        let (nu, s) =
            self.linearization
                .innovation(&self.state, &self.setup, slot, z, &self.noise)?;
        Ok(self.setup.sensor.robust_noise(&self.noise, &nu, &s))
    }

    fn reindex(&mut self) {
        self.slot_of = self
            .state
            .slots
            .iter()
            .enumerate()
            .map(|(k, s)| (s.id, k))
            .collect();
        for (k, s) in self.state.slots.iter().enumerate() {
            self.grid.insert(s.id, &self.state.landmark_mean(k));
        }
    }

    /// One scan: association, the updates, missed landmarks dropped, new ones started.
    fn update_scan(&mut self, scan: &[Observation]) -> Result<UpdateReport> {
        let limit = self.options.joint_max_scan_readings;
        if scan.len() > limit {
            return Err(Error::TooLarge(format!(
                "EKF/UKF-SLAM: a scan of {} readings; at most {limit} (joint_max_scan_readings: \
                 each reading costs O(K²) on the joint covariance, so such a scan costs O(m³)): \
                 raise it if you mean it, or use fastslam1, fastslam2 or ramf",
                scan.len()
            )));
        }
        let decisions = self.decide(scan)?;
        let mut associations = vec![None; scan.len()];
        let mut seen = vec![false; self.state.slots.len()];
        for (m, d) in decisions.iter().enumerate() {
            if let Decision::Landmark(id) = d {
                let slot = self.slot_of[id];
                let z = scan[m].z();
                let noise = self.reading_noise(slot, &z)?;
                self.linearization
                    .update(&mut self.state, &self.setup, slot, &z, &noise)?;
                self.state.slots[slot].track.seen(&self.options.tracks);
                seen[slot] = true;
                associations[m] = Some(*id);
            }
        }
        // Landmarks that should have been seen and were not (by slot).
        let policy = self.options.tracks;
        let state = &self.state;
        let slots = state.slots.iter().enumerate();
        let unseen = self.frontend.unseen_in_view(
            &policy,
            &state.pose(),
            &state.pose_cov(),
            slots.map(|(k, s)| (k, state.landmark_mean(k), state.landmark_cov(k), s.track)),
            |k| seen[k],
        );
        let drop: Vec<usize> = unseen
            .into_iter()
            .filter(|&(k, in_view)| self.state.slots[k].track.missed(&policy, false, in_view))
            .map(|(k, _)| k)
            .collect();
        for &k in &drop {
            self.grid.remove(self.state.slots[k].id);
        }
        self.state.remove(&drop);
        for (m, d) in decisions.iter().enumerate() {
            if *d == Decision::New {
                let z = scan[m].z();
                let (f, p_ff, p_fx) =
                    self.linearization
                        .initialize(&self.state, &self.setup, &z, &self.noise)?;
                let limit = self.options.joint_max_landmarks;
                if self.state.slots.len() >= limit {
                    return Err(Error::TooLarge(format!(
                        "EKF/UKF-SLAM: the map reached {limit} landmarks; a step costs O(K²) \
                         (≈ 1 s past 5,000) and the joint covariance (3 + 2K)² numbers: use \
                         fastslam1, fastslam2 or ramf for maps this large"
                    )));
                }
                let id = self.next_id;
                self.next_id += 1;
                self.state.augment(id, &f, &p_ff, &p_fx);
                self.max_landmark_trace = self.max_landmark_trace.max(p_ff.trace());
                self.frontend
                    .started(&mut self.landmark_of_truth, &scan[m], id);
                associations[m] = Some(id);
            }
        }
        self.reindex();
        Ok(UpdateReport { associations })
    }
}

impl<L: Linearization> Estimator for JointSlam<L> {
    fn name(&self) -> &'static str {
        self.linearization.name()
    }

    fn predict(&mut self, control: &Control) -> Result<()> {
        self.linearization
            .predict(&mut self.state, &self.setup, control)
            .map_err(|e| self.linearization.explain(&self.state, e))
    }

    fn update(&mut self, scan: &[Observation]) -> Result<UpdateReport> {
        self.update_scan(scan)
            .map_err(|e| self.linearization.explain(&self.state, e))
    }

    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        (self.state.pose(), self.state.pose_cov())
    }

    fn diagnostics(&self) -> Vec<(&'static str, f64)> {
        let mut d = self.linearization.diagnostics();
        d.extend(self.frontend.diagnostics());
        d
    }

    fn estimate(&self) -> Estimate {
        let known = self.options.association.known_correspondences;
        Estimate {
            pose: self.state.pose(),
            pose_cov: self.state.pose_cov(),
            landmarks: self
                .state
                .slots
                .iter()
                .enumerate()
                .filter(|(_, s)| s.track.confirmed(&self.options.tracks, known))
                .map(|(k, s)| LandmarkEstimate {
                    id: s.id,
                    mean: self.state.landmark_mean(k),
                    cov: self.state.landmark_cov(k),
                })
                .collect(),
        }
    }
}
