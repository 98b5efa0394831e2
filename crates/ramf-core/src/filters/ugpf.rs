//! The Unscented Gaussian Particle Filter of RAMF's pose (Chung & Huang Table I, eqs. 2-7;
//! Kotecha & Djurić 2003; RAMF.md §2).
//!
//! The pose belief is a Gaussian N(x̂, P) carried by N weighted particles.
//! 1. Prediction: x⁽ⁱ⁾ ~ p(x_k | x⁽ⁱ⁾_{k-1}, u_k) from the retained weighted particles
//!    (or, Kotecha's original, from a fresh draw of N(x̂, P)); x̂⁻ = Σ w x,
//!    P⁻ = Σ w (x - x̂⁻)(x - x̂⁻)ᵀ — or (`Prediction::Unscented`) x̂⁻, P⁻ by the unscented
//!    transform of N(x̂, P) and the control noise. A set whose effective size fell below a threshold is
//!    redrawn from N(x̂, P) first: a collapsed set would give P⁻ ≈ 0.
//! 2. Importance density: a UKF update of N(x̂⁻, P⁻) with the scan, each observation's
//!    noise widened by the landmark's uncertainty, R + H_f P_f H_fᵀ: N(μ_π, Σ_π).
//! 3. x⁽ⁱ⁾ ~ N(μ_π, Σ_π), w⁽ⁱ⁾ ∝ p(z | x⁽ⁱ⁾) N(x⁽ⁱ⁾; x̂⁻, P⁻) / N(x⁽ⁱ⁾; μ_π, Σ_π) with
//!    p(z | x) = Π N(z_m; h(x, f_m), H_f P_m H_fᵀ + R), in the log domain.
//! 4. x̂⁺ = Σ w x, P⁺ = Σ w (x - x̂⁺)(x - x̂⁺)ᵀ. No observation: posterior = prior.
//!
//! [`PoseUpdate::Intersection`] replaces the independence of step 2-3's landmarks from the
//! pose by split covariance intersection (Julier & Uhlmann 2007), sighting by sighting.
//!
//! P₀ = 0 (the start is known) and 2-dof step noise make covariances singular; every
//! covariance gets an eigenvalue floor, and the times it acts are counted.

use super::particles::{normalize, weighted_moments};
use crate::error::Result;
use crate::gaussian::{intersection_weight, raise_to, Gaussian};
use crate::geometry::Pose2;
use crate::linalg::symmetrize;
use crate::models::{Control, MotionModel, RangeBearing};
use crate::random::particle_generator;
use crate::unscented::{
    stack, unscented_transform, Angles, SigmaPoints, Space, UnscentedParameters,
};
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3, Vector6, U6};
use rand::Rng;
use rand_distr::StandardNormal;

/// Where the prediction's particles come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prediction {
    /// Propagate the retained weighted particles (RAMF.md §2 default).
    Retained,
    /// Redraw them from N(x̂, P) first, every step (Kotecha & Djurić's GPF).
    Redraw,
    /// No particles: the predicted moments by the unscented transform of N(x̂, P) and the
    /// control noise (deterministic sampling in place of the particles' Monte-Carlo moments,
    /// whose noise breaks the consistency of a map correlated with the pose).
    Unscented,
}

/// How a sighting's landmark enters the pose update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseUpdate {
    /// As independent of the pose (the paper): N(z; h(x, f), R + H_f P_f H_fᵀ).
    Bayes,
    /// Split covariance intersection per sighting, in order: the pose belief P/ω and the
    /// landmark's share H_f P_f H_fᵀ/(1 − ω), which bounds their unknown correlation
    /// ([`intersection_weight`]); the weights target the same intersected density.
    Intersection,
}

/// The UGPF's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UgpfOptions {
    pub particles: usize,
    pub prediction: Prediction,
    /// Redraw from N(x̂, P) when N_eff < this fraction of N; None never does.
    pub redraw_below: Option<f64>,
    /// Smallest eigenvalue any pose covariance may have [m², rad²].
    pub covariance_floor: f64,
    /// Scaling of the importance density's UKF (3 states).
    pub unscented: UnscentedParameters,
    pub pose_update: PoseUpdate,
}

