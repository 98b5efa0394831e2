//! RAMF's absolute map (Chung & Huang §IV.B; RAMF.md §3): ONE map of independent
//! landmarks N(f_j, P_j), each updated by a UKF that takes the pose belief N(x̂, P) into
//! account.
//!
//! Update with z of landmark j: sigma points over a = (f_j, x) ~ N((f̂_j, x̂),
//! blockdiag(P_j, P)) through h(x, f): ẑ, S = P_zz + R, P_fz; K = P_fz S⁻¹,
//! f_j ← f_j + K ν, P_j ← P_j - K S Kᵀ. New landmark: sigma points over (x, v) ~
//! N((x̂, 0), blockdiag(P, R)) through f = g(x, z + v).
//!
//! Without the pose-map cross-covariance every sighting counts the same pose error again,
//! so P_j collapses while the error grows (RAMF.md §9). [`MapUpdate::Floor`] keeps P_j
//! above G_x P G_xᵀ of its best sighting: a landmark placed from a pose cannot be known
//! better than that pose. [`MapUpdate::Intersection`] bounds the correlation instead
//! (split covariance intersection, Julier & Uhlmann 2007). [`MapUpdate::Correlated`] keeps
//! it, locally: the landmarks sighted in the last `window_steps` steps share one joint Gaussian with
//! the pose — EKF-SLAM's covariance over the pose and those landmarks (`Window`) — and
//! the others stay independent of the pose, as in the paper. The window keeps its own pose
//! belief N(x̂_w, P_w) — the UGPF's posterior at the last scan, propagated by the linearized
//! motion — so that with its cross-covariance C = P_x,F and its covariance P_FF it is one
//! semidefinite joint Gaussian; the window given the pose is F | x ~ N(F̂ + B (x − x̂_w), Q),
//! B = Cᵀ P_w⁻¹ (a pseudo-inverse), Q = P_FF − B C, the Schur complement (no repair; the
//! particles' own moments would not agree with C):
//! - motion x' = f(x, u) + w: x̂_w ← f(x̂_w, u), P_w ← F_x P_w F_xᵀ + W, C ← F_x C
//!   ([`AbsoluteMap::predict`]);
//! - a scan: the UGPF weighs its readings with F | x ([`AbsoluteMap::conditional`]); then,
//!   at each sigma point x_s of the pose posterior N(x̂⁺, P⁺), the Kalman update of F | x_s
//!   by the readings gives m(x_s), and the moments of m give F̂, P_FF and C (the landmarks
//!   not sighted move with the pose), and N(x̂⁺, P⁺) becomes the window's pose
//!   ([`AbsoluteMap::update_window`]);
//! - a new landmark joins with C_j = Cov(x, g(x, z + v)) from the transform of its mean and
//!   P_jF = C_jᵀ P⁻¹ C; a landmark unseen for `window_steps` steps leaves (its correlations
//!   dropped), one seen again rejoins independent of the pose.

use super::ugpf::{stacked_jacobian, JointSightings};
use super::Paired;
use crate::error::{Error, Result};
use crate::gaussian::{intersection_weight, raise_to};
use crate::geometry::Pose2;
use crate::linalg::symmetrize;
use crate::map::Track;
use crate::models::{Control, MotionModel, RangeBearing};
use crate::spatial::Grid;
use crate::unscented::{
    stack, unscented_transform, Angles, SigmaPoints, UnscentedParameters, EUCLIDEAN,
};
use nalgebra::{
    DMatrix, DVector, Matrix2, Matrix2xX, Matrix3, Matrix3x2, Matrix3xX, MatrixXx3, Vector2,
    Vector5, U5,
};
use std::collections::BTreeMap;

/// How a landmark is updated from a pose belief.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapUpdate {
    /// The literal design: P_j shrinks at every sighting, as if the pose errors were
    /// independent from one sighting to the next.
    Independent,
    /// As `Independent`, then P_j raised to at least G_x P G_xᵀ of its best sighting.
    Floor,
    /// Split covariance intersection: the update with blockdiag(P_j/ω, P/(1 − ω)), which
    /// bounds the unknown pose-landmark correlation ([`intersection_weight`]).
    Intersection,
    /// The pose and the recently sighted landmarks as one joint Gaussian (the module doc).
    Correlated,
}

