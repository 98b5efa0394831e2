//! RAMF's fusion (Chung & Huang §IV.D, eqs. 10-21; RAMF.md §6): a UKF whose state is the
//! stacked landmark means F (n = 2K) with covariance Pa, and whose measurement is the
//! relative map's distances, h(F) = (‖F_i - F_j‖) over the pairs, noise diag(Pr).
//!
//! Sigma points F, F ± columns of √((n + λ) Pa); Z_s = h(F_s); ẑ = Σ W⁽ᵐ⁾ Z_s;
//! P_zz = Σ W⁽ᶜ⁾ (Z_s - ẑ)(Z_s - ẑ)ᵀ + diag(Pr) (eq. 17 as printed omits the noise term);
//! P_Fz = Σ W⁽ᶜ⁾ (F_s - F)(Z_s - ẑ)ᵀ; K = P_Fz P_zz⁻¹; F⁺ = F + K (d - ẑ);
//! Pa⁺ = Pa - K P_zz Kᵀ (eq. 20 prints a plus; the covariance must shrink).
//!
//! [`fuse`] exploits the block-diagonal Pa: each sigma point moves one landmark, so its
//! deviation δᵢ = Z_i - Z₀ is sparse, and P_zz = A + u uᵀ with A = diag(Pr) + Σ Wᵢ δᵢδᵢᵀ
//! sparse (nonzero where two pairs share a landmark) and u = √(β - α²) m, m = ẑ - Z₀.
//! Woodbury's identity moves the solve to landmark space: with V = √W \[δᵢ\], A = R + V Vᵀ and
//! the core C = I + Vᵀ R⁻¹ V is sparse over the landmarks that share a pair (a planar-like
//! graph), factored by a supernodal sparse Cholesky under a fill-reducing ordering
//! ([`crate::sparse`]); Sherman-Morrison adds u uᵀ, and each landmark's marginal needs
//! only C⁻¹'s 4 × 4 diagonal block, which the selected inverse gives. Cost O(K^1.5),
//! memory that of C's factor.
//! [`fuse_dense`] is the literal dense form, kept as the reference.
//!
//! The paper's "threshold of K" is read as per-pair innovation gating: a pair whose
//! |d - ẑ| exceeds `gate_sigmas` √(P_zz)_pp is left out (an association error upstream).

use crate::error::{Error, Result};
use crate::linalg::symmetrize;
use crate::sparse::SparseCholesky;
use crate::unscented::UnscentedParameters;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};

/// One measured pair: indices into the fused landmarks, distance and its variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMeasurement {
    pub a: usize,
    pub b: usize,
    pub distance: f64,
    pub var: f64,
}

/// How well the pair graph fixes the landmarks' shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rigidity {
    /// Rank of the rigidity matrix (rows (F_a - F_b)ᵀ/d at a, the negative at b).
    pub rank: usize,
    /// 2K - 3: the rank of a rigid framework in the plane.
    pub needed: usize,
}

impl Rigidity {
    /// Whether distances fix the shape (up to a rigid motion).
    pub fn rigid(&self) -> bool {
        self.rank >= self.needed
    }
}

/// The fused landmarks: means and marginal covariances, with what the fusion used.
#[derive(Debug, Clone, PartialEq)]
pub struct Fused {
    pub means: Vec<Vector2<f64>>,
    pub covs: Vec<Matrix2<f64>>,
    /// Measurements fused: pairs (distance fusion) or scan readings (scan fusion).
    pub used: usize,
    /// Measurements the gate left out, counted the same way.
    pub gated: usize,
}

fn check(means: &[Vector2<f64>], covs: &[Matrix2<f64>], pairs: &[PairMeasurement]) -> Result<()> {
    if means.len() != covs.len() {
        return Err(Error::DimensionMismatch {
            what: "fusion covariances",
            expected: means.len(),
            got: covs.len(),
        });
    }
    for p in pairs {
        if p.a >= means.len() || p.b >= means.len() || p.a == p.b || p.var.is_nan() || p.var <= 0.0
        {
            return Err(Error::InvalidArgument(format!("fusion: bad pair {p:?}")));
        }
    }
    Ok(())
}

