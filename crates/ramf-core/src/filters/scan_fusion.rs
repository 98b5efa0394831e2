//! RAMF's fusion with a relative map that keeps each scan whole (RAMF.md §9's lever;
//! `FusionModel::Scans`): instead of per-pair distance filters, which count a reading once
//! in every pair it forms, each scan s keeps its readings as points in its sensor frame,
//! p_i = r_i (cos b_i, sin b_i) with covariance C_i = G_z R G_zᵀ. What a scan says about
//! the map — its shape, 2m - 3 numbers for m landmarks, with their joint covariance — is
//! what is left of these points once the scan's unknown pose T_s = (t_s, φ_s) is
//! marginalized. The fused map minimizes, by Gauss-Newton,
//!
//!   Σ_k ‖F_k - F̂_k‖²_{P_k⁻¹}  +  Σ_s Σ_{i ∈ s} ‖R(φ_s)ᵀ (F_i - t_s) - p_i‖²_{C_i⁻¹},
//!
//! the absolute map N(F̂_k, P_k) as the prior. Each iteration eliminates the scan poses
//! (3 × 3 blocks) by the Schur complement, leaving the landmark information matrix S,
//! sparse over landmarks seen together, for the sparse Cholesky of [`crate::sparse`]; the
//! fused covariances are the 2 × 2 diagonal blocks of S⁻¹ (its selected inverse).
//! A step that grows the objective is halved until it does not (a wrong association
//! upstream can make the full step diverge). With a gate, readings whose residual exceeds
//! the χ²₂ bound after a first solve are dropped and the solve repeated.

use super::fusion::Fused;
use crate::error::{Error, Result};
use crate::geometry::rotation;
use crate::sparse::SparseCholesky;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

/// One reading kept by the relative map: the landmark (an index into the fused
/// landmarks) and the point in the scan's sensor frame with its covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanPoint {
    pub landmark: usize,
    pub point: Vector2<f64>,
    pub cov: Matrix2<f64>,
}

/// Gauss-Newton stops when no landmark moves more than this [m].
const CONVERGED: f64 = 1e-6;
/// At most this many Gauss-Newton iterations.
const MAX_ITERATIONS: usize = 20;
/// A step that increases the objective is halved at most this many times.
const MAX_HALVINGS: usize = 10;

/// The rigid transform (t, φ) minimizing Σ w ‖R(φ) a + t - b‖² over the (a, b, w)
/// (closed form, 2D Procrustes).
pub fn rigid_fit(matches: &[(Vector2<f64>, Vector2<f64>, f64)]) -> Vector3<f64> {
    let total: f64 = matches.iter().map(|m| m.2).sum();
    let a_bar = matches.iter().map(|m| m.2 * m.0).sum::<Vector2<f64>>() / total;
    let b_bar = matches.iter().map(|m| m.2 * m.1).sum::<Vector2<f64>>() / total;
    let (mut dot, mut cross) = (0.0, 0.0);
    for (a, b, w) in matches {
        let (a, b) = (a - a_bar, b - b_bar);
        dot += w * a.dot(&b);
        cross += w * (a.x * b.y - a.y * b.x);
    }
    let phi = cross.atan2(dot);
    let t = b_bar - rotation(phi) * a_bar;
    Vector3::new(t.x, t.y, phi)
}

/// A reading's residual e = R(φ)ᵀ (F - t) - p and its Jacobians ∂e/∂F, ∂e/∂(t, φ).
fn residual(
    pose: &Vector3<f64>,
    f: &Vector2<f64>,
    p: &Vector2<f64>,
) -> (Vector2<f64>, Matrix2<f64>, Matrix2x3<f64>) {
    let (sn, cs) = pose.z.sin_cos();
    let rt = rotation(pose.z).transpose();
    let d = f - Vector2::new(pose.x, pose.y);
    let d_phi = Matrix2::new(-sn, cs, -cs, -sn) * d;
    let j_pose = Matrix2x3::new(-cs, -sn, d_phi.x, sn, -cs, d_phi.y);
    (rt * d - p, rt, j_pose)
}