/// One landmark of the absolute map.
#[derive(Debug, Clone, PartialEq)]
pub struct AbsoluteLandmark {
    pub mean: Vector2<f64>,
    pub cov: Matrix2<f64>,
    pub track: Track,
    /// G_x P G_xᵀ at the sighting with the smallest trace so far.
    pub floor: Matrix2<f64>,
    /// The pose covariance P at that sighting: re-observing the landmark cannot make the
    /// pose more certain than it was then.
    pub pose_floor: Matrix3<f64>,
    /// The step of the last sighting.
    pub last_seen: u64,
    /// C = P_x,f, its cross-covariance with the current pose (in the window of
    /// `MapUpdate::Correlated`; zero outside it).
    pub pose_cross: Matrix3x2<f64>,
}

/// The absolute map with its spatial index.
#[derive(Debug, Clone)]
pub struct AbsoluteMap {
    pub landmarks: BTreeMap<usize, AbsoluteLandmark>,
    rule: MapUpdate,
    /// `Correlated`: the joint block of the pose and the recently sighted landmarks.
    window: Window,
    grid: Grid,
    next_id: usize,
    /// Bound on every landmark's covariance trace (the largest at initialization: the
    /// Kalman updates only shrink, the floor never exceeds the initial pose share).
    pub max_trace: f64,
    /// Covariance blocks repaired (negative eigenvalues clipped) to build sigma points.
    pub covariance_repairs: usize,
}

impl AbsoluteMap {
    /// An empty map whose landmarks are updated by `rule`; under `Correlated`, the
    /// landmarks sighted in the last `window_steps` steps (every landmark: None) are
    /// correlated with the pose.
    pub fn new(cell_size: f64, rule: MapUpdate, window_steps: Option<u64>, x0: Pose2) -> Self {
        Self {
            landmarks: BTreeMap::new(),
            rule,
            window: Window::new(window_steps, x0),
            grid: Grid::new(cell_size),
            next_id: 0,
            max_trace: 0.0,
            covariance_repairs: 0,
        }
    }

    /// Ids of the landmarks in cells near p.
    pub fn near(&self, p: &Vector2<f64>, radius: f64) -> Vec<usize> {
        self.grid.near(p, radius)
    }

    /// Starts a landmark at g(x, z) from the pose belief; returns its id. Under
    /// `Correlated` it joins the window.
    #[allow(clippy::too_many_arguments)]
    pub fn initialize(
        &mut self,
        params: &UnscentedParameters,
        sensor: &RangeBearing,
        x: &Pose2,
        p_x: &Matrix3<f64>,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
        step: u64,
    ) -> Result<usize> {
        let (a, p_a) = stack::<U5>(&[
            (x.to_vector().as_slice(), p_x.as_slice()),
            (&[0.0, 0.0], r.as_slice()),
        ]);
        let sigma = SigmaPoints::new_semidefinite(params, &a, &p_a)?;
        self.covariance_repairs += sigma.repaired as usize;
        let g = |a: &Vector5<f64>| {
            sensor.inverse(
                &Pose2::new(a[0], a[1], a[2]),
                &(z + Vector2::new(a[3], a[4])),
            )
        };
        let t = unscented_transform(&sigma, g, &Angles(&[2]), &EUCLIDEAN);
        let (mean, cov) = (t.mean, t.cov);
        let pose_cross = match self.rule {
            MapUpdate::Correlated => t.cross_cov.fixed_view::<3, 2>(0, 0).into_owned(),
            _ => Matrix3x2::zeros(),
        };
        let id = self.next_id;
        self.next_id += 1;
        self.max_trace = self.max_trace.max(cov.trace());
        self.grid.insert(id, &mean);
        self.landmarks.insert(
            id,
            AbsoluteLandmark {
                mean,
                cov: 0.5 * (cov + cov.transpose()),
                track: Track::first_sighting(),
                floor: pose_share(sensor, x, p_x, z),
                pose_floor: *p_x,
                last_seen: step,
                pose_cross,
            },
        );
        if self.rule == MapUpdate::Correlated {
            // The window's pose is the belief landmarks are placed from (`update_window` set
            // it this scan); an empty window takes it up.
            if self.window.ids.is_empty() {
                (self.window.pose, self.window.pose_cov) = (*x, *p_x);
            }
            self.window.join_correlated(id, &pose_cross, &cov, p_x);
        }
        Ok(id)
    }