/// The rigidity of the pair graph over `landmarks` landmarks: the rank of its generic
/// rigidity matrix, by the (2, 3) pebble game (Jacobs & Hendrickson 1997) in O(K·M).
///
/// Estimated landmark positions are generic (noisy), so the generic rank is the rank of
/// the rigidity matrix at the estimates; the pebble game finds it without the O(K³)
/// eigendecomposition of the 2K-square Gram matrix.
pub fn rigidity(landmarks: usize, pairs: &[PairMeasurement]) -> Rigidity {
    let mut game = PebbleGame::new(landmarks);
    let rank = pairs.iter().filter(|p| game.insert(p.a, p.b)).count();
    Rigidity {
        rank,
        needed: (2 * landmarks).saturating_sub(3),
    }
}

/// The 2D pebble game: two pebbles a vertex; an edge is independent when four pebbles
/// can be gathered on its ends, and then takes one, directed out of the end it took it
/// from. Pebbles move against the directed edges (reversing them).
struct PebbleGame {
    pebbles: Vec<u8>,
    out: Vec<Vec<usize>>,
}

impl PebbleGame {
    fn new(vertices: usize) -> Self {
        Self {
            pebbles: vec![2; vertices],
            out: vec![Vec::new(); vertices],
        }
    }

    /// Adds the edge (u, v) if independent of those before; returns whether it was.
    fn insert(&mut self, u: usize, v: usize) -> bool {
        if u == v {
            return false;
        }
        while self.pebbles[u] + self.pebbles[v] < 4 {
            if !self.fetch(u, v) && !self.fetch(v, u) {
                return false;
            }
        }
        let from = if self.pebbles[u] > 0 { u } else { v };
        let to = if from == u { v } else { u };
        self.pebbles[from] -= 1;
        self.out[from].push(to);
        true
    }

    /// Moves a free pebble reachable from `root` (not `root`'s or `other`'s own) to
    /// `root`, reversing the path it came along. Depth-first, iterative.
    fn fetch(&mut self, root: usize, other: usize) -> bool {
        let n = self.pebbles.len();
        let mut parent = vec![usize::MAX; n];
        parent[root] = root;
        parent[other] = other;
        let mut stack = vec![root];
        let mut found = None;
        'search: while let Some(x) = stack.pop() {
            for &y in &self.out[x] {
                if parent[y] != usize::MAX {
                    continue;
                }
                parent[y] = x;
                if self.pebbles[y] > 0 {
                    found = Some(y);
                    break 'search;
                }
                stack.push(y);
            }
        }
        let Some(mut y) = found else {
            return false;
        };
        self.pebbles[y] -= 1;
        self.pebbles[root] += 1;
        while y != root {
            let x = parent[y];
            let at = self.out[x]
                .iter()
                .position(|&t| t == y)
                .expect("edge on the path");
            self.out[x].swap_remove(at);
            self.out[y].push(x);
            y = x;
        }
        true
    }
}

/// ‖e + Δ‖ - ‖e‖ = (2 e·Δ + ‖Δ‖²) / (‖e + Δ‖ + ‖e‖), without the cancellation of the
/// plain difference: sigma-point deviations are tiny (α = 1e-3) and weighted by ~1/α².
fn distance_change(e: &Vector2<f64>, delta: &Vector2<f64>) -> f64 {
    let denom = (e + delta).norm() + e.norm();
    if denom == 0.0 {
        return 0.0;
    }
    (2.0 * e.dot(delta) + delta.norm_squared()) / denom
}

/// h(F + Δ) - h(F) for every pair, Δ a displacement of the stacked means.
fn distance_changes(
    f: &DVector<f64>,
    delta: &DVector<f64>,
    pairs: &[PairMeasurement],
) -> DVector<f64> {
    DVector::from_iterator(
        pairs.len(),
        pairs.iter().map(|p| {
            let e = Vector2::new(f[2 * p.a] - f[2 * p.b], f[2 * p.a + 1] - f[2 * p.b + 1]);
            let d = Vector2::new(
                delta[2 * p.a] - delta[2 * p.b],
                delta[2 * p.a + 1] - delta[2 * p.b + 1],
            );
            distance_change(&e, &d)
        }),
    )
}

fn distances(f: &DVector<f64>, pairs: &[PairMeasurement]) -> DVector<f64> {
    DVector::from_iterator(
        pairs.len(),
        pairs.iter().map(|p| {
            let dx = f[2 * p.a] - f[2 * p.b];
            let dy = f[2 * p.a + 1] - f[2 * p.b + 1];
            dx.hypot(dy)
        }),
    )
}

