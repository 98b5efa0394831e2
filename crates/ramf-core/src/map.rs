//! Landmark track bookkeeping (RAMF.md §3): when a landmark enters the output map and when
//! it is removed. Two rules:
//!
//! - **counts**: confirmed after `confirm_after` sightings; a tentative landmark predicted
//!   in view but missed `drop_after` times is removed; a confirmed one stays.
//! - **evidence**: a binary Bayes filter on the landmark's existence (Thrun, Burgard & Fox,
//!   *Probabilistic Robotics* §13.11.3), in log-odds l, 0 at the reading that starts it.
//!   Each scan that predicts it in view adds ln(P_a / P_FA) if a reading was associated
//!   with it and ln((1 - q P_a) / (1 - q P_FA)) if not, where P_a = P_D · p_gate is the
//!   chance a real landmark in view is detected and its reading falls in its gate, q the
//!   probability that it is in view at all given the pose's and its own uncertainty
//!   ([`RangeBearing::probability_in_view`]), and P_FA the
//!   chance a reading not its own does: clutter of intensity λ / A_view over the gate's
//!   area π χ²₂(p_gate) r √det R at range r, or 1 - p_gate, the gate's own false-match
//!   rate, when that is larger. Confirmed at P(exists) ≥ 0.99 (l ≥ ln 99), removed at
//!   P(exists) ≤ 0.01 (l ≤ -ln 99), confirmed or not: clutter that was confirmed still
//!   goes once it is missed often enough.
//!   With a `concentration` κ the landmark's own P_a is unknown, Beta(κ P_a, κ (1 − P_a))
//!   about the sensor's and at least P_FA (a rate below clutter's is no landmark: without
//!   the bound, "there but never reported" would explain a long silence better than
//!   clutter and confirm it): l = ln ∫ Beta(P) P^h (1 − P)^m dP − h ln P_FA −
//!   m ln(1 − P_FA), the integral over [P_FA, 1] with the prior renormalized there, for h
//!   sightings after the first and m scans that should have seen it (each counted by q):
//!   the marginal likelihood of its record as a landmark against as clutter; κ → ∞ is the
//!   rule above. A real landmark the sensor rarely reports then loses little by each miss
//!   once its record shows it rare.
//!
//! Known correspondences need neither: every landmark is real.

use crate::association::AssociationOptions;
use crate::error::{at_least_one, positive, Result};
use crate::models::RangeBearing;
use statrs::function::beta::beta_reg;
use statrs::function::gamma::ln_gamma;

/// Which rule confirms and removes landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Existence {
    Counts,
    Evidence,
}

/// log(0.99 / 0.01): the log-odds of confirmation (and, negated, of removal), less a
/// rounding allowance so that ln(0.99 / 0.01) computed from p_gate = 0.99 reaches it.
const DECISIVE: f64 = 4.59511985013459 - 1e-9;

/// When landmarks are confirmed and dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPolicy {
    pub existence: Existence,
    /// (counts) Sightings (the first included) after which a landmark is permanent; 2 by
    /// default: one spurious reading never makes a landmark of the output map.
    pub confirm_after: u32,
    /// (counts) Scans in which a tentative landmark was in view but not seen before it is
    /// removed; 3 by default.
    pub drop_after: u32,
    /// (evidence) (P_a, P_FA), set by [`TrackPolicy::for_sensor`].
    evidence: (f64, f64),
    /// (evidence) κ: each landmark's P_a is Beta(κ P_a, κ (1 − P_a)) about the sensor's;
    /// None: every landmark's is the sensor's.
    pub concentration: Option<f64>,
}

impl Default for TrackPolicy {
    fn default() -> Self {
        Self {
            existence: Existence::Counts,
            confirm_after: 2,
            drop_after: 3,
            evidence: (0.99, 0.01),
            concentration: None,
        }
    }
}

impl TrackPolicy {
    /// Checks confirm_after ≥ 1, drop_after ≥ 1 and a positive concentration.
    pub fn validate(&self) -> Result<()> {
        at_least_one("confirm_after", self.confirm_after.into())?;
        at_least_one("drop_after", self.drop_after.into())?;
        match self.concentration {
            Some(k) => positive("existence_concentration", k).map(|_| ()),
            None => Ok(()),
        }
    }

