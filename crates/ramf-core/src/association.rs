//! Data association (RAMF.md §5): χ² gating, maximum likelihood or joint compatibility
//! ([`crate::jcbb`]), one observation per landmark per scan, new-landmark creation, an
//! optional band that discards ambiguous observations, a known-correspondence mode, and the
//! [`Frontend`] that puts them together for every SLAM filter.
//!
//! For observation m and candidate landmark j with innovation ν and covariance S,
//! d² = νᵀ S⁻¹ ν and log L = -½ d² - ½ ln det(2π S). A pair is admissible when
//! d² ≤ χ²₂(p_gate). Pairs are taken greedily by decreasing likelihood, each observation and
//! each landmark at most once. An observation left over becomes a new landmark when every
//! candidate lies beyond χ²₂(p_new) (p_new ≥ p_gate), and is discarded otherwise: it is
//! too close to a known landmark to be new, and that landmark is taken or out of the gate.

use crate::constellation::{
    fit_residual, inside_prior, rigid_fit, unique_rigid_set, Pair, MIN_PAIRINGS,
};
use crate::error::{at_least_one, probability, Error, Result};
use crate::geometry::Pose2;
use crate::jcbb::{joint_compatibility, Correlations, Pairing};
use crate::map::{Track, TrackPolicy};
use crate::models::{Observation, RangeBearing};
use nalgebra::{Matrix2, Matrix3, Vector2};
use statrs::distribution::{ChiSquared, ContinuousCDF};
use std::cmp::Ordering;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::OnceLock;

/// The χ² quantile with `dof` degrees of freedom at probability p.
fn chi2_quantile(dof: usize, p: f64) -> f64 {
    ChiSquared::new(dof as f64).expect("dof > 0").inverse_cdf(p)
}

/// The χ² quantile with 2 degrees of freedom: P(d² ≤ q) = p ⇔ q = -2 ln(1 - p).
pub fn chi2_2dof_quantile(p: f64) -> f64 {
    -2.0 * (1.0 - p).ln()
}

/// How a scan's readings are matched to the map when the ids are not known.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Individual compatibility: the most likely gated pairs first, exclusive on both
    /// sides ([`maximum_likelihood`]).
    Ml,
    /// Joint compatibility branch and bound over the whole scan ([`crate::jcbb`]).
    Jcbb,
}

/// The most readings with candidates a scan may have for JCBB: its nodes cost O(k²) and
/// its first descent O(k³), so a larger scan is associated by maximum likelihood
/// (counted as `jcbb_fallbacks`).
pub const JCBB_MAX_READINGS: usize = 100;

/// How observations are matched to landmarks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationOptions {
    /// Individual (`ml`) or joint (`jcbb`) compatibility.
    pub method: Method,
    /// JCBB's nodes per scan; past it, the best hypothesis found so far is taken (at least
    /// the greedy first descent), counted as `jcbb_budget_exhausted`.
    pub jcbb_max_nodes: u64,
    /// Probability mass of the χ² gate (2 dof) inside which a landmark may take an
    /// observation. 0.99 (d² ≤ 9.21): a true match is rejected once in a hundred.
    pub gate_probability: f64,
    /// An observation becomes a new landmark only if every landmark lies beyond this χ²
    /// gate; between the two gates it is discarded as ambiguous. 0.9999 (d² > 18.4) by
    /// default: with the gate alone, the 1% of true matches that fall outside it each
    /// start a duplicate landmark (measured on paper-sim1, seeds 0-2: EKF/UKF-SLAM 4-6
    /// duplicates with no band, none with it, at no cost in accuracy). Set it equal to
    /// `gate_probability` to turn the band off.
    pub new_landmark_probability: f64,
    /// Use the observations' true landmark ids instead of matching.
    pub known_correspondences: bool,
    /// With known ids, a reading whose innovation lies beyond this χ² gate (2 dof) of
    /// its labelled landmark is discarded as a mislabel (counted as `known_rejected`);
    /// None: every labelled reading is used. Off by default (docs/datasets.md: MR.CLAM's
    /// misread barcodes; it suits filters whose S holds the pose uncertainty, not a
    /// FastSLAM particle's).
    pub known_gate_probability: Option<f64>,
    /// Match a scan whose readings mostly fell between the gates as a rigid constellation
    /// ([`Frontend`]'s `constellation`, [`crate::constellation`]).
    pub constellation: bool,
}

