//! FastSLAM 1.0 and 2.0 (Montemerlo, Thrun, Koller & Wegbreit 2002, 2003; Montemerlo's
//! thesis, CMU 2003, ch. 3-4): particles over the path, each with its own map of
//! independent 2 × 2 landmark EKFs.
//!
//! 1.0 samples x⁽ⁱ⁾ ~ p(x | x⁽ⁱ⁾₋, u) (the control perturbed by its noise) and weighs by
//! w ∝ Π N(ν; 0, S), S = H_f P_f H_fᵀ + R.
//! 2.0 samples from the proposal that includes the scan (thesis eqs. 3.30-3.31, in Kalman
//! form): from μ = f(x⁽ⁱ⁾₋, u), Σ = F_x Σ₋ F_xᵀ + F_u M F_uᵀ, each associated observation
//! gives L = H_x Σ H_xᵀ + H_f P_f H_fᵀ + R, K = Σ H_xᵀ L⁻¹, μ ← μ + K ν, Σ ← Σ - K L Kᵀ,
//! and the weight factor N(ν; 0, L) (eq. 3.38); then x⁽ⁱ⁾ ~ N(μ, Σ).
//! Both then update the landmarks from x⁽ⁱ⁾ (EKF), initialize new ones at
//! f = g(x⁽ⁱ⁾, z), P_f = G_z R G_zᵀ with the likelihood p₀ of an observation at the new
//! landmark gate, and resample (low variance) when N_eff = 1 / Σ w² < threshold · N.
//!
//! With the sensor's Huber threshold each reading's R is inflated from its innovation under
//! that particle's S (or L), in the landmark update, the weight and 2.0's proposal alike
//! ([`crate::models::RangeBearing::robust_noise`]).
//!
//! Maps are persistent trees (`imbl`): resampling copies a particle in O(1) and a
//! landmark update copies O(log K) nodes, yet no two particles share a mutable landmark.

use super::particles::{normalize, normalize_log_weights, weighted_mean};
use super::{Estimate, Estimator, EstimatorOptions, LandmarkEstimate, Setup, UpdateReport};
use crate::association::{Candidate, Decision, Frontend, Proposed};
use crate::error::{Error, Result};
use crate::geometry::Pose2;
use crate::jcbb::Correlations;
use crate::map::Track;
use crate::models::{Control, Observation, RangeBearing};
use crate::random::{generator, particle_generator, Stream};
use crate::spatial::Grid;
use crate::unscented::psd_sqrt;
use imbl::{OrdMap, Vector as PVector};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use std::f64::consts::TAU;

/// Which proposal the particles are drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Proposal {
    /// FastSLAM 1.0: the motion model.
    Motion,
    /// FastSLAM 2.0: the motion model conditioned on the current scan.
    Measurement,
}

/// One landmark EKF of one particle.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmark {
    pub mean: Vector2<f64>,
    pub cov: Matrix2<f64>,
    pub track: Track,
}

/// One path hypothesis with its map.
#[derive(Debug, Clone)]
pub struct Particle {
    pub pose: Pose2,
    /// FastSLAM 2.0 between predict and update: the covariance of the motion prior whose
    /// mean `pose` holds, not yet sampled.
    prior: Option<Matrix3<f64>>,
    pub log_weight: f64,
    pub landmarks: OrdMap<usize, Landmark>,
    grid: Grid,
    /// Known correspondences: true id → landmark id.
    truth: OrdMap<usize, usize>,
    /// The landmark each observation so far was given (None: not used).
    history: PVector<Option<usize>>,
}

/// A particle as JCBB reads it: its pose is a point (1.0) or the motion prior (2.0), and
/// its landmarks are independent of the pose and of each other given the path.
struct ParticleCorrelations<'a> {
    pose: Pose2,
    prior: Matrix3<f64>,
    landmarks: &'a OrdMap<usize, Landmark>,
}