    /// The UKF update of landmark `id` with z from the pose belief N(x, P) (every rule but
    /// `Correlated`, whose landmarks update through [`AbsoluteMap::update_window`]).
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        params: &UnscentedParameters,
        sensor: &RangeBearing,
        x: &Pose2,
        p_x: &Matrix3<f64>,
        id: usize,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
        step: u64,
    ) -> Result<()> {
        let lm = self
            .landmarks
            .get_mut(&id)
            .ok_or_else(|| Error::Internal(format!("absolute map: no landmark {id}")))?;
        let rule = self.rule;
        if rule == MapUpdate::Correlated {
            return Err(Error::Internal(
                "absolute map: under the correlated rule landmarks update through the window"
                    .into(),
            ));
        }
        // The intersection's update with blockdiag(P_j/ω, P/(1 − ω)) and R, done as the
        // same update with every covariance times c = min(ω, 1 − ω) and the posterior
        // covariance over c (the same mean and, linearized, the same posterior): no sigma
        // point spreads wider than the beliefs' own.
        let c = match rule {
            MapUpdate::Intersection => {
                let (h_x, h_f) = sensor.jacobians(x, &lm.mean);
                let q = h_x * p_x * h_x.transpose();
                Some(intersection_weight(&lm.cov, &h_f, &q, r)?)
            }
            _ => None,
        }
        .map(|omega| (omega, omega.min(1.0 - omega)));
        let (p_f, p_xx, r) = match c {
            Some((omega, c)) => (lm.cov * (c / omega), p_x * (c / (1.0 - omega)), r * c),
            None => (lm.cov, *p_x, *r),
        };
        let (a, p_a) = stack::<U5>(&[
            (lm.mean.as_slice(), p_f.as_slice()),
            (x.to_vector().as_slice(), p_xx.as_slice()),
        ]);
        let sigma = SigmaPoints::new_semidefinite(params, &a, &p_a)?;
        self.covariance_repairs += sigma.repaired as usize;
        let h = |a: &Vector5<f64>| {
            sensor.expected(&Pose2::new(a[2], a[3], a[4]), &Vector2::new(a[0], a[1]))
        };
        let t = unscented_transform(&sigma, h, &Angles(&[4]), &Angles(&[1]));
        let s = t.cov + r;
        let p_fz = t.cross_cov.fixed_view::<2, 2>(0, 0).into_owned();
        let s_inv = s.try_inverse().ok_or(Error::NotPositiveDefinite {
            what: "AMF innovation covariance",
        })?;
        let k = p_fz * s_inv;
        let nu = RangeBearing::residual(z, &t.mean);
        lm.mean += k * nu;
        let posterior = (p_f - k * s * k.transpose()) / c.map_or(1.0, |(_, c)| c);
        lm.cov = 0.5 * (posterior + posterior.transpose());
        let share = pose_share(sensor, x, p_x, z);
        if share.trace() < lm.floor.trace() {
            lm.floor = share;
            lm.pose_floor = *p_x;
        }
        if rule == MapUpdate::Floor {
            lm.cov = raise_to(&lm.cov, &lm.floor);
        }
        lm.last_seen = step;
        self.grid.insert(id, &lm.mean);
        Ok(())
    }

    /// Sets a landmark's estimate (the `replace` feedback of fusion).
    pub fn set(&mut self, id: usize, mean: Vector2<f64>, cov: Matrix2<f64>) {
        if let Some(lm) = self.landmarks.get_mut(&id) {
            lm.mean = mean;
            lm.cov = cov;
            self.grid.insert(id, &mean);
        }
    }

    /// Removes a landmark.
    pub fn remove(&mut self, id: usize) {
        self.landmarks.remove(&id);
        self.grid.remove(id);
        self.window.leave(id);
    }
}

/// G_x P G_xᵀ: the pose's share of a landmark placed from z.
fn pose_share(
    sensor: &RangeBearing,
    x: &Pose2,
    p_x: &Matrix3<f64>,
    z: &Vector2<f64>,
) -> Matrix2<f64> {
    let (g_x, _) = sensor.inverse_jacobians(x, z);
    let f = g_x * p_x * g_x.transpose();
    0.5 * (f + f.transpose())
}

