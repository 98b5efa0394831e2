//! RAMF's relative map (Chung & Huang §IV.C, eqs. 8-9; RAMF.md §4): a scalar Kalman
//! filter per landmark pair on their distance d_ij, which no pose error touches.
//!
//! From one scan, observations m, n of landmarks i, j: p = r (cos b, sin b) in the sensor
//! frame, d = ‖p_m - p_n‖, σ² = J blockdiag(R, R) Jᵀ with J = ∂d/∂(r_m, b_m, r_n, b_n).
//! A new pair starts at (d, σ²); else K = P / (P + σ²), d_ij ← d_ij + K (d - d_ij),
//! P ← (1 - K) P. Pairs are stored sparsely, keyed (i < j).

use nalgebra::{Matrix2, Vector2};
use std::collections::BTreeMap;

/// One pair's distance estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distance {
    /// d_ij [m].
    pub mean: f64,
    /// P_ij [m²].
    pub var: f64,
    /// Scans that measured it.
    pub count: u32,
}

/// The distance between two readings of one scan and its variance (eqs. 8-9).
pub fn scan_distance(z_m: &Vector2<f64>, z_n: &Vector2<f64>, r: &Matrix2<f64>) -> (f64, f64) {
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
        (j_m.transpose() * r * j_m)[0] + (j_n.transpose() * r * j_n)[0],
    )
}

/// The relative map: every measured pair's distance.
#[derive(Debug, Clone, Default)]
pub struct RelativeMap {
    pub pairs: BTreeMap<(usize, usize), Distance>,
}

impl RelativeMap {
    /// Updates every pair of the scan's sightings (landmark id, z).
    pub fn observe(&mut self, sightings: &[(usize, Vector2<f64>)], r: &Matrix2<f64>) {
        for (a, (i, z_i)) in sightings.iter().enumerate() {
            for (j, z_j) in &sightings[a + 1..] {
                if i == j {
                    continue;
                }
                let (d, var) = scan_distance(z_i, z_j, r);
                let key = (*i.min(j), *i.max(j));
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

    /// Forgets a landmark's pairs.
    pub fn remove(&mut self, id: usize) {
        self.pairs.retain(|(i, j), _| *i != id && *j != id);
    }
}