impl Correlations for ParticleCorrelations<'_> {
    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        (self.pose, self.prior)
    }
    fn landmark_mean(&self, id: usize) -> Vector2<f64> {
        self.landmarks[&id].mean
    }
    fn landmark_cov(&self, id: usize) -> Matrix2<f64> {
        self.landmarks[&id].cov
    }
    fn independent(&self) -> bool {
        true
    }
}

/// FastSLAM 1.0 (`Proposal::Motion`) or 2.0 (`Proposal::Measurement`).
pub struct FastSlam {
    proposal: Proposal,
    setup: Setup,
    options: EstimatorOptions,
    noise: Matrix2<f64>,
    frontend: Frontend,
    particles: Vec<Particle>,
    resampling: ChaCha8Rng,
    step: u64,
    /// Scans processed (landmark ids are numbered by it).
    scans: u64,
    /// log p₀: the weight factor of an observation that starts a landmark.
    log_new_landmark: f64,
    /// Bound on any landmark's covariance trace (they start at G_z R G_zᵀ and shrink).
    max_landmark_trace: f64,
    /// Times every weight underflowed and the weights were reset to uniform.
    pub weight_resets: usize,
    /// Times the particles were resampled.
    pub resamplings: usize,
}

/// Runs `f` on every particle: in parallel where rayon has more than one thread. Each
/// particle's draws depend only on its index, so the result is the same either way.
fn each_particle(
    particles: &mut [Particle],
    f: impl Fn(usize, &mut Particle) -> Result<()> + Sync,
) -> Result<()> {
    if rayon::current_num_threads() > 1 {
        particles
            .par_iter_mut()
            .enumerate()
            .try_for_each(|(i, p)| f(i, p))
    } else {
        particles
            .iter_mut()
            .enumerate()
            .try_for_each(|(i, p)| f(i, p))
    }
}

/// Observations per scan (< 2²⁴) and scans (< 2⁴⁰) that fit a landmark id.
pub const MAX_SCAN_LEN: usize = 1 << 24;
const MAX_SCANS: u64 = 1 << 40;

fn log_gaussian(nu: &Vector2<f64>, s: &Matrix2<f64>) -> Option<f64> {
    Candidate::new(0, nu, s).map(|c| c.log_likelihood)
}

impl FastSlam {
    pub fn new(proposal: Proposal, setup: Setup, options: EstimatorOptions) -> Result<Self> {
        let options = options.for_filter(&setup.sensor)?;
        let noise = setup.sensor.noise_covariance(options.bearing_quantization);
        let particle = Particle {
            pose: setup.initial_pose,
            prior: None,
            log_weight: 0.0,
            landmarks: OrdMap::new(),
            grid: Grid::new(setup.sensor.max_range.max(1.0)),
            truth: OrdMap::new(),
            history: PVector::new(),
        };
        let gate = options.association.new_landmark_gate();
        let det_2r = (2.0 * noise).determinant();
        Ok(Self {
            frontend: Frontend::new(options.association, setup.sensor, noise),
            proposal,
            log_new_landmark: -0.5 * gate - TAU.ln() - 0.5 * det_2r.ln(),
            max_landmark_trace: noise[(0, 0)] + setup.sensor.max_range.powi(2) * noise[(1, 1)],
            particles: vec![particle; options.particles],
            resampling: generator(options.seed, Stream::Estimator),
            setup,
            options,
            noise,
            step: 0,
            scans: 0,
            weight_resets: 0,
            resamplings: 0,
        })
    }

    /// The particles (for tests and diagnostics).
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// Mutable particles, so tests can check that maps are independent.
    pub fn particles_mut(&mut self) -> &mut [Particle] {
        &mut self.particles
    }