/// An observation as the UGPF uses it: z and the landmark N(f, P_f) it was associated with.
#[derive(Debug, Clone, Copy)]
pub struct Sighting {
    pub z: Vector2<f64>,
    pub landmark: Vector2<f64>,
    pub landmark_cov: Matrix2<f64>,
    /// R, the noise the reading enters with.
    pub noise: Matrix2<f64>,
}

/// A scan's readings whose landmarks are correlated with the pose and with each other
/// (`MapUpdate::Correlated`): stacked in the readings' order, F | x ~ N(mean + B (x − x̂⁻),
/// Q) for the update's prior mean x̂⁻ = `anchor`.
#[derive(Debug, Clone)]
pub struct JointSightings {
    pub z: Vec<Vector2<f64>>,
    /// Each reading's R.
    pub noise: Vec<Matrix2<f64>>,
    pub anchor: Pose2,
    pub mean: DVector<f64>,
    pub regression: DMatrix<f64>,
    pub cov: DMatrix<f64>,
}

impl JointSightings {
    /// E[F | x].
    fn at(&self, x: &Pose2) -> DVector<f64> {
        &self.mean + &self.regression * x.residual(&self.anchor)
    }

    /// h(x, E[F | x]) for every reading, stacked.
    fn expected(&self, sensor: &RangeBearing, x: &Pose2) -> DVector<f64> {
        let f = self.at(x);
        DVector::from_iterator(
            f.len(),
            (0..self.z.len()).flat_map(|o| {
                let e = sensor.expected(x, &f.fixed_rows::<2>(2 * o).into_owned());
                [e.x, e.y]
            }),
        )
    }

    /// H_F Q H_Fᵀ + R: the readings' covariance given the pose x (H_F at E[F | x]).
    fn covariance(&self, sensor: &RangeBearing, x: &Pose2) -> DMatrix<f64> {
        let rows: Vec<usize> = (0..self.z.len()).map(|o| 2 * o).collect();
        let (h, noise) = stacked_jacobian(sensor, x, &self.at(x), &rows, &self.noise);
        let mut c = &h * &self.cov * h.transpose() + noise;
        symmetrize(&mut c);
        c
    }
}

/// The stacked landmark Jacobian H_F of readings whose landmarks start at `rows` of the
/// stacked landmark coordinates `f` (taken from the pose x), and blockdiag(R₁, …) of their
/// noise `r` (one per reading).
pub fn stacked_jacobian(
    sensor: &RangeBearing,
    x: &Pose2,
    f: &DVector<f64>,
    rows: &[usize],
    r: &[Matrix2<f64>],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let k = 2 * rows.len();
    let mut h = DMatrix::zeros(k, f.len());
    let mut noise = DMatrix::zeros(k, k);
    for (o, (&row, r)) in rows.iter().zip(r).enumerate() {
        let (_, h_f) = sensor.jacobians(x, &f.fixed_rows::<2>(row).into_owned());
        h.view_mut((2 * o, row), (2, 2)).copy_from(&h_f);
        noise.view_mut((2 * o, 2 * o), (2, 2)).copy_from(r);
    }
    (h, noise)
}

/// The UGPF's state.
#[derive(Debug, Clone)]
pub struct Ugpf {
    options: UgpfOptions,
    seed: u64,
    step: u64,
    particles: Vec<Pose2>,
    log_weights: Vec<f64>,
    /// `normalize(log_weights)`, kept from the update's moments for the next prediction
    /// (None once the log-weights change).
    normalized: Option<(Vec<f64>, f64)>,
    mean: Pose2,
    cov: Matrix3<f64>,
    /// Times the eigenvalue floor raised a covariance.
    pub floor_events: usize,
    /// Times the particles were redrawn because their effective size was low.
    pub redraws: usize,
    /// Times every weight underflowed and the weights were reset to uniform.
    pub weight_resets: usize,
}

/// Raises every eigenvalue of a symmetric P to at least `floor`; true if it had to.
pub fn floor_eigenvalues(p: &Matrix3<f64>, floor: f64) -> (Matrix3<f64>, bool) {
    let sym = 0.5 * (p + p.transpose());
    let raised = raise_to(&sym, &(Matrix3::identity() * floor));
    let changed = raised != sym;
    (raised, changed)
}