/// The pairs that pass the gate, given ν and diag(P_zz).
fn gate(
    pairs: &[PairMeasurement],
    nu: &DVector<f64>,
    var: &DVector<f64>,
    sigmas: Option<f64>,
) -> Vec<bool> {
    (0..pairs.len())
        .map(|p| sigmas.is_none_or(|g| nu[p].abs() <= g * var[p].sqrt()))
        .collect()
}

/// Dense fusion by eqs. 10-21 (the reference): full sigma points, dense P_zz and Pa⁺.
/// Returns the result and the full fused covariance Pa⁺.
pub fn fuse_dense(
    params: &UnscentedParameters,
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    pairs: &[PairMeasurement],
    gate_sigmas: Option<f64>,
) -> Result<(Fused, DMatrix<f64>)> {
    check(means, covs, pairs)?;
    let k = means.len();
    let n = 2 * k;
    let f = DVector::from_iterator(n, means.iter().flat_map(|m| [m[0], m[1]]));
    let mut pa = DMatrix::zeros(n, n);
    for (l, c) in covs.iter().enumerate() {
        pa.view_mut((2 * l, 2 * l), (2, 2)).copy_from(c);
    }
    let lambda = params.lambda(n);
    let spread = n as f64 + lambda;
    let root = (pa.clone() * spread)
        .cholesky()
        .ok_or(Error::NotPositiveDefinite { what: "fusion Pa" })?
        .unpack();
    let w = 0.5 / spread;
    let (w0m, w0c) = (
        lambda / spread,
        lambda / spread + 1.0 - params.alpha.powi(2) + params.beta,
    );
    let z0 = distances(&f, pairs);
    // Sigma points as deviations from the centre, Z_s - Z₀, computed without cancellation.
    let dev: Vec<(DVector<f64>, DVector<f64>)> = (0..n)
        .flat_map(|i| {
            let c = root.column(i).into_owned();
            [
                (c.clone(), distance_changes(&f, &c, pairs)),
                (-c.clone(), distance_changes(&f, &-c.clone(), pairs)),
            ]
        })
        .collect();
    let m: DVector<f64> = dev
        .iter()
        .fold(DVector::zeros(pairs.len()), |acc, (_, d)| acc + w * d);
    let _ = w0m;
    let z_hat = &z0 + &m;
    let measured = DVector::from_iterator(pairs.len(), pairs.iter().map(|p| p.distance));
    let mut p_zz = DMatrix::from_diagonal(&DVector::from_iterator(
        pairs.len(),
        pairs.iter().map(|p| p.var),
    ));
    p_zz += w0c * &m * m.transpose();
    let mut p_fz = DMatrix::zeros(n, pairs.len());
    for (s, d) in &dev {
        let e = d - &m;
        p_zz += w * &e * e.transpose();
        p_fz += w * s * e.transpose();
    }
    let nu = &measured - &z_hat;
    let keep = gate(pairs, &nu, &p_zz.diagonal(), gate_sigmas);
    let rows: Vec<usize> = (0..pairs.len()).filter(|&p| keep[p]).collect();
    let p_zz = crate::linalg::block(&p_zz, &rows, &rows);
    let p_fz = crate::linalg::columns(&p_fz, &rows);
    let nu = DVector::from_iterator(rows.len(), rows.iter().map(|&p| nu[p]));
    let (f_new, pa_new) = if rows.is_empty() {
        (f, pa)
    } else {
        let chol = p_zz.cholesky().ok_or(Error::NotPositiveDefinite {
            what: "fusion P_zz",
        })?;
        let gain = chol.solve(&p_fz.transpose()).transpose();
        let mut pa_new = &pa - &gain * p_fz.transpose();
        symmetrize(&mut pa_new);
        (&f + &gain * nu, pa_new)
    };
    let fused = Fused {
        means: (0..k)
            .map(|l| Vector2::new(f_new[2 * l], f_new[2 * l + 1]))
            .collect(),
        covs: (0..k)
            .map(|l| pa_new.fixed_view::<2, 2>(2 * l, 2 * l).into_owned())
            .collect(),
        used: rows.len(),
        gated: pairs.len() - rows.len(),
    };
    Ok((fused, pa_new))
}