    /// Low-variance resampling (Thrun et al. Table 4.4) of the normalized weights `w`.
    pub fn resample(&mut self, w: &[f64]) {
        let n = self.particles.len();
        let step = 1.0 / n as f64;
        let mut u = self.resampling.random::<f64>() * step;
        let mut c = w[0];
        let mut i = 0;
        let mut chosen = Vec::with_capacity(n);
        for _ in 0..n {
            while u > c && i + 1 < n {
                i += 1;
                c += w[i];
            }
            chosen.push(i);
            u += step;
        }
        self.particles = chosen
            .into_iter()
            .map(|i| {
                let mut p = self.particles[i].clone();
                p.log_weight = 0.0;
                p
            })
            .collect();
        self.resamplings += 1;
    }

    fn best(&self) -> &Particle {
        let mut best = &self.particles[0];
        for p in &self.particles[1..] {
            if p.log_weight > best.log_weight {
                best = p;
            }
        }
        best
    }

    /// Normalized weights; uniform (and counted) if every likelihood underflowed.
    fn weights(&mut self) -> Vec<f64> {
        let log_weights: Vec<f64> = self.particles.iter().map(|p| p.log_weight).collect();
        match normalize_log_weights(&log_weights) {
            Some(w) => {
                for p in &mut self.particles {
                    p.log_weight -= w.log_total;
                }
                w.weights
            }
            None => {
                self.weight_resets += 1;
                for p in &mut self.particles {
                    p.log_weight = 0.0;
                }
                vec![1.0 / self.particles.len() as f64; self.particles.len()]
            }
        }
    }

    /// One particle's update, in the steps of the module doc: its `decisions` on the scan
    /// (its own, or the [`FastSlam::quorum`]'s), (2.0) the pose drawn from the
    /// scan-conditioned proposal, the landmark EKFs and new landmarks from the sampled
    /// pose, the tracks.
    fn update_particle(
        &self,
        p: &mut Particle,
        index: usize,
        scan: &[Observation],
        decisions: &[Decision],
    ) -> Result<()> {
        let prior = p.prior.take().unwrap_or_else(Matrix3::zeros);
        if self.proposal == Proposal::Measurement {
            self.sample_measurement_proposal(p, &prior, index, scan, decisions)?;
        }
        let mut seen = Vec::with_capacity(scan.len());
        for (m, (obs, d)) in scan.iter().zip(decisions).enumerate() {
            let assigned = match d {
                Decision::Landmark(id) => {
                    self.update_landmark(p, *id, &obs.z())?;
                    Some(*id)
                }
                Decision::New => Some(self.start_landmark(p, m, obs)),
                Decision::Discard => None,
            };
            seen.extend(assigned);
            p.history.push_back(assigned);
        }
        self.drop_unseen(p, &seen);
        Ok(())
    }

    /// The particle's decisions before the constellation match, from its predicted pose
    /// and (2.0) its prior.
    fn propose(&self, p: &Particle, scan: &[Observation]) -> Result<Proposed> {
        let sensor = &self.setup.sensor;
        let (predicted, prior) = (p.pose, p.prior.unwrap_or_else(Matrix3::zeros));
        let correlations = ParticleCorrelations {
            pose: predicted,
            prior,
            landmarks: &p.landmarks,
        };
        self.frontend.propose_from_belief(
            scan,
            &p.truth,
            &correlations,
            self.max_landmark_trace,
            |centre, radius| p.grid.near(centre, radius),
            |id, z| {
                let lm = &p.landmarks[&id];
                let (h_x, h_f) = sensor.jacobians(&predicted, &lm.mean);
                let s = h_x * prior * h_x.transpose() + h_f * lm.cov * h_f.transpose() + self.noise;
                Ok((
                    RangeBearing::residual(z, &sensor.expected(&predicted, &lm.mean)),
                    s,
                ))
            },
        )
    }