impl Default for AssociationOptions {
    fn default() -> Self {
        Self {
            method: Method::Ml,
            jcbb_max_nodes: 10_000,
            gate_probability: 0.99,
            new_landmark_probability: 0.9999,
            known_correspondences: false,
            known_gate_probability: None,
            constellation: false,
        }
    }
}

impl AssociationOptions {
    /// Checks 0 < p_gate ≤ p_new < 1 and a positive node budget.
    pub fn validate(&self) -> Result<()> {
        at_least_one("jcbb_max_nodes", self.jcbb_max_nodes)?;
        let p = probability("gate_probability", self.gate_probability)?;
        let q = self.new_landmark_probability;
        if !(q >= p && q < 1.0) {
            return Err(Error::InvalidParameter {
                name: "new_landmark_probability",
                value: q,
                reason: "must be in [gate_probability, 1)",
            });
        }
        if let Some(k) = self.known_gate_probability {
            probability("known_gate_probability", k)?;
        }
        Ok(())
    }

    /// χ²₂(p_gate).
    pub fn gate(&self) -> f64 {
        chi2_2dof_quantile(self.gate_probability)
    }

    /// χ²₂(p_new).
    pub fn new_landmark_gate(&self) -> f64 {
        chi2_2dof_quantile(self.new_landmark_probability)
    }
}

/// A reading's innovation against a landmark: (ν, S).
pub type Innovation = (Vector2<f64>, Matrix2<f64>);

/// A candidate pairing of one observation with one landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The landmark's identifier.
    pub landmark: usize,
    /// d² = νᵀ S⁻¹ ν.
    pub d2: f64,
    /// log N(ν; 0, S).
    pub log_likelihood: f64,
    /// (ν, S) it was scored from (JCBB builds its joint innovation from them).
    pub innovation: Innovation,
}

impl Candidate {
    /// The candidate with innovation ν and innovation covariance S (2 × 2), None if S is
    /// not positive definite.
    pub fn new(
        landmark: usize,
        nu: &nalgebra::Vector2<f64>,
        s: &nalgebra::Matrix2<f64>,
    ) -> Option<Self> {
        // Closed form for 2 × 2: S is PD iff s₀₀ > 0 and det S > 0;
        // d² = (s₁₁ ν₀² - 2 s₀₁ ν₀ ν₁ + s₀₀ ν₁²) / det S.
        let (a, b, c) = (s[(0, 0)], 0.5 * (s[(0, 1)] + s[(1, 0)]), s[(1, 1)]);
        let det = a * c - b * b;
        if !(a > 0.0 && det > 0.0 && det.is_finite()) {
            return None;
        }
        let d2 = (c * nu[0] * nu[0] - 2.0 * b * nu[0] * nu[1] + a * nu[1] * nu[1]) / det;
        Some(Self {
            landmark,
            d2,
            log_likelihood: -0.5 * (d2 + det.ln()) - std::f64::consts::TAU.ln(),
            innovation: (*nu, *s),
        })
    }

    /// The more likely candidate first (a sort order; ties are the caller's to break).
    fn more_likely(&self, other: &Self) -> Ordering {
        other
            .log_likelihood
            .partial_cmp(&self.log_likelihood)
            .unwrap_or(Ordering::Equal)
    }
}

/// The disc holding every landmark that observation z, taken from x̂ ~ N(x̂, P_x), could be
/// associated with inside the χ² gate `gate`: centre g(x̂, z), radius
/// √(2 gate (tr(G_x P_x G_xᵀ + G_z R G_zᵀ) + max tr P_f)). d² ≤ gate bounds the
/// position-space error by gate · λmax(S_pos), and Cov(a - b) ⪯ 2 (Cov a + Cov b) covers
/// any correlation between the reading and the landmark.
pub fn search_disc(
    sensor: &RangeBearing,
    x: &Pose2,
    p_x: &Matrix3<f64>,
    z: &Vector2<f64>,
    r: &Matrix2<f64>,
    gate: f64,
    max_landmark_trace: f64,
) -> (Vector2<f64>, f64) {
    let (g_x, g_z) = sensor.inverse_jacobians(x, z);
    let spread = (g_x * p_x * g_x.transpose() + g_z * r * g_z.transpose()).trace();
    (
        sensor.inverse(x, z),
        (2.0 * gate * (spread + max_landmark_trace)).sqrt(),
    )
}

/// What to do with one observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Update this landmark.
    Landmark(usize),
    /// Initialize a new landmark from it.
    New,
    /// Do not use it.
    Discard,
}

