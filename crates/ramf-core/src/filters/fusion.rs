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
//! A is factored in envelope storage ([`crate::envelope`]) with the pairs ordered along the
//! map; Sherman-Morrison adds u uᵀ; the marginal covariances need P_zz⁻¹ only between pairs
//! of one landmark, which the selected inverse gives inside the envelope. Cost O(M b²) for
//! M pairs and envelope width b (the pairs in a sensor-wide strip), memory O(M b).
//! [`fuse_dense`] is the literal dense form, kept as the reference.
//!
//! The paper's "threshold of K" is read as per-pair innovation gating: a pair whose
//! |d - ẑ| exceeds `gate_sigmas` √(P_zz)_pp is left out (an association error upstream).

use crate::envelope::Envelope;
use crate::error::{Error, Result};
use crate::unscented::UnscentedParameters;
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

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
    pub pairs_used: usize,
    pub pairs_gated: usize,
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
            return Err(Error::InvalidScenario(format!("fusion: bad pair {p:?}")));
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
    let p_zz = crate::filters::kalman::block(&p_zz, &rows, &rows);
    let p_fz = crate::filters::kalman::columns(&p_fz, &rows);
    let nu = DVector::from_iterator(rows.len(), rows.iter().map(|&p| nu[p]));
    let (f_new, pa_new) = if rows.is_empty() {
        (f, pa)
    } else {
        let chol = p_zz.cholesky().ok_or(Error::NotPositiveDefinite {
            what: "fusion P_zz",
        })?;
        let gain = chol.solve(&p_fz.transpose()).transpose();
        let pa_new = &pa - &gain * p_fz.transpose();
        (&f + &gain * nu, 0.5 * (&pa_new + pa_new.transpose()))
    };
    let fused = Fused {
        means: (0..k)
            .map(|l| Vector2::new(f_new[2 * l], f_new[2 * l + 1]))
            .collect(),
        covs: (0..k)
            .map(|l| pa_new.fixed_view::<2, 2>(2 * l, 2 * l).into_owned())
            .collect(),
        pairs_used: rows.len(),
        pairs_gated: pairs.len() - rows.len(),
    };
    Ok((fused, pa_new))
}

/// The kept pairs sorted by their midpoints along the longer axis of the map's extent.
fn spatial_order(means: &[Vector2<f64>], pairs: &[PairMeasurement], kept: &[usize]) -> Vec<usize> {
    let (mut low, mut high) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    for m in means {
        low = low.inf(m);
        high = high.sup(m);
    }
    let axis = usize::from(high[1] - low[1] > high[0] - low[0]);
    let key = |p: usize| means[pairs[p].a][axis] + means[pairs[p].b][axis];
    let mut order = kept.to_vec();
    order.sort_by(|&p, &q| key(p).total_cmp(&key(q)).then(p.cmp(&q)));
    order
}

/// Sparse fusion: the same update as [`fuse_dense`], in O(M b²) (module docs) instead of
/// O(M³), returning the fused means and marginal covariances.
pub fn fuse(
    params: &UnscentedParameters,
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    pairs: &[PairMeasurement],
    gate_sigmas: Option<f64>,
) -> Result<Fused> {
    fuse_with(Solver::Auto, params, means, covs, pairs, gate_sigmas)
}

/// How [`fuse_with`] solves with P_zz; every choice gives the same result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// Whichever needs fewer operations for this map (counted before solving).
    Auto,
    /// A's envelope Cholesky factor and selected inverse: O(M b²).
    Envelope,
    /// Woodbury with a dense (4K + 1)-square core: O(K³).
    Woodbury,
}