    /// l of a record of `h` sightings after the first and `m` (in-view-weighted) misses
    /// under a Beta(κ P_a, κ (1 − P_a)) detection rate against clutter (module doc).
    fn beta_log_odds(&self, kappa: f64, h: f64, m: f64) -> f64 {
        let (p_a, p_fa) = self.evidence;
        let (a, b) = (kappa * p_a, kappa * (1.0 - p_a));
        // ln ∫ from P_FA to 1 of P^(x−1) (1 − P)^(y−1) dP: B(x, y) (1 − I_{P_FA}(x, y)).
        let ln_tail = |x: f64, y: f64| {
            ln_gamma(x) + ln_gamma(y) - ln_gamma(x + y) + beta_reg(y, x, 1.0 - p_fa).ln()
        };
        ln_tail(a + h, b + m) - ln_tail(a, b) - h * p_fa.ln() - m * (1.0 - p_fa).ln()
    }

    /// The policy with its evidence weights for this sensor and gate; a landmark's gate
    /// area is taken at mid-range, (r_min + r_max) / 2.
    pub fn for_sensor(mut self, sensor: &RangeBearing, association: &AssociationOptions) -> Self {
        let p_gate = association.gate_probability;
        let r = 0.5 * (sensor.min_range + sensor.max_range);
        let noise = sensor.noise_covariance(true);
        let gate_area = std::f64::consts::PI * association.gate() * r * noise.determinant().sqrt();
        let view_area =
            0.5 * sensor.field_of_view * (sensor.max_range.powi(2) - sensor.min_range.powi(2));
        let clutter = 1.0 - (-sensor.clutter_rate * gate_area / view_area).exp();
        let p_fa = clutter.max(1.0 - p_gate);
        let p_a = sensor.detection_probability * p_gate;
        self.evidence = (p_a, p_fa);
        self
    }

    /// Whether a confirmed landmark can still be removed (evidence: yes).
    pub fn removes_confirmed(&self) -> bool {
        self.existence == Existence::Evidence
    }
}

/// The sighting record of one landmark.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Track {
    pub sightings: u32,
    pub misses: u32,
    /// (evidence) Log-odds of existence.
    pub log_odds: f64,
    /// (evidence) Reached P(exists) ≥ 0.99 once: in the output map until removed.
    pub promoted: bool,
    /// (evidence with a concentration) Σ q over the scans that should have seen it.
    pub expected_misses: f64,
}

impl Track {
    /// A track just created by its first sighting.
    pub fn first_sighting() -> Self {
        Self {
            sightings: 1,
            ..Self::default()
        }
    }

    /// Whether the landmark is in the output map (always, with known correspondences).
    pub fn confirmed(&self, policy: &TrackPolicy, known_correspondences: bool) -> bool {
        known_correspondences
            || match policy.existence {
                Existence::Counts => self.sightings >= policy.confirm_after,
                Existence::Evidence => self.promoted,
            }
    }

    /// Records a sighting.
    pub fn seen(&mut self, policy: &TrackPolicy) {
        let (p_a, p_fa) = policy.evidence;
        self.sightings += 1;
        self.log_odds = match policy.concentration {
            Some(kappa) => {
                policy.beta_log_odds(kappa, self.later_sightings(), self.expected_misses)
            }
            None => self.log_odds + (p_a / p_fa).ln(),
        };
        self.promoted |= self.log_odds >= DECISIVE;
    }

    fn later_sightings(&self) -> f64 {
        f64::from(self.sightings.saturating_sub(1))
    }

    /// Records a scan in which the landmark, in view with probability `in_view`, was not
    /// seen; true if it is now to be dropped.
    pub fn missed(
        &mut self,
        policy: &TrackPolicy,
        known_correspondences: bool,
        in_view: f64,
    ) -> bool {
        if known_correspondences {
            return false;
        }
        self.misses += 1;
        match policy.existence {
            Existence::Counts => !self.confirmed(policy, false) && self.misses >= policy.drop_after,
            Existence::Evidence => {
                let (p_a, p_fa) = policy.evidence;
                self.log_odds = match policy.concentration {
                    Some(kappa) => {
                        self.expected_misses += in_view;
                        policy.beta_log_odds(kappa, self.later_sightings(), self.expected_misses)
                    }
                    None => self.log_odds + ((1.0 - in_view * p_a) / (1.0 - in_view * p_fa)).ln(),
                };
                self.log_odds <= -DECISIVE
            }
        }
    }
}