/// Maximum-likelihood association of one scan, exclusive on both sides.
///
/// `candidates[m]` lists the landmarks near observation m with their scores.
pub fn maximum_likelihood(
    options: &AssociationOptions,
    candidates: &[Vec<Candidate>],
) -> Vec<Decision> {
    let gate = options.gate();
    let mut pairs: Vec<(usize, &Candidate)> = candidates
        .iter()
        .enumerate()
        .flat_map(|(m, cs)| cs.iter().filter(|c| c.d2 <= gate).map(move |c| (m, c)))
        .collect();
    // Most likely first; ties broken by observation then landmark, for determinism.
    pairs.sort_by(|(ma, a), (mb, b)| {
        a.more_likely(b)
            .then(ma.cmp(mb))
            .then(a.landmark.cmp(&b.landmark))
    });
    let mut paired = vec![None; candidates.len()];
    let mut taken = std::collections::HashSet::new();
    for (m, c) in pairs {
        if paired[m].is_none() && taken.insert(c.landmark) {
            paired[m] = Some(c.landmark);
        }
    }
    decisions(options, paired, candidates)
}

/// The decisions from each reading's landmark (`paired`, ML's or JCBB's): an unpaired
/// reading starts a landmark when every candidate lies beyond χ²₂(p_new), and is
/// discarded otherwise (the band of the module doc).
fn decisions(
    options: &AssociationOptions,
    paired: Vec<Option<usize>>,
    candidates: &[Vec<Candidate>],
) -> Vec<Decision> {
    let new_gate = options.new_landmark_gate();
    paired
        .into_iter()
        .zip(candidates)
        .map(|(p, cs)| match p {
            Some(id) => Decision::Landmark(id),
            None if cs.iter().any(|c| c.d2 <= new_gate) => Decision::Discard,
            None => Decision::New,
        })
        .collect()
}

/// The constellation match's trigger: a scan with at least two readings discarded between
/// the gates and more discarded than paired, the signature of a prediction far off.
pub fn far_off<'a>(decisions: impl IntoIterator<Item = &'a Decision>) -> bool {
    let (mut paired, mut discarded) = (0, 0);
    for d in decisions {
        match d {
            Decision::Landmark(_) => paired += 1,
            Decision::Discard => discarded += 1,
            Decision::New => {}
        }
    }
    discarded >= 2 && discarded > paired
}

/// A scan's decisions before the constellation match ([`Frontend::propose`]), with the
/// candidates they were made from, for [`Frontend::settle`]: a filter that decides on the
/// match after seeing every decision (FastSLAM's quorum) associates once.
#[derive(Debug, Clone)]
pub struct Proposed {
    candidates: Vec<Vec<Candidate>>,
    decisions: Vec<Decision>,
}

/// Known correspondences: the landmark already made for the observation's true id, a new
/// one for an id not seen before, and discard for an observation without an id or whose
/// id was already used in this scan.
pub fn known(
    truth_ids: &[Option<usize>],
    landmark_of_truth: impl Fn(usize) -> Option<usize>,
) -> Vec<Decision> {
    truth_ids
        .iter()
        .enumerate()
        .map(|(m, id)| match id {
            Some(t) if !truth_ids[..m].contains(id) => {
                landmark_of_truth(*t).map_or(Decision::New, Decision::Landmark)
            }
            _ => Decision::Discard,
        })
        .collect()
}

/// What known correspondences remember: which map landmark each true id started.
pub trait TruthIndex {
    fn landmark_of(&self, truth: usize) -> Option<usize>;
    fn record(&mut self, truth: usize, landmark: usize);
}

impl TruthIndex for std::collections::HashMap<usize, usize> {
    fn landmark_of(&self, truth: usize) -> Option<usize> {
        self.get(&truth).copied()
    }
    fn record(&mut self, truth: usize, landmark: usize) {
        self.insert(truth, landmark);
    }
}

/// Persistent, for FastSLAM's particles (a resampled copy costs O(1)).
impl TruthIndex for imbl::OrdMap<usize, usize> {
    fn landmark_of(&self, truth: usize) -> Option<usize> {
        self.get(&truth).copied()
    }
    fn record(&mut self, truth: usize, landmark: usize) {
        self.insert(truth, landmark);
    }
}