/// [`fuse`] with a chosen [`Solver`].
pub fn fuse_with(
    solver: Solver,
    params: &UnscentedParameters,
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    pairs: &[PairMeasurement],
    gate_sigmas: Option<f64>,
) -> Result<Fused> {
    check(means, covs, pairs)?;
    let k = means.len();
    let n = 2 * k;
    let spread = n as f64 + params.lambda(n);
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
    let z0: Vec<f64> = pairs
        .iter()
        .map(|p| (means[p.a] - means[p.b]).norm())
        .collect();
    // Sigma point 4l + 2c + {0: +, 1: -} moves landmark l by ±column c of √(spread P_l).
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
    let nu_all: Vec<f64> = pairs
        .iter()
        .zip(&z0)
        .zip(&m)
        .map(|((p, z), mp)| p.distance - (z + mp))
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
    let keep = gate(pairs, &DVector::from_vec(nu_all.clone()), &var, gate_sigmas);
    let used = keep.iter().filter(|&&x| x).count();
    if used == 0 {
        return Ok(Fused {
            means: means.to_vec(),
            covs: covs.to_vec(),
            pairs_used: 0,
            pairs_gated: pairs.len(),
        });
    }

    let d = Deviations {
        k,
        w,
        low_rank,
        touching: &touching,
        shifts: &shifts,
        deltas: &deltas,
        m: &m,
        nu: &nu_all,
        keep: &keep,
    };
    let kept: Vec<usize> = (0..pairs.len()).filter(|&p| keep[p]).collect();
    let order = spatial_order(means, pairs, &kept);
    // position[p]: pair p's row in A (usize::MAX for a gated pair).
    let mut position = vec![usize::MAX; pairs.len()];
    for (i, &p) in order.iter().enumerate() {
        position[p] = i;
    }
    let first = envelope_profile(&d, &position, order.len());
    let envelope_flops: f64 = first
        .iter()
        .enumerate()
        .map(|(r, &f)| 2.0 * ((r - f + 1) as f64).powi(2))
        .sum();
    let cols = (4 * k + 1) as f64;
    let woodbury_flops = cols.powi(3) / 3.0 + 2.0 * k as f64 * cols.powi(2);
    let envelope = match solver {
        Solver::Envelope => true,
        Solver::Woodbury => false,
        Solver::Auto => envelope_flops < woodbury_flops,
    };
    let (fused_means, fused_covs) = if envelope {
        envelope_update(&d, means, covs, pairs, &order, &position, first)?
    } else {
        woodbury_update(&d, means, covs, pairs)?
    };
    Ok(Fused {
        means: fused_means,
        covs: fused_covs,
        pairs_used: used,
        pairs_gated: pairs.len() - used,
    })
}

/// Fused means and marginal covariances, one per landmark.
type Marginals = (Vec<Vector2<f64>>, Vec<Matrix2<f64>>);

/// What the sigma points of [`fuse_with`] give both solvers: per-landmark deviations δ,
/// their weighted mean m, the innovations and the gate's verdict.
struct Deviations<'a> {
    k: usize,
    w: f64,
    low_rank: f64,
    touching: &'a [Vec<usize>],
    shifts: &'a [Vector2<f64>],
    deltas: &'a [Vec<(usize, f64)>],
    m: &'a [f64],
    nu: &'a [f64],
    keep: &'a [bool],
}

impl Deviations<'_> {
    /// Landmark l's rows of P_Fz on its kept pairs, (pair, column): Σ_c W s_{l,c}
    /// (δ_{l,c,+} - δ_{l,c,-}); the m term cancels over the ± points.
    fn fz_rows(&self, l: usize) -> Vec<(usize, Vector2<f64>)> {
        let mut rows: Vec<(usize, Vector2<f64>)> = self.touching[l]
            .iter()
            .filter(|&&p| self.keep[p])
            .map(|&p| (p, Vector2::zeros()))
            .collect();
        for c in 0..2 {
            let (plus, minus) = (4 * l + 2 * c, 4 * l + 2 * c + 1);
            let s = self.shifts[plus];
            for (&(p, vp), &(_, vm)) in self.deltas[plus].iter().zip(&self.deltas[minus]) {
                if let Some(row) = rows.iter_mut().find(|(q, _)| *q == p) {
                    row.1 += self.w * s * (vp - vm);
                }
            }
        }
        rows
    }
}

/// Row r of A's envelope starts at the first row of a pair sharing a landmark with row r's.
fn envelope_profile(d: &Deviations, position: &[usize], rows: usize) -> Vec<usize> {
    let mut first: Vec<usize> = (0..rows).collect();
    for t in d.touching {
        let at: Vec<usize> = t
            .iter()
            .map(|&p| position[p])
            .filter(|&i| i != usize::MAX)
            .collect();
        let low = at.iter().copied().min().unwrap_or(0);
        for &i in &at {
            first[i] = first[i].min(low);
        }
    }
    first
}

/// The fused means and marginal covariances through A's envelope factorization.
fn envelope_update(
    d: &Deviations,
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    pairs: &[PairMeasurement],
    order: &[usize],
    position: &[usize],
    first: Vec<usize>,
) -> Result<Marginals> {
    let Deviations {
        k,
        w,
        low_rank,
        deltas,
        m,
        nu: nu_all,
        keep,
        ..
    } = *d;
    let mut a = Envelope::zeros(first);
    for &p in order {
        a.add(position[p], position[p], pairs[p].var);
    }
    for delta in deltas {
        for &(p, vp) in delta.iter().filter(|(p, _)| keep[*p]) {
            for &(q, vq) in delta
                .iter()
                .filter(|(q, _)| keep[*q] && position[*q] <= position[p])
            {
                a.add(position[p], position[q], w * vp * vq);
            }
        }
    }
    let chol = a.cholesky("fusion P_zz")?;
    let u: Vec<f64> = order.iter().map(|&p| low_rank.sqrt() * m[p]).collect();
    let y = chol.solve(&u);
    let kappa = 1.0 / (1.0 + u.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>());
    // P_zz⁻¹ ν by Sherman-Morrison; P_zz⁻¹ inside the envelope by the selected inverse.
    let nu: Vec<f64> = order.iter().map(|&p| nu_all[p]).collect();
    let a_nu = chol.solve(&nu);
    let y_nu: f64 = y.iter().zip(&nu).map(|(a, b)| a * b).sum();
    let x: Vec<f64> = a_nu
        .iter()
        .zip(&y)
        .map(|(a, b)| a - kappa * b * y_nu)
        .collect();
    let z = chol.selected_inverse();
    let mut fused_means = Vec::with_capacity(k);
    let mut fused_covs = Vec::with_capacity(k);
    for l in 0..k {
        let g = d.fz_rows(l);
        let mut shift = Vector2::zeros();
        let mut reduction = Matrix2::zeros();
        for &(p, gi) in &g {
            let i = position[p];
            shift += gi * x[i];
            for &(q, gj) in &g {
                let j = position[q];
                let inverse = z.get(i, j) - kappa * y[i] * y[j];
                reduction += gi * gj.transpose() * inverse;
            }
        }
        fused_means.push(means[l] + shift);
        let c = covs[l] - reduction;
        fused_covs.push(0.5 * (c + c.transpose()));
    }
    Ok((fused_means, fused_covs))
}