/// Sparse fusion: the same update as [`fuse_dense`] (module docs), returning the fused
/// means and marginal covariances.
pub fn fuse(
    params: &UnscentedParameters,
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    pairs: &[PairMeasurement],
    gate_sigmas: Option<f64>,
) -> Result<Fused> {
    check(means, covs, pairs)?;
    let k = means.len();
    let n = 2 * k;
    let spread = params.spread(n);
    let w = 0.5 / spread;
    let low_rank = params.beta - params.alpha.powi(2);
    if low_rank < 0.0 {
        return Err(Error::InvalidParameter {
            name: "fusion beta",
            value: params.beta,
            reason: "the sparse fusion needs beta >= alpha²",
        });
    }
    let mut touching: Vec<Vec<usize>> = vec![Vec::new(); k];
    for (p, pr) in pairs.iter().enumerate() {
        touching[pr.a].push(p);
        touching[pr.b].push(p);
    }
    // Sigma point 4l + 2c + {0: +, 1: -} moves landmark l by s = ±column c of √(spread P_l);
    // its deviation δ = Z - Z₀ is nonzero on the pairs touching l only.
    let mut shifts: Vec<Vector2<f64>> = Vec::with_capacity(4 * k);
    let mut deltas: Vec<Vec<(usize, f64)>> = Vec::with_capacity(4 * k);
    for l in 0..k {
        let root = (covs[l] * spread)
            .cholesky()
            .ok_or(Error::NotPositiveDefinite {
                what: "fusion landmark covariance",
            })?
            .unpack();
        for c in 0..2 {
            for sign in [1.0, -1.0] {
                let s = sign * root.column(c).into_owned();
                deltas.push(
                    touching[l]
                        .iter()
                        .map(|&p| {
                            let other = if pairs[p].a == l {
                                pairs[p].b
                            } else {
                                pairs[p].a
                            };
                            (p, distance_change(&(means[l] - means[other]), &s))
                        })
                        .collect(),
                );
                shifts.push(s);
            }
        }
    }
    let mut m = vec![0.0; pairs.len()];
    for d in &deltas {
        for &(p, v) in d {
            m[p] += w * v;
        }
    }
    let nu: Vec<f64> = pairs
        .iter()
        .zip(&m)
        .map(|(p, mp)| p.distance - ((means[p.a] - means[p.b]).norm() + mp))
        .collect();
    let mut var = DVector::from_iterator(
        pairs.len(),
        pairs
            .iter()
            .zip(&m)
            .map(|(p, mp)| p.var + low_rank * mp * mp),
    );
    for d in &deltas {
        for &(p, v) in d {
            var[p] += w * v * v;
        }
    }
    let keep = gate(pairs, &DVector::from_vec(nu.clone()), &var, gate_sigmas);
    let used = keep.iter().filter(|&&x| x).count();
    let (means, covs) = if used == 0 {
        (means.to_vec(), covs.to_vec())
    } else {
        let sigma_points = SigmaPoints {
            w,
            shifts: &shifts,
            deltas: &deltas,
        };
        let u: Vec<f64> = m.iter().map(|mp| low_rank.sqrt() * mp).collect();
        woodbury_update(&sigma_points, means, covs, pairs, &keep, &u, &nu)?
    };
    Ok(Fused {
        means,
        covs,
        used,
        gated: pairs.len() - used,
    })
}

/// Fused means and marginal covariances, one per landmark.
type Marginals = (Vec<Vector2<f64>>, Vec<Matrix2<f64>>);

/// The sigma points of [`fuse`], as shifts s and sparse deviations δ, weight W each.
struct SigmaPoints<'a> {
    w: f64,
    shifts: &'a [Vector2<f64>],
    deltas: &'a [Vec<(usize, f64)>],
}