/// Fuses the absolute map N(means, covs) with the scans (module docs), the prior's
/// information multiplied by `prior_weight` (1: the objective as written). `gate_chi2`:
/// the χ²₂ bound past which a reading is dropped; None keeps every reading.
pub fn fuse_scans(
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    scans: &[Vec<ScanPoint>],
    prior_weight: f64,
    gate_chi2: Option<f64>,
) -> Result<Fused> {
    let k = means.len();
    if covs.len() != k {
        return Err(Error::DimensionMismatch {
            what: "scan fusion covariances",
            expected: k,
            got: covs.len(),
        });
    }
    let prior: Vec<Matrix2<f64>> = covs
        .iter()
        .map(|c| {
            c.cholesky()
                .map(|c| c.inverse() * prior_weight)
                .ok_or(Error::NotPositiveDefinite {
                    what: "scan fusion landmark covariance",
                })
        })
        .collect::<Result<_>>()?;
    // Each reading's information C_i⁻¹.
    let mut information: Vec<Vec<Matrix2<f64>>> = Vec::with_capacity(scans.len());
    for scan in scans {
        let mut points = Vec::with_capacity(scan.len());
        for s in scan {
            if s.landmark >= k {
                return Err(Error::InvalidArgument(format!(
                    "scan fusion: landmark {} of {k}",
                    s.landmark
                )));
            }
            let w = s.cov.cholesky().ok_or(Error::NotPositiveDefinite {
                what: "scan point covariance",
            })?;
            points.push(w.inverse());
        }
        information.push(points);
    }
    let mut kept: Vec<Vec<bool>> = scans.iter().map(|s| vec![true; s.len()]).collect();
    let mut solution = gauss_newton(means, &prior, scans, &information, &kept)?;
    if let Some(bound) = gate_chi2 {
        let mut dropped = 0;
        for (s, scan) in scans.iter().enumerate() {
            let pose = solution.poses[s];
            for (i, point) in scan.iter().enumerate() {
                let Some(pose) = pose else { continue };
                let (e, _, _) = residual(&pose, &solution.means[point.landmark], &point.point);
                if (e.transpose() * information[s][i] * e)[0] > bound {
                    kept[s][i] = false;
                    dropped += 1;
                }
            }
        }
        if dropped > 0 {
            solution = gauss_newton(means, &prior, scans, &information, &kept)?;
        }
    }
    let used = kept.iter().flatten().filter(|&&x| x).count();
    let total: usize = scans.iter().map(Vec::len).sum();
    Ok(Fused {
        means: solution.means,
        covs: solution.covs,
        used,
        gated: total - used,
    })
}

struct Solution {
    means: Vec<Vector2<f64>>,
    covs: Vec<Matrix2<f64>>,
    /// Each scan's pose; None for a scan that fixes no shape (fewer than two readings).
    poses: Vec<Option<Vector3<f64>>>,
}

/// The landmark information matrix by 2 × 2 blocks (a, c), a ≤ c: summed here, so that
/// the sparse factorization gets each entry once (the Schur complement adds a block for
/// every pair of readings in a scan). Column c holds (a, block) for a ≤ c; a landmark
/// has a few dozen neighbours, so a linear search beats hashing.
struct Blocks(Vec<Vec<(usize, Matrix2<f64>)>>);

impl Blocks {
    fn new(landmarks: usize) -> Self {
        Self(vec![Vec::new(); landmarks])
    }

    /// Adds m at (a, c) (and mᵀ at (c, a)).
    fn add(&mut self, a: usize, c: usize, m: &Matrix2<f64>) {
        let (a, c, m) = if a <= c {
            (a, c, *m)
        } else {
            (c, a, m.transpose())
        };
        let column = &mut self.0[c];
        match column.iter_mut().find(|(row, _)| *row == a) {
            Some((_, block)) => *block += m,
            None => column.push((a, m)),
        }
    }

    /// The upper triangle's entries in column order (rows ascending), as the sparse
    /// factorization stores them.
    fn entries(mut self) -> Vec<(usize, usize, f64)> {
        let mut entries = Vec::new();
        for (c, column) in self.0.iter_mut().enumerate() {
            column.sort_unstable_by_key(|(a, _)| *a);
            for q in 0..2 {
                for (a, m) in column.iter() {
                    for r in 0..2 {
                        if *a < c || r <= q {
                            entries.push((2 * a + r, 2 * c + q, m[(r, q)]));
                        }
                    }
                }
            }
        }
        entries
    }
}

/// A scan pose eliminated by the Schur complement: H_ss⁻¹, g_s, and each reading's
/// landmark with its H_Fs.
type Eliminated = (Matrix3<f64>, Vector3<f64>, Vec<(usize, Matrix2x3<f64>)>);