/// What the association did over a run (JCBB's work; nothing is counted for ML).
#[derive(Debug, Default)]
pub struct AssociationCounters {
    /// Scans associated by JCBB.
    pub jcbb_scans: AtomicU64,
    /// Nodes JCBB visited, over all scans.
    pub jcbb_nodes: AtomicU64,
    /// Scans on which the node budget ran out.
    pub jcbb_budget_exhausted: AtomicU64,
    /// Scans of more than [`JCBB_MAX_READINGS`] readings with candidates, associated by ML.
    pub jcbb_fallbacks: AtomicU64,
    /// Scans whose decisions a constellation match replaced.
    pub constellation_matches: AtomicU64,
    /// Labelled readings beyond `known_gate_probability`'s gate, discarded.
    pub known_rejected: AtomicU64,
}

/// The association and track front end every SLAM filter calls (RAMF.md §3, §5): the
/// candidate search, the decisions (known ids, maximum likelihood or JCBB), and the
/// tentative landmarks a scan should have seen. A filter supplies only its map's spatial
/// index, its innovation (ν, S) of a reading against a landmark and, for JCBB, its
/// [`Correlations`].
#[derive(Debug)]
pub struct Frontend {
    pub options: AssociationOptions,
    pub sensor: RangeBearing,
    /// R as the estimator assumes it.
    pub noise: Matrix2<f64>,
    /// χ²_{2k}(p_gate) for k = 1, …, [`JCBB_MAX_READINGS`] (JCBB's joint gates), computed
    /// at the first scan JCBB searches (a table of quantiles costs ≈ 3 % of a paper run).
    joint_gates: OnceLock<Vec<f64>>,
    /// The constellation match's gates, computed at its first trigger (used only with
    /// `constellation`).
    constellation_gates: OnceLock<ConstellationGates>,
    pub counters: AssociationCounters,
}

/// The χ² gates of [`Frontend`]'s constellation match, computed once.
#[derive(Debug)]
struct ConstellationGates {
    /// χ²₁(p_gate) on each pairwise distance.
    distance: f64,
    /// χ²₃(p_new) on the fitted pose against the prior.
    pose: f64,
    /// χ²_{2k−3}(p_gate) on the fit's residual, k = [`MIN_PAIRINGS`], …,
    /// [`JCBB_MAX_READINGS`] pairings (a larger set's is computed when reached).
    residual: Vec<f64>,
    /// p_gate, for the residual gates beyond the table.
    gate_probability: f64,
}

impl ConstellationGates {
    fn new(options: &AssociationOptions) -> Self {
        let p = options.gate_probability;
        Self {
            distance: chi2_quantile(1, p),
            pose: chi2_quantile(3, options.new_landmark_probability),
            residual: (MIN_PAIRINGS..=JCBB_MAX_READINGS)
                .map(|k| chi2_quantile(2 * k - 3, p))
                .collect(),
            gate_probability: p,
        }
    }

    /// The residual gate of a set of `k` ≥ [`MIN_PAIRINGS`] pairings.
    fn residual(&self, k: usize) -> f64 {
        self.residual
            .get(k - MIN_PAIRINGS)
            .copied()
            .unwrap_or_else(|| chi2_quantile(2 * k - 3, self.gate_probability))
    }
}

impl Frontend {
    pub fn new(options: AssociationOptions, sensor: RangeBearing, noise: Matrix2<f64>) -> Self {
        Self {
            options,
            sensor,
            noise,
            joint_gates: OnceLock::new(),
            constellation_gates: OnceLock::new(),
            counters: AssociationCounters::default(),
        }
    }

    pub fn known_correspondences(&self) -> bool {
        self.options.known_correspondences
    }

    /// The counters as diagnostics: JCBB's with JCBB, the constellation matches with
    /// `constellation`; with known ids the rejected readings with `known_gate_probability`.
    pub fn diagnostics(&self) -> Vec<(&'static str, f64)> {
        let c = &self.counters;
        if self.known_correspondences() {
            let rejected = c.known_rejected.load(Relaxed) as f64;
            return self
                .options
                .known_gate_probability
                .map(|_| ("known_rejected", rejected))
                .into_iter()
                .collect();
        }
        let jcbb = [
            ("jcbb_scans", &c.jcbb_scans),
            ("jcbb_nodes", &c.jcbb_nodes),
            ("jcbb_budget_exhausted", &c.jcbb_budget_exhausted),
            ("jcbb_fallbacks", &c.jcbb_fallbacks),
        ];
        let jcbb = jcbb.iter().filter(|_| self.options.method == Method::Jcbb);
        let constellation = [("constellation_matches", &c.constellation_matches)];
        let constellation = constellation.iter().filter(|_| self.options.constellation);
        jcbb.chain(constellation)
            .map(|(k, v)| (*k, v.load(Relaxed) as f64))
            .collect()
    }