impl Ugpf {
    /// All particles at the known start x₀, P₀ = 0 (floored).
    pub fn new(options: UgpfOptions, seed: u64, x0: Pose2) -> Self {
        let n = options.particles;
        Self {
            seed,
            step: 0,
            particles: vec![x0; n],
            log_weights: vec![0.0; n],
            normalized: None,
            mean: x0,
            cov: Matrix3::identity() * options.covariance_floor,
            options,
            floor_events: 0,
            redraws: 0,
            weight_resets: 0,
        }
    }

    /// The pose belief N(x̂, P).
    pub fn belief(&self) -> (Pose2, Matrix3<f64>) {
        (self.mean, self.cov)
    }

    /// Replaces the belief (and redraws the particles from it): the `replace` feedback.
    pub fn set_belief(&mut self, mean: Pose2, cov: Matrix3<f64>) -> Result<()> {
        self.mean = mean;
        self.cov = self.floored(cov);
        self.redraw_from_belief(7)
    }

    fn floored(&mut self, p: Matrix3<f64>) -> Matrix3<f64> {
        let (p, raised) = floor_eigenvalues(&p, self.options.covariance_floor);
        self.floor_events += raised as usize;
        p
    }

    fn draw(&self, mean: &Pose2, cov: &Matrix3<f64>, phase: u64) -> Result<Vec<Pose2>> {
        let g = Gaussian::new(Vector3::zeros(), *cov)?;
        // One generator per (step, phase): the particles are drawn in order, on one thread.
        let mut rng = particle_generator(self.seed, self.step, phase, 0);
        Ok((0..self.particles.len())
            .map(|_| {
                let d = g.sample(&mut rng);
                mean.plus(&d)
            })
            .collect())
    }

    fn redraw_from_belief(&mut self, phase: u64) -> Result<()> {
        self.particles = self.draw(&self.mean, &self.cov, phase)?;
        self.set_log_weights(vec![0.0; self.particles.len()]);
        Ok(())
    }

    fn set_log_weights(&mut self, log_weights: Vec<f64>) {
        self.log_weights = log_weights;
        self.normalized = None;
    }

    /// The normalized weights and N_eff of the current log-weights (computed once).
    fn normalized(&mut self) -> &(Vec<f64>, f64) {
        self.normalized
            .get_or_insert_with(|| normalize(&self.log_weights))
    }

    /// Step 1: prediction with the measured control.
    pub fn predict(&mut self, motion: &MotionModel, control: &Control) -> Result<()> {
        self.step += 1;
        if self.options.prediction == Prediction::Unscented {
            // The update draws its particles afresh: only the moments go forward.
            let (a, p_a) = stack::<U6>(&[
                (self.mean.to_vector().as_slice(), self.cov.as_slice()),
                (&[0.0; 3], motion.control_covariance().as_slice()),
            ]);
            let points = SigmaPoints::new_semidefinite(&self.options.unscented, &a, &p_a)?;
            let f = |v: &Vector6<f64>| {
                let noise = Vector3::new(v[3], v[4], v[5]);
                (motion.apply(&Pose2::new(v[0], v[1], v[2]), &(control + noise))).to_vector()
            };
            let t = unscented_transform(&points, f, &Angles(&[2]), &Angles(&[2]));
            self.mean = Pose2::from_vector(&t.mean);
            self.cov = self.floored(t.cov);
            return Ok(());
        }
        let (mut w, ess) = self.normalized().clone();
        let collapsed = self
            .options
            .redraw_below
            .is_some_and(|f| ess < f * self.particles.len() as f64);
        if self.options.prediction == Prediction::Redraw || collapsed {
            self.redraws += (collapsed && self.options.prediction == Prediction::Retained) as usize;
            self.redraw_from_belief(0)?;
            w = self.normalized().0.clone();
        }
        let sigmas = motion.control_sigmas();
        let mut rng = particle_generator(self.seed, self.step, 1, 0);
        for p in self.particles.iter_mut() {
            let noise = sigmas.map(|s| s * rng.sample::<f64, _>(StandardNormal));
            *p = motion.apply(p, &(control + noise));
        }
        let (mean, cov) = weighted_moments(&self.particles, &w);
        self.mean = mean;
        self.cov = self.floored(cov);
        Ok(())
    }