/// `Correlated`: the joint Gaussian block of the pose and the landmarks sighted in the last
/// `steps` steps (None: every landmark); each landmark's own blocks are kept in sync in
/// [`AbsoluteLandmark`].
#[derive(Debug, Clone)]
struct Window {
    steps: Option<u64>,
    /// The window's own pose belief N(x̂_w, P_w): the UGPF's posterior at the last scan,
    /// propagated since by the linearized motion. The joint [P_w C; Cᵀ P_FF] is then
    /// semidefinite by construction, as the UGPF's particle moments are not with C.
    pose: Pose2,
    pose_cov: Matrix3<f64>,
    ids: Vec<usize>,
    /// C = P_x,F (3 × 2m).
    cross: Matrix3xX<f64>,
    /// P_FF (2m × 2m).
    cov: DMatrix<f64>,
}

impl Window {
    fn new(steps: Option<u64>, pose: Pose2) -> Self {
        Self {
            steps,
            pose,
            pose_cov: Matrix3::zeros(),
            ids: Vec::new(),
            cross: Matrix3xX::zeros(0),
            cov: DMatrix::zeros(0, 0),
        }
    }

    fn position(&self, id: usize) -> Option<usize> {
        self.ids.iter().position(|&i| i == id)
    }

    /// Appends landmark `id` with P_x,j, P_jj and P_jF (2 × 2m).
    fn join(
        &mut self,
        id: usize,
        cross: &Matrix3x2<f64>,
        cov: &Matrix2<f64>,
        with: &Matrix2xX<f64>,
    ) {
        let n = 2 * self.ids.len();
        let mut grown = DMatrix::zeros(n + 2, n + 2);
        grown.view_mut((0, 0), (n, n)).copy_from(&self.cov);
        grown.view_mut((n, 0), (2, n)).copy_from(with);
        grown.view_mut((0, n), (n, 2)).copy_from(&with.transpose());
        grown.view_mut((n, n), (2, 2)).copy_from(cov);
        self.cov = grown;
        self.cross = self.cross.clone().insert_columns(n, 2, 0.0);
        self.cross.view_mut((0, n), (3, 2)).copy_from(cross);
        self.ids.push(id);
    }

    /// A landmark placed from the pose N(x̂, P): P_jF = C_jᵀ P⁺ C (it depends on the window
    /// only through the pose).
    fn join_correlated(
        &mut self,
        id: usize,
        cross: &Matrix3x2<f64>,
        cov: &Matrix2<f64>,
        p_x: &Matrix3<f64>,
    ) {
        let with = regression(cross, p_x) * &self.cross;
        self.join(id, cross, cov, &with);
    }

    fn leave(&mut self, id: usize) {
        if let Some(k) = self.position(id) {
            self.ids.remove(k);
            self.cov = self
                .cov
                .clone()
                .remove_rows(2 * k, 2)
                .remove_columns(2 * k, 2);
            self.cross = self.cross.clone().remove_columns(2 * k, 2);
        }
    }
}

/// P⁺, the pseudo-inverse of the pose covariance: directions whose variance is below 1e-6 of
/// the largest (a known start, noise-free control components: only the eigenvalue floor
/// there) count as known, and the regressions B = Cᵀ P⁺ ignore them — else a posterior
/// mean off the prior's along such a direction would move the landmarks by C / floor.
fn pose_pseudo_inverse(p_x: &Matrix3<f64>) -> Matrix3<f64> {
    let eig = nalgebra::SymmetricEigen::new(0.5 * (p_x + p_x.transpose()));
    let cutoff = 1e-6 * eig.eigenvalues.max();
    let inverse = eig
        .eigenvalues
        .map(|l| if l > cutoff { 1.0 / l } else { 0.0 });
    eig.eigenvectors * Matrix3::from_diagonal(&inverse) * eig.eigenvectors.transpose()
}

/// B = Cᵀ P⁺ ([`pose_pseudo_inverse`]).
fn regression(cross: &Matrix3x2<f64>, p_x: &Matrix3<f64>) -> nalgebra::Matrix2x3<f64> {
    cross.transpose() * pose_pseudo_inverse(p_x)
}

/// The window given the pose belief N(x̂, P): F | x ~ N(mean + B (x − x̂), Q).
#[derive(Debug, Clone)]
pub struct WindowConditional {
    anchor: Pose2,
    ids: Vec<usize>,
    mean: DVector<f64>,
    regression: MatrixXx3<f64>,
    cov: DMatrix<f64>,
}

