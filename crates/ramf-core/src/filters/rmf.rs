//! RAMF's relative map (Chung & Huang §IV.C, eqs. 8-9; RAMF.md §4): a scalar Kalman
//! filter per landmark pair on their distance d_ij, which no pose error touches.
//!
//! From one scan, observations m, n of landmarks i, j: p = r (cos b, sin b) in the sensor
//! frame, d = ‖p_m - p_n‖, σ² = J blockdiag(R_m, R_n) Jᵀ with J = ∂d/∂(r_m, b_m, r_n, b_n).
//! A new pair starts at (d, σ²); else K = P / (P + σ²), d_ij ← d_ij + K (d - d_ij),
//! P ← (1 - K) P. Pairs are stored sparsely, keyed (i < j).

use super::scan_fusion::ScanPoint;
use super::Paired;
use crate::geometry::Pose2;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::collections::{BTreeMap, HashMap};

/// One pair's distance estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distance {
    /// d_ij \[m\].
    pub mean: f64,
    /// P_ij \[m²\].
    pub var: f64,
    /// Scans that measured it.
    pub count: u32,
}

/// The distance between two readings (z, R) of one scan and its variance (eqs. 8-9).
pub fn scan_distance(
    (z_m, r_m): (&Vector2<f64>, &Matrix2<f64>),
    (z_n, r_n): (&Vector2<f64>, &Matrix2<f64>),
) -> (f64, f64) {
    let (sm, cm) = z_m[1].sin_cos();
    let (sn, cn) = z_n[1].sin_cos();
    let e = z_m[0] * Vector2::new(cm, sm) - z_n[0] * Vector2::new(cn, sn);
    let d = e.norm();
    let u = e / d.max(f64::MIN_POSITIVE);
    // ∂d/∂p_m = uᵀ, ∂p_m/∂(r, b) = [(cos b, sin b) (-r sin b, r cos b)]; p_n with a minus.
    let j_m = Vector2::new(
        u.dot(&Vector2::new(cm, sm)),
        u.dot(&Vector2::new(-z_m[0] * sm, z_m[0] * cm)),
    );
    let j_n = -Vector2::new(
        u.dot(&Vector2::new(cn, sn)),
        u.dot(&Vector2::new(-z_n[0] * sn, z_n[0] * cn)),
    );
    (
        d,
        (j_m.transpose() * r_m * j_m)[0] + (j_n.transpose() * r_n * j_n)[0],
    )
}

/// A reading as a point in the sensor frame, p = r (cos b, sin b), and its covariance
/// G R Gᵀ with G = ∂p/∂(r, b).
pub fn scan_point(z: &Vector2<f64>, r: &Matrix2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
    let (sn, cs) = z[1].sin_cos();
    let g = Matrix2::new(cs, -z[0] * sn, sn, z[0] * cs);
    (z[0] * Vector2::new(cs, sn), g * r * g.transpose())
}

/// Each step's odometry covariance gets this fraction of its own translation and rotation
/// variance added, as the smoothing reference does (`ramf.smoothing.REGULARIZER`): a model
/// with two noise channels (paper step, unicycle) leaves one step's covariance singular.
pub const ODOMETRY_REGULARIZER: f64 = 1e-3;

/// The odometry between two scans: the later scan's sensor pose in the frame of the
/// earlier one, and its covariance in (x, y, θ), composed step by step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Link {
    pub delta: Pose2,
    pub cov: Matrix3<f64>,
}

impl Link {
    /// One step's odometry Δ with covariance Q, regularized by [`ODOMETRY_REGULARIZER`].
    pub fn step(delta: Pose2, q: &Matrix3<f64>) -> Self {
        let translation = q[(0, 0)] + q[(1, 1)];
        let floor = Matrix3::from_diagonal(&Vector3::new(translation, translation, q[(2, 2)]))
            * ODOMETRY_REGULARIZER
            + Matrix3::identity() * 1e-12;
        Self {
            delta,
            cov: q + floor,
        }
    }

    /// The odometry over this link and then `next`: Δ ⊕ Δ', J_a Σ J_aᵀ + J_b Σ' J_bᵀ.
    pub fn then(&self, next: &Link) -> Link {
        let (j_a, j_b) = self.delta.compose_jacobians(&next.delta);
        Link {
            delta: self.delta.compose(&next.delta),
            cov: j_a * self.cov * j_a.transpose() + j_b * next.cov * j_b.transpose(),
        }
    }
}

/// The odometry chain between the kept scans (`fusion_model = "scans_odometry"`): scan i's
/// link from scan i − 1 (the first scan's is unused), the filter's sensor pose at each scan
/// (where Gauss-Newton starts), and the odometry since the last scan.
#[derive(Debug, Clone, Default)]
pub struct Chain {
    pub links: Vec<Link>,
    pub starts: Vec<Pose2>,
    pending: Link,
}

/// The relative map: every measured pair's distance and, when asked to keep them, the
/// scans of two or more landmarks whole (for [`super::scan_fusion`]): the newest
/// `scans_per_landmark` scans of each landmark, so memory and fusion cost stay bounded on
/// a long run. Chained by the odometry, it keeps every scan of one reading or more, each
/// linked to the one before.
#[derive(Debug, Clone, Default)]
pub struct RelativeMap {
    pub pairs: BTreeMap<(usize, usize), Distance>,
    /// The kept scans, oldest first; `ScanPoint::landmark` is the landmark's id.
    pub scans: Vec<Vec<ScanPoint>>,
    /// The odometry between the kept scans, when kept.
    pub chain: Option<Chain>,
    /// Scans kept per landmark; 0 keeps none.
    scans_per_landmark: usize,
    /// Readings in `scans`, and that count after the last pruning.
    readings: usize,
    pruned_at: usize,
}