/// The Gauss-Newton iterations over the readings marked `kept`.
fn gauss_newton(
    prior_means: &[Vector2<f64>],
    prior: &[Matrix2<f64>],
    scans: &[Vec<ScanPoint>],
    information: &[Vec<Matrix2<f64>>],
    kept: &[Vec<bool>],
) -> Result<Solution> {
    let k = prior_means.len();
    let mut means = prior_means.to_vec();
    let used: Vec<Vec<usize>> = kept
        .iter()
        .map(|s| (0..s.len()).filter(|&i| s[i]).collect())
        .collect();
    let mut poses: Vec<Option<Vector3<f64>>> = scans
        .iter()
        .zip(&used)
        .map(|(scan, u)| {
            (u.len() >= 2).then(|| {
                // Start from the pose that best maps the scan onto the prior map.
                let matches: Vec<_> = u
                    .iter()
                    .map(|&i| (scan[i].point, means[scan[i].landmark], 1.0))
                    .collect();
                rigid_fit(&matches)
            })
        })
        .collect();
    let mut iteration = 0;
    let mut factored: Option<SparseCholesky> = None;
    loop {
        iteration += 1;
        // S = H_FF - Σ_s H_Fs H_ss⁻¹ H_sF and b = -g_F + Σ_s H_Fs H_ss⁻¹ g_s.
        let mut blocks = Blocks::new(k);
        let mut b = vec![0.0; 2 * k];
        // The objective at the linearization point, summed as [`objective`] sums it.
        let mut current = 0.0;
        for l in 0..k {
            blocks.add(l, l, &prior[l]);
            let d = means[l] - prior_means[l];
            current += (d.transpose() * prior[l] * d)[0];
            let g = prior[l] * d;
            b[2 * l] -= g.x;
            b[2 * l + 1] -= g.y;
        }
        // Per scan: H_ss⁻¹, and for each reading H_Fs (2 × 3) and its landmark.
        let mut eliminated: Vec<Option<Eliminated>> = Vec::with_capacity(scans.len());
        for (si, ((scan, u), pose)) in scans.iter().zip(&used).zip(&poses).enumerate() {
            let Some(pose) = pose else {
                eliminated.push(None);
                continue;
            };
            let mut h_ss = Matrix3::zeros();
            let mut g_s = Vector3::zeros();
            let mut coupling = Vec::with_capacity(u.len());
            for &i in u {
                let s = &scan[i];
                let lambda = information[si][i];
                let (e, j_f, j_s) = residual(pose, &means[s.landmark], &s.point);
                current += (e.transpose() * lambda * e)[0];
                let l = s.landmark;
                blocks.add(l, l, &(j_f.transpose() * lambda * j_f));
                let g = j_f.transpose() * lambda * e;
                b[2 * l] -= g.x;
                b[2 * l + 1] -= g.y;
                h_ss += j_s.transpose() * lambda * j_s;
                g_s += j_s.transpose() * lambda * e;
                coupling.push((l, j_f.transpose() * lambda * j_s));
            }
            let Some(h_inv) = h_ss.cholesky().map(|c| c.inverse()) else {
                eliminated.push(None);
                continue;
            };
            for &(a, h_as) in &coupling {
                let g = h_as * h_inv * g_s;
                b[2 * a] += g.x;
                b[2 * a + 1] += g.y;
                let left = h_as * h_inv;
                for &(c, h_cs) in &coupling {
                    // Each unordered pair of readings once (a reading's own block too).
                    if a <= c {
                        let block = -(left * h_cs.transpose());
                        blocks.add(a, c, &block);
                    }
                }
            }
            eliminated.push(Some((h_inv, g_s, coupling)));
        }
        const WHAT: &str = "scan fusion information";
        // The pattern stays from one iteration to the next: keep the ordering and symbolic
        // factorization.
        let s = match factored.as_mut() {
            Some(s) => {
                s.refactor(blocks.entries(), WHAT)?;
                s
            }
            None => factored.insert(SparseCholesky::new(2 * k, blocks.entries(), WHAT)?),
        };
        let mut step = b;
        s.solve(&mut step);
        let delta_f: Vec<Vector2<f64>> = (0..k)
            .map(|l| Vector2::new(step[2 * l], step[2 * l + 1]))
            .collect();
        let delta_poses: Vec<Option<Vector3<f64>>> = poses
            .iter()
            .zip(&eliminated)
            .map(|(pose, e)| match (pose, e) {
                // δT_s = -H_ss⁻¹ (g_s + H_sF δF).
                (Some(_), Some((h_inv, g_s, coupling))) => {
                    let mut rhs = *g_s;
                    for &(l, h_ls) in coupling {
                        rhs += h_ls.transpose() * delta_f[l];
                    }
                    Some(-(h_inv * rhs))
                }
                _ => None,
            })
            .collect();
        // Step control: the Gauss-Newton step, halved until the objective does not grow (a
        // wrong association upstream can make the full step diverge); none: converged.
        let objective_at = |means: &[Vector2<f64>], poses: &[Option<Vector3<f64>>]| {
            objective(prior_means, prior, scans, information, &used, means, poses)
        };
        let mut scale = 1.0;
        let mut accepted = None;
        for _ in 0..=MAX_HALVINGS {
            let trial_means: Vec<Vector2<f64>> = means
                .iter()
                .zip(&delta_f)
                .map(|(m, d)| m + d * scale)
                .collect();
            let trial_poses: Vec<Option<Vector3<f64>>> = poses
                .iter()
                .zip(&delta_poses)
                .map(|(p, d)| p.map(|p| p + d.map_or(Vector3::zeros(), |d| d * scale)))
                .collect();
            if objective_at(&trial_means, &trial_poses) <= current {
                accepted = Some((trial_means, trial_poses));
                break;
            }
            scale *= 0.5;
        }
        let largest = match accepted {
            Some((m, p)) => {
                (means, poses) = (m, p);
                delta_f.iter().map(|d| d.amax()).fold(0.0, f64::max) * scale
            }
            None => 0.0,
        };
        if largest < CONVERGED || iteration == MAX_ITERATIONS {
            let z = s.selected_inverse();
            let covs = (0..k)
                .map(|l| {
                    Matrix2::from_fn(|r, c| {
                        z.get(2 * l + r, 2 * l + c)
                            .expect("a diagonal block lies on the factor's pattern")
                    })
                })
                .collect();
            return Ok(Solution { means, covs, poses });
        }
    }
}