impl WindowConditional {
    /// The window's landmark `id` as position k of the stack.
    fn position(&self, id: usize) -> Result<usize> {
        self.ids
            .iter()
            .position(|&i| i == id)
            .ok_or_else(|| Error::Internal(format!("correlated window: no landmark {id}")))
    }

    /// The first row in the stack of each reading's landmark.
    fn rows(&self, sighted: &[Paired]) -> Result<Vec<usize>> {
        sighted
            .iter()
            .map(|p| self.position(p.landmark).map(|k| 2 * k))
            .collect()
    }

    /// The UGPF's view of the readings `sighted`, in order.
    pub fn sightings(&self, sighted: &[Paired]) -> Result<JointSightings> {
        let rows = self.rows(sighted)?;
        let pick = |o: usize| rows[o / 2] + o % 2;
        let k = 2 * rows.len();
        Ok(JointSightings {
            z: sighted.iter().map(|p| p.z).collect(),
            noise: sighted.iter().map(|p| p.noise).collect(),
            anchor: self.anchor,
            mean: DVector::from_fn(k, |o, _| self.mean[pick(o)]),
            regression: DMatrix::from_fn(k, 3, |o, c| self.regression[(pick(o), c)]),
            cov: DMatrix::from_fn(k, k, |a, b| self.cov[(pick(a), pick(b))]),
        })
    }

    /// E[F | x].
    fn at(&self, x: &Pose2) -> DVector<f64> {
        &self.mean + &self.regression * x.residual(&self.anchor)
    }
}

impl AbsoluteMap {
    /// Copies the window's blocks into its landmarks.
    fn sync_window(&mut self, means: Option<&DVector<f64>>) {
        let w = &self.window;
        for (k, id) in w.ids.iter().enumerate() {
            let lm = self.landmarks.get_mut(id).expect("window landmark exists");
            lm.pose_cross = w.cross.fixed_view::<3, 2>(0, 2 * k).into_owned();
            let c = w.cov.fixed_view::<2, 2>(2 * k, 2 * k).into_owned();
            lm.cov = 0.5 * (c + c.transpose());
            if let Some(m) = means {
                lm.mean = m.fixed_rows::<2>(2 * k).into_owned();
                self.grid.insert(*id, &lm.mean);
            }
        }
    }

    /// P_ab of two landmarks: their block of the window's covariance, zero unless both
    /// are in it (`Correlated`; the other rules keep the landmarks independent).
    pub fn between(&self, a: usize, b: usize) -> Matrix2<f64> {
        let w = &self.window;
        match (w.position(a), w.position(b)) {
            (Some(i), Some(j)) => w.cov.fixed_view::<2, 2>(2 * i, 2 * j).into_owned(),
            _ => Matrix2::zeros(),
        }
    }

    /// `Correlated`: the motion x' = f(x, u) + w, linearized at the window's pose, takes
    /// x̂_w to f(x̂_w, u), P_w to F_x P_w F_xᵀ + W and C to F_x C.
    pub fn predict(&mut self, motion: &MotionModel, control: &Control) {
        let w = &mut self.window;
        let (f_x, j_u) = motion.jacobians(&w.pose, control);
        w.pose = motion.apply(&w.pose, control);
        let p = f_x * w.pose_cov * f_x.transpose() + motion.process_noise(&j_u);
        w.pose_cov = 0.5 * (p + p.transpose());
        w.cross = f_x * &w.cross;
        self.sync_window(None);
    }

    /// `Correlated`, before a scan: the landmarks unseen for the window's steps leave it
    /// (independent of the pose from then on); `sighted` ones outside it rejoin as such.
    pub fn refresh_window(&mut self, step: u64, sighted: &[usize]) {
        let stale: Vec<usize> = match self.window.steps {
            Some(steps) => (self.window.ids.iter())
                .filter(|id| !sighted.contains(id) && self.landmarks[id].last_seen + steps < step)
                .copied()
                .collect(),
            None => Vec::new(),
        };
        for id in stale {
            self.window.leave(id);
            if let Some(lm) = self.landmarks.get_mut(&id) {
                lm.pose_cross = Matrix3x2::zeros();
            }
        }
        for id in sighted {
            if self.window.position(*id).is_none() {
                let n = 2 * self.window.ids.len();
                let cov = self.landmarks[id].cov;
                self.window
                    .join(*id, &Matrix3x2::zeros(), &cov, &Matrix2xX::zeros(n));
            }
        }
    }