impl RelativeMap {
    /// An empty relative map keeping the newest `scans_per_landmark` scans of each
    /// landmark whole (0: distances only).
    pub fn new(scans_per_landmark: usize) -> Self {
        Self {
            scans_per_landmark,
            ..Self::default()
        }
    }

    /// The same, its scans chained by the odometry between them.
    pub fn chained(scans_per_landmark: usize) -> Self {
        Self {
            chain: Some(Chain::default()),
            ..Self::new(scans_per_landmark)
        }
    }

    /// One step of odometry (chained maps only; otherwise nothing).
    pub fn advance(&mut self, step: &Link) {
        if let Some(chain) = &mut self.chain {
            chain.pending = chain.pending.then(step);
        }
    }

    /// The fewest readings a kept scan holds: chained, one (the odometry places it);
    /// otherwise two (a shape).
    fn shortest_scan(&self) -> usize {
        if self.chain.is_some() {
            1
        } else {
            2
        }
    }

    /// Keeps the scans flagged in `keep`; a dropped scan's link is composed into the next
    /// kept one's, or into the odometry since the last scan.
    fn retain(&mut self, keep: &[bool]) {
        if let Some(chain) = &mut self.chain {
            let mut carried: Option<Link> = None;
            let (mut links, mut starts) = (Vec::new(), Vec::new());
            for (i, &k) in keep.iter().enumerate() {
                let link = carried
                    .take()
                    .map_or(chain.links[i], |c| c.then(&chain.links[i]));
                if k {
                    links.push(link);
                    starts.push(chain.starts[i]);
                } else {
                    carried = Some(link);
                }
            }
            if let Some(c) = carried {
                chain.pending = c.then(&chain.pending);
            }
            (chain.links, chain.starts) = (links, starts);
        }
        let mut kept = keep.iter();
        self.scans
            .retain(|_| *kept.next().expect("one flag a scan"));
        self.readings = self.scans.iter().map(Vec::len).sum();
    }

    /// Drops the scans none of whose landmarks is among the newest `scans_per_landmark`
    /// scans that see it.
    fn prune(&mut self) {
        let mut newer: HashMap<usize, usize> = HashMap::new();
        let mut keep = vec![false; self.scans.len()];
        for (i, scan) in self.scans.iter().enumerate().rev() {
            if scan
                .iter()
                .any(|p| newer.get(&p.landmark).copied().unwrap_or(0) < self.scans_per_landmark)
            {
                keep[i] = true;
                for p in scan {
                    *newer.entry(p.landmark).or_default() += 1;
                }
            }
        }
        self.retain(&keep);
        self.pruned_at = self.readings;
    }

    /// Updates every pair of the scan's sightings; `pose`, the filter's estimate of the
    /// sensor's pose, is where a chained fusion starts this scan's.
    pub fn observe(&mut self, sightings: &[Paired], pose: &Pose2) {
        if self.scans_per_landmark > 0 && sightings.len() >= self.shortest_scan() {
            if let Some(chain) = &mut self.chain {
                chain.links.push(std::mem::take(&mut chain.pending));
                chain.starts.push(*pose);
            }
            self.scans.push(
                sightings
                    .iter()
                    .map(|s| {
                        let (point, cov) = scan_point(&s.z, &s.noise);
                        ScanPoint {
                            landmark: s.landmark,
                            point,
                            cov,
                        }
                    })
                    .collect(),
            );
            self.readings += sightings.len();
            // Pruning costs a pass over the scans: only when they doubled since the last.
            if self.readings > 2 * self.pruned_at.max(64) {
                self.prune();
            }
        }
        for (a, m) in sightings.iter().enumerate() {
            for n in &sightings[a + 1..] {
                let (i, j) = (m.landmark, n.landmark);
                if i == j {
                    continue;
                }
                let (d, var) = scan_distance((&m.z, &m.noise), (&n.z, &n.noise));
                let key = (i.min(j), i.max(j));
                self.pairs
                    .entry(key)
                    .and_modify(|p| {
                        let k = p.var / (p.var + var);
                        p.mean += k * (d - p.mean);
                        p.var *= 1.0 - k;
                        p.count += 1;
                    })
                    .or_insert(Distance {
                        mean: d,
                        var,
                        count: 1,
                    });
            }
        }
    }

    /// The pairs with both landmarks in `ids` (sorted ids).
    pub fn among(&self, ids: &[usize]) -> Vec<((usize, usize), Distance)> {
        self.pairs
            .iter()
            .filter(|((i, j), _)| ids.binary_search(i).is_ok() && ids.binary_search(j).is_ok())
            .map(|(k, d)| (*k, *d))
            .collect()
    }

    /// Forgets a landmark's pairs and readings.
    pub fn remove(&mut self, id: usize) {
        self.pairs.retain(|(i, j), _| *i != id && *j != id);
        for scan in &mut self.scans {
            scan.retain(|p| p.landmark != id);
        }
        let shortest = self.shortest_scan();
        let keep: Vec<bool> = self.scans.iter().map(|s| s.len() >= shortest).collect();
        self.retain(&keep);
    }
}
