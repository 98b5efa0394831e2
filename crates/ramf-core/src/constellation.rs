//! A scan matched to the map as a rigid constellation (the pairwise constraint of Bailey's
//! combined constraint data association, PhD thesis, Sydney 2002): for when the predicted
//! pose is so far off that the true landmarks lie outside the individual gate.
//!
//! Candidates are the pairings inside the new-landmark gate. A set of pairings is rigid
//! when every two of them, m → a and n → b, keep the distance between their readings
//! (as points in the robot frame, g(0, z): pose-free) equal to the distance between their
//! landmarks: (d_z − d_f)² ≤ χ²₁(p) σ², σ² from the readings' Cartesian covariances and
//! the landmarks' own. A rigid set of at least three pairings fixes the pose by a
//! least-squares rigid fit (Umeyama 1991, in 2D), which must explain the readings (its
//! whitened residual within χ²_{2k−3}(p): pairwise distances alone do not tell a
//! constellation from its mirror image); the largest set whose fitted pose lies inside
//! the prior's χ²₃(p_new) gate is taken if no other set of its size does.

use crate::geometry::{rotation, Pose2};
use nalgebra::{Matrix2, Matrix3, Vector2};

/// One candidate pairing: reading m (its point in the robot frame, g(0, z), and covariance
/// G_z R G_zᵀ) with landmark `landmark` (mean, covariance).
#[derive(Debug, Clone, Copy)]
pub struct Pair {
    pub reading: usize,
    pub landmark: usize,
    pub point: Vector2<f64>,
    pub point_cov: Matrix2<f64>,
    pub mean: Vector2<f64>,
    pub cov: Matrix2<f64>,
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

/// The fewest pairings a constellation may have: two readings fix a pose exactly, so only a
/// third tests it.
pub const MIN_PAIRINGS: usize = 3;

/// The largest rigid set among `pairs` (grouped by reading, in reading order), at most one
/// pairing per reading and per landmark, with at least [`MIN_PAIRINGS`] and accepted by
/// `accept` (the front end's: its fit explains the readings and lies inside the prior's
/// gate) — if it is the only accepted set of its size. None when two are (an ambiguous
/// constellation: which one the scan sees, the readings cannot tell) or none is.
/// `budget` bounds the nodes; a search it cuts judges uniqueness on the sets it saw.
pub fn unique_rigid_set(
    pairs: &[Vec<Pair>],
    gate: f64,
    budget: u64,
    accept: impl Fn(&[Pair]) -> bool,
) -> Option<Vec<Pair>> {
    struct Search<'a, F> {
        pairs: &'a [Vec<Pair>],
        gate: f64,
        budget: u64,
        accept: F,
        nodes: u64,
        chosen: Vec<Pair>,
        best: Vec<Pair>,
        /// Accepted sets of the best one's size.
        ties: usize,
    }
    impl<F: Fn(&[Pair]) -> bool> Search<'_, F> {
        fn visit(&mut self, level: usize) {
            self.nodes += 1;
            let n = self.chosen.len();
            if level == self.pairs.len() {
                if n >= MIN_PAIRINGS && n >= self.best.len() && (self.accept)(&self.chosen) {
                    if n > self.best.len() {
                        (self.best, self.ties) = (self.chosen.clone(), 0);
                    }
                    self.ties += 1;
                }
                return;
            }
            if n + self.pairs.len() - level < self.best.len().max(MIN_PAIRINGS)
                || self.nodes > self.budget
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
                    self.visit(level + 1);
                    self.chosen.pop();
                }
            }
            self.visit(level + 1);
        }
    }
    let mut search = Search {
        pairs,
        gate,
        budget,
        accept,
        nodes: 0,
        chosen: Vec::new(),
        best: Vec::new(),
        ties: 0,
    };
    search.visit(0);
    (search.ties == 1).then_some(search.best)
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

/// The whitened residual of fit `x`, Σ rᵢᵀ Sᵢ⁻¹ rᵢ with rᵢ = x ⊕ pᵢ − fᵢ and Sᵢ = R Σ_p Rᵀ +
/// Σ_f: χ² with 2k − 3 degrees of freedom for a right pairing of k readings (the fit takes
/// three), large for a mirrored one, which keeps every pairwise distance.
pub fn fit_residual(pairs: &[Pair], x: &Pose2) -> f64 {
    let r = rotation(x.theta);
    pairs
        .iter()
        .map(|p| {
            let e = x.transform_point(&p.point) - p.mean;
            let s = r * p.point_cov * r.transpose() + p.cov;
            s.try_inverse()
                .map_or(f64::INFINITY, |inv| (e.transpose() * inv * e)[0])
        })
        .sum()
}

/// Whether pose `x` lies inside the χ² gate `gate` of the prior N(x̂, P): d² = |L⁻¹ e|²
/// with P = L Lᵀ, nonnegative by construction. A P that is not positive definite (a
/// point's, or a one-step motion prior, which has no lateral spread) has no such gate and
/// passes no pose (its numerical inverse made d² negative, which passed any pose).
pub fn inside_prior(x: &Pose2, prior: &(Pose2, Matrix3<f64>), gate: f64) -> bool {
    let e = x.residual(&prior.0);
    prior.1.cholesky().is_some_and(|c| {
        let d2 = c
            .l()
            .solve_lower_triangular(&e)
            .map_or(f64::INFINITY, |y| y.norm_squared());
        d2 <= gate
    })
}