    /// FastSLAM 2.0 (thesis eqs. 3.30-3.31, 3.38): the motion prior N(μ, Σ) updated by
    /// each associated reading in Kalman form, each adding its factor N(ν; 0, L) to the
    /// weight; the pose is then drawn from the result.
    fn sample_measurement_proposal(
        &self,
        p: &mut Particle,
        prior: &Matrix3<f64>,
        index: usize,
        scan: &[Observation],
        decisions: &[Decision],
    ) -> Result<()> {
        let sensor = &self.setup.sensor;
        let (mut mu, mut sigma) = (p.pose, *prior);
        for (obs, d) in scan.iter().zip(decisions) {
            if let Decision::Landmark(id) = d {
                let lm = &p.landmarks[id];
                let (h_x, h_f) = sensor.jacobians(&mu, &lm.mean);
                let q = h_x * sigma * h_x.transpose() + h_f * lm.cov * h_f.transpose();
                let nu = RangeBearing::residual(&obs.z(), &sensor.expected(&mu, &lm.mean));
                let l = q + sensor.robust_noise(&self.noise, &nu, &(q + self.noise));
                let l_inv = l.try_inverse().ok_or(Error::NotPositiveDefinite {
                    what: "FastSLAM 2.0 L",
                })?;
                p.log_weight += log_gaussian(&nu, &l).unwrap_or(f64::NEG_INFINITY);
                let k = sigma * h_x.transpose() * l_inv;
                mu = mu.plus(&(k * nu));
                sigma -= k * l * k.transpose();
                sigma = 0.5 * (sigma + sigma.transpose());
            }
        }
        let mut rng = particle_generator(self.options.seed, self.step, 1, index);
        let root = psd_sqrt("FastSLAM 2.0 proposal", &sigma)?;
        let n = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
        p.pose = mu.plus(&(root * n));
        Ok(())
    }

    /// With the constellation match on, every particle's decisions on the scan, each
    /// associated once (None with it off: each particle associates as it updates). A
    /// particle whose own decisions say its prediction is far off ([`Frontend::far_off`])
    /// runs the match only if particles holding at least half the weight say so too (a
    /// quorum): a prediction far off for most of the cloud is the odometry's or the
    /// loop's, shared by every particle, while a lone particle whose scan does not fit
    /// carries a map that is wrong, which a match would keep (docs/results.md, "The match
    /// in the particle filters").
    fn quorum(&self, scan: &[Observation]) -> Result<Option<Vec<Vec<Decision>>>> {
        let frontend = &self.frontend;
        if !frontend.options.constellation || frontend.known_correspondences() {
            return Ok(None);
        }
        let propose = |p: &Particle| -> Result<(Proposed, bool)> {
            let proposed = self.propose(p, scan)?;
            let far = frontend.far_off(&proposed, scan);
            Ok((frontend.for_the_match(proposed, far), far))
        };
        let all: Vec<(Proposed, bool)> = if rayon::current_num_threads() > 1 {
            self.particles
                .par_iter()
                .map(propose)
                .collect::<Result<_>>()?
        } else {
            self.particles.iter().map(propose).collect::<Result<_>>()?
        };
        let (proposed, far): (Vec<Proposed>, Vec<bool>) = all.into_iter().unzip();
        let lw: Vec<f64> = self.particles.iter().map(|p| p.log_weight).collect();
        let (w, _) = normalize(&lw);
        let share: f64 = w
            .iter()
            .zip(&far)
            .filter(|(_, f)| **f)
            .map(|(w, _)| w)
            .sum();
        // With a quorum the fitted pose is judged against the filter's belief, the
        // particles' mixture: a particle's own prior is a point's (FastSLAM 1.0) or one
        // step's motion noise, which has no lateral spread (2.0), and bounds no gate.
        let belief = (share >= 0.5).then(|| self.pose());
        let decisions = proposed
            .into_iter()
            .zip(&far)
            .zip(&self.particles)
            .map(|((d, far), p)| match &belief {
                Some((pose, prior)) if *far => {
                    let correlations = ParticleCorrelations {
                        pose: *pose,
                        prior: *prior,
                        landmarks: &p.landmarks,
                    };
                    frontend.settle(d, scan, Some(&correlations))
                }
                _ => frontend.unmatched(d, scan),
            })
            .collect();
        Ok(Some(decisions))
    }