    /// Steps 2-4: the measurement update with the scan's associated sightings.
    pub fn update(&mut self, sensor: &RangeBearing, sightings: &[Sighting]) -> Result<()> {
        if sightings.is_empty() {
            return Ok(());
        }
        let (prior_mean, prior_cov) = (self.mean, self.cov);
        // Importance density: sequential UKF updates of the pose Gaussian; under the
        // intersection, each with its ω (None: Bayes).
        let (mut mu, mut sigma) = (prior_mean, prior_cov);
        let mut omegas = Vec::with_capacity(sightings.len());
        for s in sightings {
            let (h_x, h_f) = sensor.jacobians(&mu, &s.landmark);
            let q = h_f * s.landmark_cov * h_f.transpose();
            let noise = &s.noise;
            let omega = match self.options.pose_update {
                PoseUpdate::Bayes => None,
                PoseUpdate::Intersection => Some(intersection_weight(&sigma, &h_x, &q, noise)?),
            };
            // The update with P/ω and R + Q/(1 − ω), done with P and ω R + ω Q/(1 − ω) and the
            // posterior over ω: the same mean and (linearized) covariance, and the sigma
            // points keep to the belief's own spread.
            match omega {
                None => (mu, sigma) = self.ukf_update(sensor, &mu, &sigma, s, &(noise + q))?,
                Some(w) => {
                    let r = (noise + q / (1.0 - w)) * w;
                    let (next, c) = self.ukf_update(sensor, &mu, &sigma, s, &r)?;
                    (mu, sigma) = (next, c / w);
                }
            }
            sigma = self.floored(sigma);
            omegas.push(omega);
        }
        // The target the sequential intersections define: the prior to the power Π ω and
        // reading m's likelihood to Π_{m' > m} ω_{m'} (a Gaussian to a power c is one with
        // its covariance over c, up to a constant the normalization removes).
        let mut powers = vec![1.0; sightings.len()];
        let mut prior_power = 1.0;
        for (m, omega) in omegas.iter().enumerate().rev() {
            powers[m] = prior_power;
            prior_power *= omega.unwrap_or(1.0);
        }
        let particles = self.draw(&mu, &sigma, 2)?;
        // Under Bayes every power is 1 and the division exact.
        let prior = Gaussian::new(Vector3::zeros(), prior_cov / prior_power)?;
        let proposal = Gaussian::new(Vector3::zeros(), sigma)?;
        // p(z_m | x) = N(z_m; h(x, f_m), H_f P_m H_fᵀ + R), with H_f taken at μ_π for every
        // particle: the landmark term varies little across them, and this keeps one
        // Cholesky factor per reading instead of one per particle and reading.
        let readings: Vec<(Vector2<f64>, Vector2<f64>, Gaussian<nalgebra::U2>)> = sightings
            .iter()
            .zip(omegas.iter().zip(&powers))
            .map(|(s, (omega, power))| {
                let (_, h_f) = sensor.jacobians(&mu, &s.landmark);
                let q = h_f * s.landmark_cov * h_f.transpose();
                let cov = match omega {
                    None => s.noise + q,
                    Some(w) => (s.noise + q / (1.0 - w)) / *power,
                };
                Ok((
                    s.z,
                    s.landmark,
                    Gaussian::new(Vector2::zeros(), 0.5 * (cov + cov.transpose()))?,
                ))
            })
            .collect::<Result<_>>()?;
        let log_weights = particles
            .iter()
            .map(|x| {
                let mut lw = prior.log_pdf_of_residual(&x.residual(&prior_mean))
                    - proposal.log_pdf_of_residual(&x.residual(&mu));
                for (z, f, likelihood) in &readings {
                    let nu = RangeBearing::residual(z, &sensor.expected(x, f));
                    lw += likelihood.log_pdf_of_residual(&nu);
                }
                lw
            })
            .collect();
        self.set_log_weights(log_weights);
        self.particles = particles;
        self.take_moments();
        Ok(())
    }

    /// Step 4 after the weights: x̂⁺ and P⁺ from the weighted particles.
    fn take_moments(&mut self) {
        if !self.log_weights.iter().any(|l| l.is_finite()) {
            // Every likelihood underflowed: the weights fall back to uniform, counted.
            self.weight_resets += 1;
            self.set_log_weights(vec![0.0; self.particles.len()]);
        }
        let normalized = normalize(&self.log_weights);
        let (mean, cov) = weighted_moments(&self.particles, &normalized.0);
        self.normalized = Some(normalized);
        self.mean = mean;
        self.cov = self.floored(cov);
    }