    /// Step 1, the search: for each reading, the landmarks inside its [`search_disc`] from
    /// x ~ N(x, P_x) (none with known correspondences). `near(centre, radius)` is the
    /// map's spatial index; a superset is fine, the gate decides.
    pub fn search(
        &self,
        scan: &[Observation],
        x: &Pose2,
        p_x: &Matrix3<f64>,
        max_landmark_trace: f64,
        near: impl Fn(&Vector2<f64>, f64) -> Vec<usize>,
    ) -> Vec<Vec<usize>> {
        if self.known_correspondences() {
            return vec![Vec::new(); scan.len()];
        }
        let gate = self.options.new_landmark_gate();
        scan.iter()
            .map(|obs| {
                let (centre, radius) = search_disc(
                    &self.sensor,
                    x,
                    p_x,
                    &obs.z(),
                    &self.noise,
                    gate,
                    max_landmark_trace,
                );
                near(&centre, radius)
            })
            .collect()
    }

    /// Whether a reading is too close to have a direction: its range is within 2σ_r of
    /// zero, so the range cannot exclude (at 97.7%) a landmark at the sensor itself, where
    /// the bearing is undefined. The range-bearing model assumes r ≫ σ_r; below this its
    /// bearing Jacobian (∝ 1/r) sends a linearized update anywhere (a 2 mm reading turned
    /// EKF-SLAM's heading 28° on shared/worlds/dense-close-grid.toml).
    pub fn directionless(&self, obs: &Observation) -> bool {
        obs.range < 2.0 * self.sensor.sigma_range
    }

    /// Step 2, the decisions: [`Frontend::propose`], then [`Frontend::settle`] with the
    /// constellation match if the `constellation` option is on.
    pub fn decide(
        &self,
        scan: &[Observation],
        truth: &impl TruthIndex,
        near: &[Vec<usize>],
        correlations: &impl Correlations,
        innovation: impl FnMut(usize, &Vector2<f64>) -> Result<Innovation>,
    ) -> Result<Vec<Decision>> {
        let proposed = self.propose(scan, truth, near, correlations, innovation)?;
        Ok(self.settle_by_option(proposed, scan, correlations))
    }

    /// The decisions before the match: by the true ids with known correspondences,
    /// otherwise [`maximum_likelihood`] or JCBB over the candidates `near` (from
    /// [`Frontend::search`]) scored by `innovation(landmark, z) = (ν, S)`, JCBB with the
    /// filter's `correlations`.
    pub fn propose(
        &self,
        scan: &[Observation],
        truth: &impl TruthIndex,
        near: &[Vec<usize>],
        correlations: &impl Correlations,
        mut innovation: impl FnMut(usize, &Vector2<f64>) -> Result<Innovation>,
    ) -> Result<Proposed> {
        if self.known_correspondences() {
            let ids: Vec<Option<usize>> = scan.iter().map(|z| z.landmark).collect();
            let mut decisions = known(&ids, |t| truth.landmark_of(t));
            if let Some(p) = self.options.known_gate_probability {
                self.reject_mislabels(
                    scan,
                    &mut decisions,
                    chi2_2dof_quantile(p),
                    &mut innovation,
                )?;
            }
            return Ok(Proposed {
                candidates: Vec::new(),
                decisions,
            });
        }
        let mut candidates = Vec::with_capacity(scan.len());
        for (obs, ids) in scan.iter().zip(near) {
            let z = obs.z();
            let mut cs = Vec::with_capacity(ids.len());
            if !self.directionless(obs) {
                // A directionless reading is discarded by `settle` and takes no landmark here.
                for &id in ids {
                    let (nu, s) = innovation(id, &z)?;
                    cs.extend(Candidate::new(id, &nu, &s));
                }
            }
            candidates.push(cs);
        }
        let decisions = match self.options.method {
            Method::Ml => maximum_likelihood(&self.options, &candidates),
            Method::Jcbb => self.jcbb(&candidates, correlations),
        };
        Ok(Proposed {
            candidates,
            decisions,
        })
    }