/// The fused means and marginal covariances through the Woodbury identity: P_zz = D + V Vᵀ
/// with a dense (4K + 1)-square core (cheaper than the envelope for small dense maps).
fn woodbury_update(
    d: &Deviations,
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    pairs: &[PairMeasurement],
) -> Result<Marginals> {
    let Deviations {
        k,
        w,
        low_rank,
        deltas,
        m,
        nu: nu_all,
        keep,
        ..
    } = *d;
    // P_zz = D + V Vᵀ, V's columns √W δᵢ (i < 4K) and √(β - α²) m (column 4K), over kept pairs.
    let cols = 4 * k + 1;
    let (sw, sl) = (w.sqrt(), low_rank.sqrt());
    let mut v_of_pair: Vec<Vec<(usize, f64)>> = vec![Vec::new(); pairs.len()];
    for (i, delta) in deltas.iter().enumerate() {
        for &(p, val) in delta {
            if keep[p] {
                v_of_pair[p].push((i, sw * val));
            }
        }
    }
    for (p, vp) in v_of_pair.iter_mut().enumerate() {
        if keep[p] {
            vp.push((4 * k, sl * m[p]));
        }
    }
    let d_inv: Vec<f64> = pairs.iter().map(|p| 1.0 / p.var).collect();
    let mut core = DMatrix::<f64>::identity(cols, cols);
    for (p, vp) in v_of_pair.iter().enumerate() {
        for &(i, vi) in vp {
            for &(j, vj) in vp {
                core[(i, j)] += vi * vj * d_inv[p];
            }
        }
    }
    let core = core.cholesky().ok_or(Error::NotPositiveDefinite {
        what: "fusion Woodbury core",
    })?;
    // P_zz⁻¹ x = D⁻¹x - D⁻¹ V C⁻¹ Vᵀ D⁻¹ x, for x given on the kept pairs.
    let solve = |x: &[f64]| -> Vec<f64> {
        let mut t = DVector::zeros(cols);
        for (p, vp) in v_of_pair.iter().enumerate() {
            if keep[p] && x[p] != 0.0 {
                for &(i, vi) in vp {
                    t[i] += vi * x[p] * d_inv[p];
                }
            }
        }
        let u = core.solve(&t);
        (0..pairs.len())
            .map(|p| {
                if !keep[p] {
                    return 0.0;
                }
                let vu: f64 = v_of_pair[p].iter().map(|&(i, vi)| vi * u[i]).sum();
                d_inv[p] * (x[p] - vu)
            })
            .collect()
    };
    let nu: Vec<f64> = (0..pairs.len())
        .map(|p| if keep[p] { nu_all[p] } else { 0.0 })
        .collect();
    let y = solve(&nu);
    let mut fused_means = Vec::with_capacity(k);
    let mut fused_covs = Vec::with_capacity(k);
    for l in 0..k {
        let mut b = [vec![0.0; pairs.len()], vec![0.0; pairs.len()]];
        for (p, g) in d.fz_rows(l) {
            b[0][p] = g[0];
            b[1][p] = g[1];
        }
        let dot = |a: &[f64], c: &[f64]| d.touching[l].iter().map(|&p| a[p] * c[p]).sum::<f64>();
        fused_means.push(means[l] + Vector2::new(dot(&b[0], &y), dot(&b[1], &y)));
        let (y0, y1) = (solve(&b[0]), solve(&b[1]));
        // B P_zz⁻¹ Bᵀ: B's rows are zero off the landmark's pairs.
        let reduction = Matrix2::new(
            dot(&b[0], &y0),
            dot(&b[0], &y1),
            dot(&b[1], &y0),
            dot(&b[1], &y1),
        );
        let c = covs[l] - reduction;
        fused_covs.push(0.5 * (c + c.transpose()));
    }
    Ok((fused_means, fused_covs))
}