    /// The EKF update of landmark `id` with reading z from the particle's pose; under 1.0
    /// the reading's likelihood N(ν; 0, S) enters the weight.
    fn update_landmark(&self, p: &mut Particle, id: usize, z: &Vector2<f64>) -> Result<()> {
        let sensor = &self.setup.sensor;
        let x = p.pose;
        let lm = p
            .landmarks
            .get_mut(&id)
            .expect("associated landmark exists");
        let (_, h_f) = sensor.jacobians(&x, &lm.mean);
        let q = h_f * lm.cov * h_f.transpose();
        let nu = RangeBearing::residual(z, &sensor.expected(&x, &lm.mean));
        let s = q + sensor.robust_noise(&self.noise, &nu, &(q + self.noise));
        if self.proposal == Proposal::Motion {
            p.log_weight += log_gaussian(&nu, &s).unwrap_or(f64::NEG_INFINITY);
        }
        let s_inv = s
            .try_inverse()
            .ok_or(Error::NotPositiveDefinite { what: "FastSLAM S" })?;
        let k = lm.cov * h_f.transpose() * s_inv;
        lm.mean += k * nu;
        let c = lm.cov - k * s * k.transpose();
        lm.cov = 0.5 * (c + c.transpose());
        lm.track.seen(&self.options.tracks);
        if !self.frontend.known_correspondences() {
            p.grid.insert(id, &lm.mean);
        }
        Ok(())
    }

    /// A new landmark f = g(x, z), P_f = G_z R G_zᵀ from reading m; without known ids the
    /// weight takes p₀, the likelihood of a reading at the new-landmark gate.
    fn start_landmark(&self, p: &mut Particle, m: usize, obs: &Observation) -> usize {
        let sensor = &self.setup.sensor;
        let (x, z) = (p.pose, obs.z());
        let id = self.new_id(m);
        let (_, g_z) = sensor.inverse_jacobians(&x, &z);
        let f = sensor.inverse(&x, &z);
        let cov = g_z * self.noise * g_z.transpose();
        p.landmarks.insert(
            id,
            Landmark {
                mean: f,
                cov: 0.5 * (cov + cov.transpose()),
                track: Track::first_sighting(),
            },
        );
        self.frontend.started(&mut p.truth, obs, id);
        // Known ids need no candidate search, so no index.
        if !self.frontend.known_correspondences() {
            p.grid.insert(id, &f);
            p.log_weight += self.log_new_landmark;
        }
        id
    }

    /// Landmarks in view of the particle that this scan did not see record a miss, and go
    /// when the track policy says so.
    fn drop_unseen(&self, p: &mut Particle, seen: &[usize]) {
        if self.frontend.known_correspondences() {
            return;
        }
        let policy = self.options.tracks;
        let x = p.pose;
        let near = p.grid.near(&x.position(), self.setup.sensor.max_range);
        let in_view = near.into_iter().filter_map(|id| {
            let lm = p.landmarks.get(&id)?;
            Some((id, lm.mean, lm.cov, lm.track))
        });
        let point = Matrix3::zeros(); // the particle's pose, given
        for (id, chance) in self
            .frontend
            .unseen_in_view(&policy, &x, &point, in_view, |id| seen.contains(&id))
        {
            let lm = p.landmarks.get_mut(&id).expect("indexed landmark exists");
            if lm.track.missed(&policy, false, chance) {
                p.landmarks.remove(&id);
                p.grid.remove(id);
            }
        }
    }

    /// The id of the landmark that observation m of this scan starts: scan · 2²⁴ + m. Every
    /// particle that starts a landmark from the same reading gives it the same id, so ids
    /// mean the same across particles and never depend on processing order.
    fn new_id(&self, observation: usize) -> usize {
        ((self.scans as usize) << 24) | observation
    }
}