    /// The final decisions: the constellation match over the proposed candidates where
    /// `matching` holds the filter's correlations (never with known correspondences), then
    /// [`Frontend::unmatched`]'s discards.
    pub fn settle(
        &self,
        proposed: Proposed,
        scan: &[Observation],
        matching: Option<&impl Correlations>,
    ) -> Vec<Decision> {
        match matching {
            Some(correlations) if !self.known_correspondences() => {
                let Proposed {
                    candidates,
                    decisions,
                } = proposed;
                let matched = self.constellation(scan, &candidates, correlations, decisions);
                self.without_directionless(scan, matched)
            }
            _ => self.unmatched(proposed, scan),
        }
    }

    /// [`Frontend::settle`] with the match where the `constellation` option says.
    fn settle_by_option(
        &self,
        proposed: Proposed,
        scan: &[Observation],
        correlations: &impl Correlations,
    ) -> Vec<Decision> {
        let matching = self.options.constellation.then_some(correlations);
        self.settle(proposed, scan, matching)
    }

    /// The proposed decisions without the match, every [`Frontend::directionless`]
    /// reading discarded.
    pub fn unmatched(&self, proposed: Proposed, scan: &[Observation]) -> Vec<Decision> {
        self.without_directionless(scan, proposed.decisions)
    }

    /// The proposal as [`Frontend::settle`]'s match reads it: the candidates inside the
    /// new-landmark gate (the match takes no other) if `far`, none otherwise (the match
    /// will not run). A filter that holds many proposals at once, FastSLAM's quorum, keeps
    /// them small: a scan of thousands of readings has hundreds of candidates a reading.
    pub fn for_the_match(&self, mut proposed: Proposed, far: bool) -> Proposed {
        if far {
            let new_gate = self.options.new_landmark_gate();
            for cs in &mut proposed.candidates {
                cs.retain(|c| c.d2 <= new_gate);
                cs.shrink_to_fit();
            }
        } else {
            proposed.candidates = Vec::new();
        }
        proposed
    }

    /// Whether the proposed decisions trigger the match ([`far_off`]) as
    /// [`Frontend::settle`] judges them: a [`Frontend::directionless`] reading, which took
    /// no candidate, is no evidence either way.
    pub fn far_off(&self, proposed: &Proposed, scan: &[Observation]) -> bool {
        far_off(
            proposed
                .decisions
                .iter()
                .zip(scan)
                .filter(|(_, obs)| !self.directionless(obs))
                .map(|(d, _)| d),
        )
    }

    fn without_directionless(
        &self,
        scan: &[Observation],
        mut decisions: Vec<Decision>,
    ) -> Vec<Decision> {
        for (d, obs) in decisions.iter_mut().zip(scan) {
            if self.directionless(obs) {
                *d = Decision::Discard;
            }
        }
        decisions
    }

    /// Known ids checked: a labelled reading whose d² = νᵀ S⁻¹ ν against its landmark
    /// exceeds `gate` is discarded (a misread label, not a reading of that landmark).
    fn reject_mislabels(
        &self,
        scan: &[Observation],
        decisions: &mut [Decision],
        gate: f64,
        innovation: &mut impl FnMut(usize, &Vector2<f64>) -> Result<Innovation>,
    ) -> Result<()> {
        for (decision, obs) in decisions.iter_mut().zip(scan) {
            if let Decision::Landmark(id) = *decision {
                let (nu, s) = innovation(id, &obs.z())?;
                let beyond = Candidate::new(id, &nu, &s).is_some_and(|c| c.d2 > gate);
                if beyond {
                    *decision = Decision::Discard;
                    self.counters.known_rejected.fetch_add(1, Relaxed);
                }
            }
        }
        Ok(())
    }

