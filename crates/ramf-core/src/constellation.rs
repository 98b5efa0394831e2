//! A scan matched to the map as a rigid constellation (the pairwise constraint of Bailey's
//! combined constraint data association, PhD thesis, Sydney 2002): for when the predicted
//! pose is so far off that the true landmarks lie outside the individual gate.
//!
//! Candidates are the pairings inside the new-landmark gate. A set of pairings is rigid
//! when every two of them, m → a and n → b, keep the distance between their readings
//! (as points in the robot frame, g(0, z): pose-free) equal to the distance between their
//! landmarks: (d_z − d_f)² ≤ χ²₁(p) σ², σ² from the readings' Cartesian covariances and
//! the landmarks' own. The largest rigid set (ties: the smallest Σ d²) of at least three
//! pairings fixes the pose by a least-squares rigid fit (Umeyama 1991, in 2D), and is
//! taken when that pose lies inside the prior's χ²₃(p_new) gate.

use crate::geometry::{rotation, Pose2};
use nalgebra::{Matrix2, Matrix3, Vector2};

/// One candidate pairing: reading m (its point in the robot frame, g(0, z), and covariance
/// G_z R G_zᵀ) with landmark `landmark` (mean, covariance), scored d² against the
/// predicted pose.
#[derive(Debug, Clone, Copy)]
pub struct Pair {
    pub reading: usize,
    pub landmark: usize,
    pub point: Vector2<f64>,
    pub point_cov: Matrix2<f64>,
    pub mean: Vector2<f64>,
    pub cov: Matrix2<f64>,
    pub d2: f64,
}

impl Pair {
    fn rigid_with(&self, other: &Pair, gate: f64) -> bool {
        let (dz, df) = (self.point - other.point, self.mean - other.mean);
        let (lz, lf) = (dz.norm(), df.norm());
        if lz == 0.0 || lf == 0.0 {
            return false;
        }
        let (uz, uf) = (dz / lz, df / lf);
        let var = (uz.transpose() * (self.point_cov + other.point_cov) * uz)[0]
            + (uf.transpose() * (self.cov + other.cov) * uf)[0];
        (lz - lf).powi(2) <= gate * var
    }
}

/// The largest rigid set among `pairs` (grouped by reading, in reading order), at most one
/// pairing per reading and per landmark; `budget` bounds the nodes.
pub fn largest_rigid_set(pairs: &[Vec<Pair>], gate: f64, budget: u64) -> Vec<Pair> {
    struct Search<'a> {
        pairs: &'a [Vec<Pair>],
        gate: f64,
        budget: u64,
        nodes: u64,
        chosen: Vec<Pair>,
        best: (Vec<Pair>, f64),
    }
    impl Search<'_> {
        fn visit(&mut self, level: usize, d2: f64) {
            self.nodes += 1;
            let (best, best_d2) = &self.best;
            if level == self.pairs.len() {
                let n = self.chosen.len();
                if n > best.len() || (n == best.len() && d2 < *best_d2) {
                    self.best = (self.chosen.clone(), d2);
                }
                return;
            }
            if self.chosen.len() + self.pairs.len() - level < best.len() || self.nodes > self.budget
            {
                return;
            }
            for p in &self.pairs[level] {
                let fits = self
                    .chosen
                    .iter()
                    .all(|q| q.landmark != p.landmark && q.rigid_with(p, self.gate));
                if fits {
                    self.chosen.push(*p);
                    self.visit(level + 1, d2 + p.d2);
                    self.chosen.pop();
                }
            }
            self.visit(level + 1, d2);
        }
    }
    let mut search = Search {
        pairs,
        gate,
        budget,
        nodes: 0,
        chosen: Vec::new(),
        best: (Vec::new(), f64::INFINITY),
    };
    search.visit(0, 0.0);
    search.best.0
}

/// The pose x minimizing Σ |x ⊕ p_i − f_i|² over the pairs (closed form).
pub fn rigid_fit(pairs: &[Pair]) -> Pose2 {
    let n = pairs.len() as f64;
    let p_bar = pairs.iter().map(|p| p.point).sum::<Vector2<f64>>() / n;
    let f_bar = pairs.iter().map(|p| p.mean).sum::<Vector2<f64>>() / n;
    let (mut cross, mut dot) = (0.0, 0.0);
    for p in pairs {
        let (a, b) = (p.point - p_bar, p.mean - f_bar);
        dot += a.dot(&b);
        cross += a[0] * b[1] - a[1] * b[0];
    }
    let theta = cross.atan2(dot);
    let t = f_bar - rotation(theta) * p_bar;
    Pose2::new(t[0], t[1], theta)
}

/// Whether pose `x` lies inside the χ² gate `gate` of the prior N(x̂, P).
pub fn inside_prior(x: &Pose2, prior: &(Pose2, Matrix3<f64>), gate: f64) -> bool {
    let e = x.residual(&prior.0);
    prior
        .1
        .try_inverse()
        .is_some_and(|inv| (e.transpose() * inv * e)[0] <= gate)
}
