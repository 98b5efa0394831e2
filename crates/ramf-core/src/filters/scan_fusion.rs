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
//!
//! [`chained_fusion`] adds the odometry between consecutive scans (below), for where the
//! scans alone leave the shape flexible.

use super::fusion::Fused;
use super::rmf::Link;
use crate::error::{Error, Result};
use crate::geometry::{rotation, Pose2};
use crate::sparse::SparseCholesky;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, SMatrix, SVector, Vector2, Vector3};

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
    let prior = prior_information(covs, prior_weight)?;
    let information = reading_information(scans, k)?;
    let (solution, used, gated) = solve_gated(
        scans,
        &information,
        gate_chi2,
        |kept| gauss_newton(means, &prior, scans, &information, kept),
        |solution| (&solution.means, &solution.poses),
    )?;
    Ok(Fused {
        means: solution.means,
        covs: solution.covs,
        used,
        gated,
    })
}

/// Solves over every reading, then — with a χ²₂ bound — unmarks the readings the solution
/// does not explain ([`gate`]) and solves again without them. Returns the solution, the
/// readings used and the readings gated.
fn solve_gated<S>(
    scans: &[Vec<ScanPoint>],
    information: &[Vec<Matrix2<f64>>],
    gate_chi2: Option<f64>,
    solve: impl Fn(&[Vec<bool>]) -> Result<S>,
    estimate: impl Fn(&S) -> (&[Vector2<f64>], &[Option<Vector3<f64>>]),
) -> Result<(S, usize, usize)> {
    let mut kept: Vec<Vec<bool>> = scans.iter().map(|s| vec![true; s.len()]).collect();
    let mut solution = solve(&kept)?;
    if let Some(bound) = gate_chi2 {
        let (means, poses) = estimate(&solution);
        if gate(scans, information, means, poses, bound, &mut kept) > 0 {
            solution = solve(&kept)?;
        }
    }
    let used = kept.iter().flatten().filter(|&&x| x).count();
    let total: usize = scans.iter().map(Vec::len).sum();
    Ok((solution, used, total - used))
}

/// Each landmark's prior information P_k⁻¹ × `weight`.
fn prior_information(covs: &[Matrix2<f64>], weight: f64) -> Result<Vec<Matrix2<f64>>> {
    covs.iter()
        .map(|c| {
            c.cholesky()
                .map(|c| c.inverse() * weight)
                .ok_or(Error::NotPositiveDefinite {
                    what: "scan fusion landmark covariance",
                })
        })
        .collect()
}