    /// A scan with at least two readings discarded between the gates and more discarded
    /// than paired (the prediction far off), matched as a constellation
    /// ([`crate::constellation`]): the largest rigid set whose fit explains its readings
    /// (χ²_{2k−3}(p_gate)) and lies inside the prior's χ²₃(p_new) gate replaces the
    /// decisions when no other set of its size does and it pairs more readings than they
    /// do. Its readings paired otherwise are discarded.
    fn constellation(
        &self,
        scan: &[Observation],
        candidates: &[Vec<Candidate>],
        correlations: &impl Correlations,
        decisions: Vec<Decision>,
    ) -> Vec<Decision> {
        if !far_off(&decisions) {
            return decisions;
        }
        let paired = decisions
            .iter()
            .filter(|d| matches!(d, Decision::Landmark(_)))
            .count();
        let gates = self
            .constellation_gates
            .get_or_init(|| ConstellationGates::new(&self.options));
        let new_gate = self.options.new_landmark_gate();
        let origin = Pose2::default();
        let pairs: Vec<Vec<Pair>> = candidates
            .iter()
            .enumerate()
            .filter(|(m, _)| !self.directionless(&scan[*m]))
            .map(|(m, cs)| {
                let z = scan[m].z();
                let point = self.sensor.inverse(&origin, &z);
                let (_, g_z) = self.sensor.inverse_jacobians(&origin, &z);
                let point_cov = g_z * self.noise * g_z.transpose();
                cs.iter()
                    .filter(|c| c.d2 <= new_gate)
                    .map(|c| Pair {
                        reading: m,
                        landmark: c.landmark,
                        point,
                        point_cov,
                        mean: correlations.landmark_mean(c.landmark),
                        cov: correlations.landmark_cov(c.landmark),
                    })
                    .collect::<Vec<_>>()
            })
            .filter(|ps| !ps.is_empty())
            .collect();
        let prior = correlations.pose();
        let explains = |set: &[Pair]| {
            let x = rigid_fit(set);
            fit_residual(set, &x) <= gates.residual(set.len())
                && inside_prior(&x, &prior, gates.pose)
        };
        let budget = self.options.jcbb_max_nodes;
        let set = match unique_rigid_set(&pairs, gates.distance, budget, explains) {
            Some(set) if set.len() > paired => set,
            _ => return decisions,
        };
        self.counters.constellation_matches.fetch_add(1, Relaxed);
        let mut out: Vec<Decision> = decisions
            .into_iter()
            .map(|d| match d {
                Decision::Landmark(_) => Decision::Discard,
                d => d,
            })
            .collect();
        for p in &set {
            out[p.reading] = Decision::Landmark(p.landmark);
        }
        out
    }

    /// JCBB over the readings with a gated candidate; the others, and those it leaves
    /// unpaired, are new or discarded by the same band as [`maximum_likelihood`].
    fn jcbb(
        &self,
        candidates: &[Vec<Candidate>],
        correlations: &impl Correlations,
    ) -> Vec<Decision> {
        let gate = self.options.gate();
        let mut readings = Vec::new();
        let mut pairings: Vec<Vec<Pairing>> = Vec::new();
        for (m, cs) in candidates.iter().enumerate() {
            let mut gated: Vec<&Candidate> = cs.iter().filter(|c| c.d2 <= gate).collect();
            if gated.is_empty() {
                continue;
            }
            gated.sort_by(|a, b| a.more_likely(b).then(a.landmark.cmp(&b.landmark)));
            readings.push(m);
            pairings.push(
                gated
                    .into_iter()
                    .map(|c| {
                        let (nu, s) = c.innovation;
                        Pairing::new(c.landmark, nu, s, correlations, |x, f| {
                            self.sensor.jacobians(x, f)
                        })
                    })
                    .collect(),
            );
        }
        if readings.len() > JCBB_MAX_READINGS {
            self.counters.jcbb_fallbacks.fetch_add(1, Relaxed);
            return maximum_likelihood(&self.options, candidates);
        }
        let found = joint_compatibility(
            &pairings,
            correlations,
            self.joint_gates.get_or_init(|| {
                (1..=JCBB_MAX_READINGS)
                    .map(|k| chi2_quantile(2 * k, self.options.gate_probability))
                    .collect()
            }),
            self.options.jcbb_max_nodes,
        );
        let c = &self.counters;
        c.jcbb_scans.fetch_add(1, Relaxed);
        c.jcbb_nodes.fetch_add(found.nodes, Relaxed);
        c.jcbb_budget_exhausted
            .fetch_add(u64::from(found.exhausted), Relaxed);
        let mut paired = vec![None; candidates.len()];
        for ((m, choice), ps) in readings.iter().zip(&found.pairing).zip(&pairings) {
            paired[*m] = choice.map(|k| ps[k].landmark);
        }
        decisions(&self.options, paired, candidates)
    }

    /// [`Frontend::search`] then [`Frontend::propose`], from the pose belief of
    /// `correlations`.
    pub fn propose_from_belief(
        &self,
        scan: &[Observation],
        truth: &impl TruthIndex,
        correlations: &impl Correlations,
        max_landmark_trace: f64,
        near: impl Fn(&Vector2<f64>, f64) -> Vec<usize>,
        innovation: impl FnMut(usize, &Vector2<f64>) -> Result<Innovation>,
    ) -> Result<Proposed> {
        let (x, p_x) = correlations.pose();
        let near = self.search(scan, &x, &p_x, max_landmark_trace, near);
        self.propose(scan, truth, &near, correlations, innovation)
    }