    /// Steps 2-4 with readings whose landmarks are correlated with the pose and with each
    /// other (`MapUpdate::Correlated`): the importance density is one UKF update with the
    /// stacked readings, their noise H_F Q H_Fᵀ + R, and p(z | x) = N(z; h(x, E[F | x]),
    /// H_F Q H_Fᵀ + R) jointly (H_F at μ_π for every particle, as in [`Ugpf::update`]).
    pub fn update_joint(&mut self, sensor: &RangeBearing, joint: &JointSightings) -> Result<()> {
        if joint.z.is_empty() {
            return Ok(());
        }
        let (prior_mean, prior_cov) = (self.mean, self.cov);
        let bearings: Vec<usize> = (0..joint.z.len()).map(|o| 2 * o + 1).collect();
        let readings = Angles(&bearings);
        let z = DVector::from_iterator(joint.mean.len(), joint.z.iter().flat_map(|z| [z.x, z.y]));
        let points =
            SigmaPoints::new(&self.options.unscented, &prior_mean.to_vector(), &prior_cov)?;
        let h = |v: &Vector3<f64>| joint.expected(sensor, &Pose2::new(v[0], v[1], v[2]));
        let t = unscented_transform(&points, h, &Angles(&[2]), &readings);
        let s = t.cov + joint.covariance(sensor, &prior_mean);
        let chol = s
            .clone()
            .cholesky()
            .ok_or(crate::Error::NotPositiveDefinite {
                what: "UGPF innovation covariance",
            })?;
        let cross = DMatrix::from_column_slice(3, z.len(), t.cross_cov.as_slice());
        let gain = chol.solve(&cross.transpose()).transpose();
        let dx = &gain * readings.residual(&z, &t.mean);
        let mu = prior_mean.plus(&Vector3::new(dx[0], dx[1], dx[2]));
        let c = prior_cov - Matrix3::from_iterator((&gain * &s * gain.transpose()).iter().copied());
        let sigma = self.floored(0.5 * (c + c.transpose()));
        let particles = self.draw(&mu, &sigma, 2)?;
        let prior = Gaussian::new(Vector3::zeros(), prior_cov)?;
        let proposal = Gaussian::new(Vector3::zeros(), sigma)?;
        let likelihood = Gaussian::new(DVector::zeros(z.len()), joint.covariance(sensor, &mu))?;
        let log_weights = particles
            .iter()
            .map(|x| {
                prior.log_pdf_of_residual(&x.residual(&prior_mean))
                    - proposal.log_pdf_of_residual(&x.residual(&mu))
                    + likelihood
                        .log_pdf_of_residual(&readings.residual(&z, &joint.expected(sensor, x)))
            })
            .collect();
        self.set_log_weights(log_weights);
        self.particles = particles;
        self.take_moments();
        Ok(())
    }

    /// One UKF measurement update of N(μ, Σ) with a sighting, noise `r`.
    fn ukf_update(
        &self,
        sensor: &RangeBearing,
        mu: &Pose2,
        sigma: &Matrix3<f64>,
        s: &Sighting,
        r: &Matrix2<f64>,
    ) -> Result<(Pose2, Matrix3<f64>)> {
        let points = SigmaPoints::new(&self.options.unscented, &mu.to_vector(), sigma)?;
        let h = |x: &Vector3<f64>| sensor.expected(&Pose2::new(x[0], x[1], x[2]), &s.landmark);
        let t = unscented_transform(&points, h, &Angles(&[2]), &Angles(&[1]));
        let s_zz = t.cov + r;
        let p_xz = t.cross_cov;
        let s_inv = s_zz
            .try_inverse()
            .ok_or(crate::Error::NotPositiveDefinite {
                what: "UGPF innovation covariance",
            })?;
        let k = p_xz * s_inv;
        let nu = RangeBearing::residual(&s.z, &t.mean);
        let dx = k * nu;
        let next = mu.plus(&dx);
        let c = sigma - k * s_zz * k.transpose();
        Ok((next, 0.5 * (c + c.transpose())))
    }
}