/// The objective of the module docs at (means, poses), over the readings `used`.
#[allow(clippy::too_many_arguments)]
fn objective(
    prior_means: &[Vector2<f64>],
    prior: &[Matrix2<f64>],
    scans: &[Vec<ScanPoint>],
    information: &[Vec<Matrix2<f64>>],
    used: &[Vec<usize>],
    means: &[Vector2<f64>],
    poses: &[Option<Vector3<f64>>],
) -> f64 {
    let mut total = 0.0;
    for ((m, m0), lambda) in means.iter().zip(prior_means).zip(prior) {
        let d = m - m0;
        total += (d.transpose() * lambda * d)[0];
    }
    for (si, (scan, u)) in scans.iter().zip(used).enumerate() {
        let Some(pose) = poses[si] else { continue };
        for &i in u {
            let (e, _, _) = residual(&pose, &means[scan[i].landmark], &scan[i].point);
            total += (e.transpose() * information[si][i] * e)[0];
        }
    }
    total
}

/// Prior weight that only fixes the gauge. The prior pulls the shape by about this weight
/// × (prior information / scan information) × the prior's distortion: 1e-3 × (0.04 m² /
/// 4 m²) × 1 m ≈ 1e-5 m in the paper's runs, far below the readings' noise; smaller
/// weights (1e-6 was tried) leave the gauge directions' information at the round-off of
/// the Schur complement, and the factorization then fails on real data (MR.CLAM).
const GAUGE_WEIGHT: f64 = 1e-3;

/// The map's shape from the scans alone, placed where the absolute map puts it: the
/// absolute map's readings are the scans' readings again, so as a prior it would count
/// each twice (measured: it pulls the shape toward the absolute map's errors). The shape
/// is [`fuse_scans`] under a gauge-fixing prior; the rigid motion is the Procrustes fit
/// onto the absolute means weighted by 1 / tr P_k; the covariances stay the absolute map's
/// (they hold the pose uncertainty that placed the map, which the shape does not remove).
pub fn shape_fusion(
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    scans: &[Vec<ScanPoint>],
    gate_chi2: Option<f64>,
) -> Result<Fused> {
    let shape = fuse_scans(means, covs, scans, GAUGE_WEIGHT, gate_chi2)?;
    let matches: Vec<_> = shape
        .means
        .iter()
        .zip(means)
        .zip(covs)
        .map(|((a, b), c)| (*a, *b, 1.0 / c.trace()))
        .collect();
    let fit = rigid_fit(&matches);
    let turn = rotation(fit.z);
    let translation = Vector2::new(fit.x, fit.y);
    Ok(Fused {
        means: shape.means.iter().map(|m| turn * m + translation).collect(),
        covs: covs.to_vec(),
        ..shape
    })
}