    /// Both steps, from the pose belief of `correlations`: [`Frontend::propose_from_belief`],
    /// then the match where the `constellation` option says (as [`Frontend::decide`]).
    pub fn associate(
        &self,
        scan: &[Observation],
        truth: &impl TruthIndex,
        correlations: &impl Correlations,
        max_landmark_trace: f64,
        near: impl Fn(&Vector2<f64>, f64) -> Vec<usize>,
        innovation: impl FnMut(usize, &Vector2<f64>) -> Result<Innovation>,
    ) -> Result<Vec<Decision>> {
        let proposed = self.propose_from_belief(
            scan,
            truth,
            correlations,
            max_landmark_trace,
            near,
            innovation,
        )?;
        Ok(self.settle_by_option(proposed, scan, correlations))
    }

    /// Records that reading `obs` started landmark `id` (with known correspondences, the
    /// landmark of its true id from now on).
    pub fn started(&self, truth: &mut impl TruthIndex, obs: &Observation, id: usize) {
        if let (true, Some(t)) = (self.known_correspondences(), obs.landmark) {
            truth.record(t, id);
        }
    }

    /// The landmarks among `landmarks` (id, mean, covariance, track: every landmark in
    /// reach, seen or not) that the sensor at x ~ N(x, P_x) should have seen (predicted in
    /// view, not hidden behind a nearer one of them: [`RangeBearing::hidden`]) and this
    /// scan did not (`seen(id)` false), the tentative ones only unless the policy removes
    /// confirmed landmarks too, each with its probability of being in view: each is to
    /// record a miss ([`Track::missed`]) and go if that says so. None with known
    /// correspondences, where every landmark is real.
    pub fn unseen_in_view(
        &self,
        policy: &TrackPolicy,
        x: &Pose2,
        p_x: &Matrix3<f64>,
        landmarks: impl IntoIterator<Item = (usize, Vector2<f64>, Matrix2<f64>, Track)>,
        seen: impl Fn(usize) -> bool,
    ) -> Vec<(usize, f64)> {
        if self.known_correspondences() {
            return Vec::new();
        }
        if self.sensor.landmark_radius == 0.0 {
            return self.missed_among(policy, x, p_x, landmarks, seen, |_| false);
        }
        // The occlusion test needs every landmark's shadow: cast only once a landmark to
        // record a miss for is found (most scans have none), then shared by all of them.
        let landmarks: Vec<_> = landmarks.into_iter().collect();
        let mut shadows = None;
        let hidden = |z: &Vector2<f64>| {
            let shadows = shadows.get_or_insert_with(|| {
                let scene: Vec<_> = landmarks
                    .iter()
                    .map(|(_, mean, _, _)| self.sensor.expected(x, mean))
                    .collect();
                self.sensor.shadows(&scene)
            });
            self.sensor.hidden_by(shadows, z)
        };
        self.missed_among(policy, x, p_x, landmarks.iter().copied(), seen, hidden)
    }

    /// [`Frontend::unseen_in_view`] with the occlusion test `hidden` on a predicted reading.
    fn missed_among(
        &self,
        policy: &TrackPolicy,
        x: &Pose2,
        p_x: &Matrix3<f64>,
        landmarks: impl IntoIterator<Item = (usize, Vector2<f64>, Matrix2<f64>, Track)>,
        seen: impl Fn(usize) -> bool,
        mut hidden: impl FnMut(&Vector2<f64>) -> bool,
    ) -> Vec<(usize, f64)> {
        landmarks
            .into_iter()
            .filter(|(id, _, _, track)| {
                !seen(*id) && (policy.removes_confirmed() || !track.confirmed(policy, false))
            })
            .filter_map(|(id, mean, cov, _)| {
                let z = self.sensor.expected(x, &mean);
                if !self.sensor.in_view(&z) || hidden(&z) {
                    return None;
                }
                let in_view = match policy.removes_confirmed() {
                    false => 1.0, // counts: not used
                    true => {
                        let (h_x, h_f) = self.sensor.jacobians(x, &mean);
                        let s = h_x * p_x * h_x.transpose() + h_f * cov * h_f.transpose();
                        self.sensor.probability_in_view(&z, &s)
                    }
                };
                Some((id, in_view))
            })
            .collect()
    }
}