    /// `Correlated`: the window given the pose, regressed on the window's own pose belief
    /// (the Schur complement Q = P_FF − Cᵀ P_w⁺ C of a semidefinite joint: no repair).
    pub fn conditional(&self) -> Result<WindowConditional> {
        let w = &self.window;
        let b = w.cross.transpose() * pose_pseudo_inverse(&w.pose_cov);
        let mut q = w.cov.clone();
        q.gemm(-1.0, &b, &w.cross, 1.0);
        symmetrize(&mut q);
        let mean = DVector::from_iterator(
            2 * w.ids.len(),
            w.ids.iter().flat_map(|id| {
                let m = self.landmarks[id].mean;
                [m.x, m.y]
            }),
        );
        Ok(WindowConditional {
            anchor: w.pose,
            ids: w.ids.clone(),
            mean,
            regression: b,
            cov: q,
        })
    }

    /// `Correlated`: the window after the scan's readings `sighted`, `given`
    /// its conditional on the prior pose and the pose posterior N(x, P) (already updated
    /// with them): the Kalman gain K of F | x by the readings, linearized at x̂; at each
    /// sigma point x_s of N(x, P), m(x_s) = E[F | x_s] + K (z − h(x_s, E[F | x_s])); F̂, C
    /// and P_FF are m's mean, cross-covariance and covariance plus (I − K H) Q.
    #[allow(clippy::too_many_arguments)]
    pub fn update_window(
        &mut self,
        params: &UnscentedParameters,
        sensor: &RangeBearing,
        given: &WindowConditional,
        x: &Pose2,
        p_x: &Matrix3<f64>,
        sighted: &[Paired],
        step: u64,
    ) -> Result<()> {
        let k = 2 * sighted.len();
        let rows = given.rows(sighted)?;
        let r: Vec<Matrix2<f64>> = sighted.iter().map(|p| p.noise).collect();
        let (h, noise) = stacked_jacobian(sensor, x, &given.at(x), &rows, &r);
        let hq = &h * &given.cov;
        let s = &hq * h.transpose() + &noise;
        let chol = s.clone().cholesky().ok_or(Error::NotPositiveDefinite {
            what: "AMF: the correlated window's innovation covariance",
        })?;
        let gain = chol.solve(&hq).transpose();
        let innovation = |pose: &Pose2, f: &DVector<f64>| {
            DVector::from_iterator(
                k,
                sighted.iter().zip(&rows).flat_map(|(p, &row)| {
                    let e = sensor.expected(pose, &f.fixed_rows::<2>(row).into_owned());
                    let nu = RangeBearing::residual(&p.z, &e);
                    [nu.x, nu.y]
                }),
            )
        };
        let sigma = SigmaPoints::new_semidefinite(params, &x.to_vector(), p_x)?;
        self.covariance_repairs += sigma.repaired as usize;
        let t = unscented_transform(
            &sigma,
            |v| {
                let pose = Pose2::new(v[0], v[1], v[2]);
                let f = given.at(&pose);
                &f + &gain * innovation(&pose, &f)
            },
            &Angles(&[2]),
            &EUCLIDEAN,
        );
        // The Joseph form (I − K H) Q (I − K H)ᵀ + K R Kᵀ, expanded for the k readings:
        // Q − K G − Gᵀ Kᵀ + K S Kᵀ with G = H Q, O(n² k) instead of O(n³).
        let kg = &gain * &hq;
        let mut cov = t.cov;
        cov += &given.cov;
        cov -= &kg;
        cov -= kg.transpose();
        cov.gemm(1.0, &gain, &(&s * gain.transpose()), 1.0);
        symmetrize(&mut cov);
        self.window.cov = cov;
        self.window.cross = t.cross_cov;
        self.window.pose = *x;
        self.window.pose_cov = *p_x;
        self.sync_window(Some(&t.mean));
        for p in sighted {
            let share = pose_share(sensor, x, p_x, &p.z);
            let lm = (self.landmarks.get_mut(&p.landmark)).expect("sighted landmark exists");
            if share.trace() < lm.floor.trace() {
                lm.floor = share;
                lm.pose_floor = *p_x;
            }
            lm.last_seen = step;
        }
        Ok(())
    }
}