impl Estimator for FastSlam {
    fn name(&self) -> &'static str {
        match self.proposal {
            Proposal::Motion => "fastslam1",
            Proposal::Measurement => "fastslam2",
        }
    }

    fn predict(&mut self, control: &Control) -> Result<()> {
        self.step += 1;
        let motion = self.setup.motion;
        let sigmas = motion.control_sigmas();
        let (seed, step, proposal) = (self.options.seed, self.step, self.proposal);
        each_particle(&mut self.particles, |i, p| {
            match proposal {
                Proposal::Motion => {
                    let mut rng = particle_generator(seed, step, 0, i);
                    let noise = sigmas.map(|s| s * rng.sample::<f64, _>(StandardNormal));
                    p.pose = motion.apply(&p.pose, &(control + noise));
                }
                Proposal::Measurement => {
                    let (j_x, j_u) = motion.jacobians(&p.pose, control);
                    let q = motion.process_noise(&j_u);
                    let carried = p
                        .prior
                        .map_or(Matrix3::zeros(), |s| j_x * s * j_x.transpose());
                    p.prior = Some(carried + q);
                    p.pose = motion.apply(&p.pose, control);
                }
            }
            Ok(())
        })
    }

    fn update(&mut self, scan: &[Observation]) -> Result<UpdateReport> {
        if scan.len() >= MAX_SCAN_LEN || self.scans >= MAX_SCANS {
            return Err(Error::TooLarge(format!(
                "FastSLAM handles scans of under {MAX_SCAN_LEN} observations and runs of under {MAX_SCANS} scans"
            )));
        }
        self.scans += 1;
        let quorum = self.quorum(scan)?;
        let mut particles = std::mem::take(&mut self.particles);
        let result = each_particle(&mut particles, |i, p| match &quorum {
            Some(decisions) => self.update_particle(p, i, scan, &decisions[i]),
            None => {
                let own = self.frontend.unmatched(self.propose(p, scan)?, scan);
                self.update_particle(p, i, scan, &own)
            }
        });
        self.particles = particles;
        result?;
        let w = self.weights();
        let ess = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
        let history = &self.best().history;
        let report = UpdateReport {
            associations: (history.len() - scan.len()..history.len())
                .map(|i| history[i])
                .collect(),
        };
        if ess < self.options.resample_threshold * self.particles.len() as f64 {
            self.resample(&w);
        }
        Ok(report)
    }

    /// The particles' mixture: the weighted mean, and the spread of the poses plus (2.0,
    /// between predict and update) each particle's unsampled prior covariance.
    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        let lw: Vec<f64> = self.particles.iter().map(|p| p.log_weight).collect();
        let (w, _) = normalize(&lw);
        let poses: Vec<Pose2> = self.particles.iter().map(|p| p.pose).collect();
        let mean = weighted_mean(&poses, &w);
        let mut cov = Matrix3::zeros();
        for (p, wi) in self.particles.iter().zip(&w) {
            let d = p.pose.residual(&mean);
            cov += *wi * (d * d.transpose() + p.prior.unwrap_or_else(Matrix3::zeros));
        }
        (mean, cov)
    }

    fn estimate(&self) -> Estimate {
        let (pose, pose_cov) = self.pose();
        let known = self.options.association.known_correspondences;
        Estimate {
            pose,
            pose_cov,
            landmarks: self
                .best()
                .landmarks
                .iter()
                .filter(|(_, l)| l.track.confirmed(&self.options.tracks, known))
                .map(|(id, l)| LandmarkEstimate {
                    id: *id,
                    mean: l.mean,
                    cov: l.cov,
                })
                .collect(),
        }
    }

    fn association_history(&self) -> Option<Vec<Option<usize>>> {
        Some(self.best().history.iter().copied().collect())
    }

    fn diagnostics(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("resamplings", self.resamplings as f64),
            ("weight_resets", self.weight_resets as f64),
        ]
        .into_iter()
        .chain(self.frontend.diagnostics())
        .collect()
    }
}