/// The fused means and marginal covariances by Woodbury's identity in landmark space.
///
/// With V's columns vᵢ = √W δᵢ over the kept pairs and R = diag(Pr), P_zz = A + u uᵀ with
/// A = R + V Vᵀ, and landmark l's rows of P_Fz are G_l = S_l V_lᵀ (S_l's columns √W sᵢ of
/// l's four points; the m term cancels over ± points). With the core C = I + Vᵀ R⁻¹ V,
/// sparse over landmarks that share a pair,
///
///   Vᵀ A⁻¹ V = I - C⁻¹,   Vᵀ A⁻¹ x = C⁻¹ Vᵀ R⁻¹ x,   uᵀ A⁻¹ x = uᵀ R⁻¹ x - (Vᵀ R⁻¹ u)ᵀ C⁻¹ Vᵀ R⁻¹ x,
///
/// so Sherman-Morrison for u gives, with t = Vᵀ A⁻¹ u and κ = 1 / (1 + uᵀ A⁻¹ u),
///
///   F_l⁺ = F_l + S_l (Vᵀ A⁻¹ ν - κ (uᵀ A⁻¹ ν) t)_l,
///   P_l⁺ = P_l - S_l (I - C⁻¹_ll - κ t_l t_lᵀ) S_lᵀ:
///
/// one sparse Cholesky of C, two solves and C⁻¹'s 4 × 4 diagonal blocks from the selected
/// inverse ([`crate::sparse`]).
fn woodbury_update(
    points: &SigmaPoints,
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    pairs: &[PairMeasurement],
    keep: &[bool],
    u: &[f64],
    nu: &[f64],
) -> Result<Marginals> {
    let k = means.len();
    let sw = points.w.sqrt();
    // The core over the landmarks with a kept pair; core column 4i + j is point j of
    // landmark active[i].
    let mut index = vec![usize::MAX; k];
    let mut active = Vec::new();
    for p in pairs
        .iter()
        .zip(keep)
        .filter(|(_, &kept)| kept)
        .map(|(p, _)| p)
    {
        for l in [p.a, p.b] {
            if index[l] == usize::MAX {
                index[l] = active.len();
                active.push(l);
            }
        }
    }
    // v[p]: pair p's nonzero entries of V, (core column, value).
    let mut v: Vec<Vec<(usize, f64)>> = vec![Vec::new(); pairs.len()];
    for (point, delta) in points.deltas.iter().enumerate() {
        if index[point / 4] == usize::MAX {
            continue; // a landmark whose every pair the gate left out: no entry of V
        }
        let column = 4 * index[point / 4] + point % 4;
        for &(p, value) in delta.iter().filter(|(p, _)| keep[*p]) {
            v[p].push((column, sw * value));
        }
    }
    let dim = 4 * active.len();
    let mut entries: Vec<(usize, usize, f64)> = (0..dim).map(|i| (i, i, 1.0)).collect();
    let (mut g_u, mut g_nu) = (vec![0.0; dim], vec![0.0; dim]);
    let (mut u_u, mut u_nu) = (0.0, 0.0);
    for (p, vp) in v.iter().enumerate().filter(|&(p, _)| keep[p]) {
        let r_inv = 1.0 / pairs[p].var;
        for &(i, vi) in vp {
            for &(j, vj) in vp.iter().filter(|(j, _)| i <= *j) {
                entries.push((i, j, vi * vj * r_inv));
            }
            g_u[i] += vi * r_inv * u[p];
            g_nu[i] += vi * r_inv * nu[p];
        }
        u_u += u[p] * r_inv * u[p];
        u_nu += u[p] * r_inv * nu[p];
    }
    let core = SparseCholesky::new(dim, entries, "fusion Woodbury core")?;
    let (mut t_u, mut t_nu) = (g_u.clone(), g_nu.clone());
    core.solve(&mut t_u);
    core.solve(&mut t_nu);
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let kappa = 1.0 / (1.0 + u_u - dot(&g_u, &t_u));
    let u_a_nu = u_nu - dot(&g_u, &t_nu);
    let z = core.selected_inverse();
    let mut fused_means = means.to_vec();
    let mut fused_covs = covs.to_vec();
    for (i, &l) in active.iter().enumerate() {
        let s = Matrix2x4::from_fn(|r, c| sw * points.shifts[4 * l + c][r]);
        let t = Vector4::from_fn(|j, _| t_u[4 * i + j]);
        let x = Vector4::from_fn(|j, _| t_nu[4 * i + j] - kappa * u_a_nu * t[j]);
        let c_inv = Matrix4::from_fn(|r, c| {
            z.get(4 * i + r, 4 * i + c)
                .expect("a diagonal block lies on the factor's pattern")
        });
        fused_means[l] += s * x;
        let middle = Matrix4::identity() - c_inv - kappa * t * t.transpose();
        let c = covs[l] - s * middle * s.transpose();
        fused_covs[l] = 0.5 * (c + c.transpose());
    }
    Ok((fused_means, fused_covs))
}