/// Each reading's information C_i⁻¹, its landmark checked against the `landmarks`.
fn reading_information(
    scans: &[Vec<ScanPoint>],
    landmarks: usize,
) -> Result<Vec<Vec<Matrix2<f64>>>> {
    let mut information = Vec::with_capacity(scans.len());
    for scan in scans {
        let mut points = Vec::with_capacity(scan.len());
        for s in scan {
            if s.landmark >= landmarks {
                return Err(Error::InvalidArgument(format!(
                    "scan fusion: landmark {} of {landmarks}",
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
    Ok(information)
}

/// Unmarks in `kept` the readings whose residual at (means, poses) exceeds the χ²₂ `bound`;
/// returns how many.
fn gate(
    scans: &[Vec<ScanPoint>],
    information: &[Vec<Matrix2<f64>>],
    means: &[Vector2<f64>],
    poses: &[Option<Vector3<f64>>],
    bound: f64,
    kept: &mut [Vec<bool>],
) -> usize {
    let mut dropped = 0;
    for (s, scan) in scans.iter().enumerate() {
        let Some(pose) = poses[s] else { continue };
        for (i, point) in scan.iter().enumerate() {
            let (e, _, _) = residual(&pose, &means[point.landmark], &point.point);
            if kept[s][i] && (e.transpose() * information[s][i] * e)[0] > bound {
                kept[s][i] = false;
                dropped += 1;
            }
        }
    }
    dropped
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
        let trial = |scale: f64| {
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
            (trial_means, trial_poses)
        };
        let accepted = controlled_step(current, trial, |(m, p)| objective_at(m, p));
        let largest = match accepted {
            Some(((m, p), scale, _)) => {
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

/// The step control of both solvers: the Gauss-Newton step scaled by 1, ½, ¼, … until the
/// objective at `trial(scale)` does not exceed `current` (a wrong association upstream can
/// make the full step diverge); the point, its scale and its objective, None when no scale
/// is accepted (converged).
fn controlled_step<T>(
    current: f64,
    trial: impl Fn(f64) -> T,
    objective: impl Fn(&T) -> f64,
) -> Option<(T, f64, f64)> {
    let mut scale = 1.0;
    for _ in 0..=MAX_HALVINGS {
        let point = trial(scale);
        let value = objective(&point);
        if value <= current {
            return Some((point, scale, value));
        }
        scale *= 0.5;
    }
    None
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
    Ok(Fused {
        means: placed(&shape.means, means, covs),
        covs: covs.to_vec(),
        ..shape
    })
}

/// `shape` moved rigidly onto the absolute `means` by the Procrustes fit weighted by
/// 1 / tr P_k.
fn placed(
    shape: &[Vector2<f64>],
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
) -> Vec<Vector2<f64>> {
    let matches: Vec<_> = shape
        .iter()
        .zip(means)
        .zip(covs)
        .map(|((a, b), c)| (*a, *b, 1.0 / c.trace()))
        .collect();
    let fit = rigid_fit(&matches);
    let turn = rotation(fit.z);
    let translation = Vector2::new(fit.x, fit.y);
    shape.iter().map(|m| turn * m + translation).collect()
}

// --- The scans chained by the odometry (`fusion_model = "scans_odometry"`) -------------
//
// The RAMF issue's lever (a): where the scans' shapes leave the map flexible (a 180°
// sensor: one or two readings a scan), the odometry between consecutive scans makes it
// rigid. The objective gains, for each scan s after the first,
//
//   ‖(T_{s-1}⁻¹ ⊕ T_s) ⊖ Δ_s‖²_{Σ_s⁻¹},
//
// Δ_s, Σ_s the odometry composed over the steps between them ([`Link`]); the poses are no
// longer independent, so Gauss-Newton solves for the landmarks and the poses together (one
// sparse Cholesky of the whole information matrix, landmarks first), and every scan takes
// part, one reading or none.

/// The map's shape from the chained scans (`links[s]`: scan s's odometry from scan s − 1;
/// `starts[s]`: where its pose starts), placed and its covariances kept as
/// [`shape_fusion`] does.
pub fn chained_fusion(
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    scans: &[Vec<ScanPoint>],
    links: &[Link],
    starts: &[Pose2],
    gate_chi2: Option<f64>,
) -> Result<Fused> {
    let k = means.len();
    for (what, expected, got) in [
        ("chained scan fusion covariances", k, covs.len()),
        ("chained scan fusion links", scans.len(), links.len()),
        ("chained scan fusion starts", scans.len(), starts.len()),
    ] {
        if got != expected {
            return Err(Error::DimensionMismatch {
                what,
                expected,
                got,
            });
        }
    }
    let problem = Chained {
        prior_means: means,
        prior: prior_information(covs, CHAINED_PRIOR_WEIGHT)?,
        anchor: starts.first().map(Pose2::to_vector),
        scans,
        information: reading_information(scans, k)?,
        links: links
            .iter()
            .skip(1)
            .map(|l| {
                l.cov
                    .cholesky()
                    .map(|c| (l.delta, c.inverse()))
                    .ok_or(Error::NotPositiveDefinite {
                        what: "odometry covariance",
                    })
            })
            .collect::<Result<_>>()?,
    };
    let ((solution, _), used, gated) = solve_gated(
        scans,
        &problem.information,
        gate_chi2,
        |kept| problem.solve(starts, kept),
        |(means, poses)| (means, poses),
    )?;
    Ok(Fused {
        means: placed(&solution, means, covs),
        covs: covs.to_vec(),
        used,
        gated,
    })
}

/// The landmarks and the scans' poses that solve the chained problem.
type ChainedSolution = (Vec<Vector2<f64>>, Vec<Option<Vector3<f64>>>);

/// The chained problem's data: the absolute map's (weak) prior, the readings'
/// information, each link's odometry and information (scans 1, 2, …) and the anchor.
struct Chained<'a> {
    prior_means: &'a [Vector2<f64>],
    prior: Vec<Matrix2<f64>>,
    scans: &'a [Vec<ScanPoint>],
    information: Vec<Vec<Matrix2<f64>>>,
    links: Vec<(Pose2, Matrix3<f64>)>,
    /// The first scan's start, which fixes the gauge (with [`ANCHOR_INFORMATION`]).
    anchor: Option<Vector3<f64>>,
}

/// The gauge of the chained problem: the first scan's pose held at its start by this
/// information [1/m², 1/rad²] (σ 1 mm, 1 mrad); the placement on the absolute map
/// follows anyway.
const ANCHOR_INFORMATION: f64 = 1e6;

/// The absolute map's weight in the chained problem: it only defines a landmark no kept
/// scan sees (the chain fixes the gauge, and the absolute map's readings are the scans'
/// readings again).
const CHAINED_PRIOR_WEIGHT: f64 = 1e-6;

/// Adds the block m at (row, column) of a symmetric matrix's upper triangle, as
/// [`SparseCholesky`] takes it (a diagonal block: its upper triangle only).
fn push_block<const R: usize, const C: usize>(
    entries: &mut Vec<(usize, usize, f64)>,
    row: usize,
    column: usize,
    m: &SMatrix<f64, R, C>,
) {
    for c in 0..C {
        for r in 0..R {
            if row != column || r <= c {
                entries.push((row + r, column + c, m[(r, c)]));
            }
        }
    }
}

/// b[at..] -= g.
fn subtract<const N: usize>(b: &mut [f64], at: usize, g: &SVector<f64, N>) {
    for (i, v) in g.iter().enumerate() {
        b[at + i] -= v;
    }
}

impl Chained<'_> {
    /// The odometry's share of the objective at `poses`.
    fn odometry_cost(&self, poses: &[Option<Vector3<f64>>]) -> f64 {
        self.links
            .iter()
            .enumerate()
            .map(|(i, (delta, lambda))| {
                let (a, b) = (pose_of(&poses[i]), pose_of(&poses[i + 1]));
                let e = a.between(&b).residual(delta);
                (e.transpose() * lambda * e)[0]
            })
            .sum()
    }

    fn objective(
        &self,
        used: &[Vec<usize>],
        means: &[Vector2<f64>],
        poses: &[Option<Vector3<f64>>],
    ) -> f64 {
        let anchor = match (self.anchor, poses.first()) {
            (Some(a), Some(Some(p))) => ANCHOR_INFORMATION * (p - a).norm_squared(),
            _ => 0.0,
        };
        let (prior, scans, information) = (&self.prior, self.scans, &self.information);
        objective(
            self.prior_means,
            prior,
            scans,
            information,
            used,
            means,
            poses,
        ) + self.odometry_cost(poses)
            + anchor
    }

    /// Gauss-Newton over the landmarks and poses, the readings marked `kept`, from the
    /// prior means and `starts`, with the step control of [`gauss_newton`].
    fn solve(&self, starts: &[Pose2], kept: &[Vec<bool>]) -> Result<ChainedSolution> {
        let k = self.prior_means.len();
        let pose_at = |s: usize| 2 * k + 3 * s;
        let n = pose_at(self.scans.len());
        let used: Vec<Vec<usize>> = kept
            .iter()
            .map(|s| (0..s.len()).filter(|&i| s[i]).collect())
            .collect();
        let mut means = self.prior_means.to_vec();
        let mut poses: Vec<Option<Vector3<f64>>> =
            starts.iter().map(|p| Some(p.to_vector())).collect();
        let mut factored: Option<SparseCholesky> = None;
        // The objective at the linearization point: the accepted step's from the second
        // iteration on.
        let mut current = self.objective(&used, &means, &poses);
        for iteration in 1.. {
            let mut entries = Vec::new();
            let mut b = vec![0.0; n];
            for (l, (lambda, (m, m0))) in self
                .prior
                .iter()
                .zip(means.iter().zip(self.prior_means))
                .enumerate()
            {
                push_block(&mut entries, 2 * l, 2 * l, lambda);
                subtract(&mut b, 2 * l, &(lambda * (m - m0)));
            }
            for (si, (scan, u)) in self.scans.iter().zip(&used).enumerate() {
                let pose = poses[si].expect("every chained scan has a pose");
                for &i in u {
                    let (l, lambda) = (scan[i].landmark, self.information[si][i]);
                    let (e, j_f, j_s) = residual(&pose, &means[l], &scan[i].point);
                    push_block(
                        &mut entries,
                        2 * l,
                        2 * l,
                        &(j_f.transpose() * lambda * j_f),
                    );
                    push_block(
                        &mut entries,
                        pose_at(si),
                        pose_at(si),
                        &(j_s.transpose() * lambda * j_s),
                    );
                    push_block(
                        &mut entries,
                        2 * l,
                        pose_at(si),
                        &(j_f.transpose() * lambda * j_s),
                    );
                    subtract(&mut b, 2 * l, &(j_f.transpose() * lambda * e));
                    subtract(&mut b, pose_at(si), &(j_s.transpose() * lambda * e));
                }
            }
            if let (Some(a), Some(Some(p))) = (self.anchor, poses.first()) {
                push_block(
                    &mut entries,
                    pose_at(0),
                    pose_at(0),
                    &(Matrix3::identity() * ANCHOR_INFORMATION),
                );
                subtract(&mut b, pose_at(0), &((p - a) * ANCHOR_INFORMATION));
            }
            for (i, (delta, lambda)) in self.links.iter().enumerate() {
                let (a, c) = (pose_of(&poses[i]), pose_of(&poses[i + 1]));
                let e = a.between(&c).residual(delta);
                let (j_a, j_c) = a.between_jacobians(&c);
                push_block(
                    &mut entries,
                    pose_at(i),
                    pose_at(i),
                    &(j_a.transpose() * lambda * j_a),
                );
                push_block(
                    &mut entries,
                    pose_at(i + 1),
                    pose_at(i + 1),
                    &(j_c.transpose() * lambda * j_c),
                );
                push_block(
                    &mut entries,
                    pose_at(i),
                    pose_at(i + 1),
                    &(j_a.transpose() * lambda * j_c),
                );
                subtract(&mut b, pose_at(i), &(j_a.transpose() * lambda * e));
                subtract(&mut b, pose_at(i + 1), &(j_c.transpose() * lambda * e));
            }
            const WHAT: &str = "chained scan fusion information";
            let s = match factored.as_mut() {
                Some(s) => {
                    s.refactor(entries, WHAT)?;
                    s
                }
                None => factored.insert(SparseCholesky::new(n, entries, WHAT)?),
            };
            s.solve(&mut b);
            let trial = |scale: f64| {
                let trial_means: Vec<Vector2<f64>> = (0..k)
                    .map(|l| means[l] + Vector2::new(b[2 * l], b[2 * l + 1]) * scale)
                    .collect();
                let trial_poses: Vec<Option<Vector3<f64>>> = (0..self.scans.len())
                    .map(|si| {
                        poses[si].map(|p| {
                            p + Vector3::from_column_slice(&b[pose_at(si)..pose_at(si) + 3]) * scale
                        })
                    })
                    .collect();
                (trial_means, trial_poses)
            };
            let accepted = controlled_step(current, trial, |(m, p)| self.objective(&used, m, p));
            let largest = match accepted {
                Some(((m, p), scale, value)) => {
                    (means, poses, current) = (m, p, value);
                    b[..2 * k].iter().fold(0.0, |a: f64, v| a.max(v.abs())) * scale
                }
                None => 0.0,
            };
            if largest < CONVERGED || iteration == MAX_ITERATIONS {
                break;
            }
        }
        Ok((means, poses))
    }
}

fn pose_of(p: &Option<Vector3<f64>>) -> Pose2 {
    Pose2::from_vector(&p.expect("every chained scan has a pose"))
}
