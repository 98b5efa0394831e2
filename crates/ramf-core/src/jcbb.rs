//! Joint compatibility branch and bound (Neira & Tardós, IEEE T-RA 17(6), 2001).
//!
//! A hypothesis H pairs readings with distinct landmarks. Its joint innovation
//! ν_H = (ν₁, …, ν_k) has covariance S_H = H_H P H_Hᵀ + R_H (their eq. 8), where pairing i
//! contributes the Jacobians H_x,i (pose) and H_f,i (its landmark), so S_H carries every
//! correlation the filter holds between the pose and the landmarks:
//!
//!   S_ij = H_x,i P_xx H_x,jᵀ + H_x,i P_x,b H_f,jᵀ + H_f,i P_a,x H_x,jᵀ + H_f,i P_a,b H_f,jᵀ
//!
//! for pairings i → landmark a and j → landmark b (i ≠ j), and the filter's own S_i on the
//! diagonal. H is jointly compatible when D²_H = ν_Hᵀ S_H⁻¹ ν_H ≤ χ²_{2k}(p). The search
//! (their Table I) finds the hypothesis with the most pairings whose every prefix, in the
//! readings' order, is jointly compatible, the smaller D²_H breaking ties: depth first
//! over the readings, each tried with its individually compatible landmarks (most likely
//! first) and then unpaired, the unpaired branch cut when it cannot pair more readings
//! than the best so far. The front end passes only readings with a candidate.
//!
//! D²_H grows incrementally: S_H's Cholesky factor gains one 2-row block per pairing, so a
//! node costs O(k²) 2 × 2 products instead of a fresh O(k³) factorization. Where the
//! landmarks are independent of the pose and of each other ([`Correlations::independent`]:
//! RAMF's absolute map, a FastSLAM particle), S_H = D + U P Uᵀ with D = blockdiag(S_i −
//! H_x,i P H_x,iᵀ) and U the stacked H_x,i, and by Woodbury's identity
//!
//!   D²_H = νᵀ D⁻¹ ν − bᵀ (I + P A)⁻¹ P b,  A = Uᵀ D⁻¹ U,  b = Uᵀ D⁻¹ ν
//!
//! (the form that holds for a singular P: a known start, a rank-2 motion prior): A, b and
//! νᵀ D⁻¹ ν are sums over the pairings, so a node costs O(1).

use crate::geometry::Pose2;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};

/// What the joint test needs from a filter beyond each pairing's (ν, S): the pose belief
/// the readings were predicted from and the covariances between the pose and the
/// landmarks. The defaults are those of a filter that keeps the landmarks independent of
/// the pose and of each other (RAMF's absolute map, a FastSLAM particle).
pub trait Correlations {
    /// The pose mean and covariance P_xx the innovations were computed from.
    fn pose(&self) -> (Pose2, Matrix3<f64>);
    /// Landmark `id`'s mean (where its Jacobians are taken).
    fn landmark_mean(&self, id: usize) -> Vector2<f64>;
    /// Landmark `id`'s own covariance P_f.
    fn landmark_cov(&self, id: usize) -> Matrix2<f64>;
    /// P_x,f: the cross-covariance of the pose with landmark `id`.
    fn pose_landmark(&self, _id: usize) -> Matrix3x2<f64> {
        Matrix3x2::zeros()
    }
    /// P_a,b for two distinct landmarks.
    fn between(&self, _a: usize, _b: usize) -> Matrix2<f64> {
        Matrix2::zeros()
    }
    /// Whether every [`Correlations::pose_landmark`] and [`Correlations::between`] is
    /// zero, so the search may score its nodes by Woodbury's identity (module doc).
    fn independent(&self) -> bool {
        false
    }
}

/// One individually compatible pairing of a reading with a landmark.
#[derive(Debug, Clone, Copy)]
pub struct Pairing {
    pub landmark: usize,
    /// ν = z - h(x, f).
    pub nu: Vector2<f64>,
    /// The filter's own innovation covariance.
    pub s: Matrix2<f64>,
    h_x: Matrix2x3<f64>,
    h_f: Matrix2<f64>,
    /// P_f,x.
    p_fx: Matrix2x3<f64>,
    /// P_xx H_xᵀ + P_x,f H_fᵀ: the part of every cross block this pairing brings as j.
    g: Matrix3x2<f64>,
    /// With independent landmarks, this pairing's terms of the Woodbury sums (module doc),
    /// None where its D_i = S − H_x P H_xᵀ is not positive definite.
    independent: Option<Independent>,
}

/// One pairing's terms of A, b and νᵀ D⁻¹ ν.
#[derive(Debug, Clone, Copy)]
struct Independent {
    a: Matrix3<f64>,
    b: Vector3<f64>,
    c: f64,
}

impl Pairing {
    /// The pairing of a reading with `landmark` given its (ν, S), linearized at the
    /// belief of `correlations` with `jacobians(x, f) = (H_x, H_f)`.
    pub fn new(
        landmark: usize,
        nu: Vector2<f64>,
        s: Matrix2<f64>,
        correlations: &impl Correlations,
        jacobians: impl Fn(&Pose2, &Vector2<f64>) -> (Matrix2x3<f64>, Matrix2<f64>),
    ) -> Self {
        let (x, p_xx) = correlations.pose();
        let (h_x, h_f) = jacobians(&x, &correlations.landmark_mean(landmark));
        let p_xf = correlations.pose_landmark(landmark);
        let independent = correlations
            .independent()
            .then(|| {
                let d = s - h_x * p_xx * h_x.transpose();
                let l = cholesky2(&(0.5 * (d + d.transpose())))?;
                // D⁻¹ = L⁻ᵀ L⁻¹: whiten H_x and ν by L⁻¹.
                let w_h = solve_lower_2x3(&l, &h_x);
                let w_nu = solve_lower_vector(&l, &nu);
                Some(Independent {
                    a: w_h.transpose() * w_h,
                    b: w_h.transpose() * w_nu,
                    c: w_nu.norm_squared(),
                })
            })
            .flatten();
        Self {
            landmark,
            nu,
            s,
            h_x,
            h_f,
            p_fx: p_xf.transpose(),
            g: p_xx * h_x.transpose() + p_xf * h_f.transpose(),
            independent,
        }
    }

    /// S_ij of this pairing (i, landmark a) with `other` (j, landmark b):
    /// H_x,i g_j + H_f,i (P_a,x H_x,jᵀ + P_a,b H_f,jᵀ).
    fn cross(&self, other: &Pairing, correlations: &impl Correlations) -> Matrix2<f64> {
        let p_ab = correlations.between(self.landmark, other.landmark);
        self.h_x * other.g
            + self.h_f * (self.p_fx * other.h_x.transpose() + p_ab * other.h_f.transpose())
    }
}

/// The outcome of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct JointHypothesis {
    /// Per reading, the index into its candidate list of the landmark it is paired with.
    pub pairing: Vec<Option<usize>>,
    /// D²_H of the hypothesis.
    pub d2: f64,
    /// Nodes visited.
    pub nodes: u64,
    /// The node budget ran out: `pairing` is the best found before it (at least the
    /// first, greedy descent, which the budget never cuts).
    pub exhausted: bool,
}

/// Lower Cholesky factor of a 2 × 2 symmetric matrix, None unless positive definite.
fn cholesky2(a: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let l00 = a[(0, 0)].sqrt();
    if !(l00 > 0.0 && l00.is_finite()) {
        return None;
    }
    let l10 = 0.5 * (a[(1, 0)] + a[(0, 1)]) / l00;
    let l11 = (a[(1, 1)] - l10 * l10).sqrt();
    (l11 > 0.0 && l11.is_finite()).then(|| Matrix2::new(l00, 0.0, l10, l11))
}

/// L⁻¹ B for a lower-triangular 2 × 2 L with a positive diagonal.
fn solve_lower(l: &Matrix2<f64>, b: &Matrix2<f64>) -> Matrix2<f64> {
    let r0 = b.row(0) / l[(0, 0)];
    let r1 = (b.row(1) - l[(1, 0)] * r0) / l[(1, 1)];
    Matrix2::from_rows(&[r0, r1])
}

/// L⁻¹ B for a lower-triangular 2 × 2 L and a 2 × 3 B.
fn solve_lower_2x3(l: &Matrix2<f64>, b: &Matrix2x3<f64>) -> Matrix2x3<f64> {
    let r0 = b.row(0) / l[(0, 0)];
    let r1 = (b.row(1) - l[(1, 0)] * r0) / l[(1, 1)];
    Matrix2x3::from_rows(&[r0, r1])
}

fn solve_lower_vector(l: &Matrix2<f64>, b: &Vector2<f64>) -> Vector2<f64> {
    let w0 = b[0] / l[(0, 0)];
    Vector2::new(w0, (b[1] - l[(1, 0)] * w0) / l[(1, 1)])
}

/// One pairing of the current hypothesis: its block row of S_H's Cholesky factor.
struct Row {
    pairing: Pairing,
    /// L_{k,s} for the earlier pairings s < k.
    blocks: Vec<Matrix2<f64>>,
    /// L_{k,k}.
    diagonal: Matrix2<f64>,
    /// The whitened innovation w_k (D²_H = Σ |w_k|²).
    whitened: Vector2<f64>,
}

/// What a pairing adds to the current hypothesis's score.
enum Grown {
    /// Its block row of S_H's Cholesky factor (boxed: it holds the pairing).
    Row(Box<Row>),
    /// The Woodbury sums with it.
    Sums(Independent),
}

struct Search<'a, C: Correlations> {
    candidates: &'a [Vec<Pairing>],
    correlations: &'a C,
    /// P_xx, for Woodbury's identity.
    pose_cov: Matrix3<f64>,
    /// Every pairing carries its Woodbury terms: score by them, not by S_H's factor.
    woodbury: bool,
    /// χ²_{2k}(p) for k = 1, 2, …
    gates: &'a [f64],
    budget: u64,
    nodes: u64,
    /// The current hypothesis's landmarks, in the readings' order.
    landmarks: Vec<usize>,
    /// Its Cholesky rows (general) or running Woodbury sums (independent landmarks).
    rows: Vec<Row>,
    sums: Vec<Independent>,
    chosen: Vec<Option<usize>>,
    d2: f64,
    best: Option<(usize, f64, Vec<Option<usize>>)>,
    exhausted: bool,
}

impl<C: Correlations> Search<'_, C> {
    /// What pairing `p` adds to the current hypothesis and its D²_H, None if that
    /// hypothesis is not jointly compatible.
    fn extend(&self, p: &Pairing) -> Option<(Grown, f64)> {
        let (grown, d2) = match (self.woodbury, p.independent) {
            (true, Some(t)) => {
                let sum = match self.sums.last() {
                    Some(s) => Independent {
                        a: s.a + t.a,
                        b: s.b + t.b,
                        c: s.c + t.c,
                    },
                    None => t,
                };
                let m = Matrix3::identity() + self.pose_cov * sum.a;
                let x = m.lu().solve(&(self.pose_cov * sum.b))?;
                let d2 = sum.c - sum.b.dot(&x);
                (Grown::Sums(sum), d2)
            }
            _ => {
                let (row, whitened) = self.cholesky_row(p)?;
                (Grown::Row(Box::new(row)), self.d2 + whitened)
            }
        };
        (d2 <= self.gates[self.landmarks.len()]).then_some((grown, d2))
    }

    /// Pairing `p`'s block row of S_H's Cholesky factor and |w_k|², None if the Schur
    /// complement is not positive definite.
    fn cholesky_row(&self, p: &Pairing) -> Option<(Row, f64)> {
        let mut blocks: Vec<Matrix2<f64>> = Vec::with_capacity(self.rows.len());
        // y_s = L_ss⁻¹ (S_s,new - Σ_{t<s} L_{s,t} y_t); the new row's blocks are y_sᵀ.
        let mut ys: Vec<Matrix2<f64>> = Vec::with_capacity(self.rows.len());
        for row in &self.rows {
            let mut c = row.pairing.cross(p, self.correlations);
            for (l_st, y_t) in row.blocks.iter().zip(&ys) {
                c -= l_st * y_t;
            }
            let y = solve_lower(&row.diagonal, &c);
            blocks.push(y.transpose());
            ys.push(y);
        }
        let mut schur = 0.5 * (p.s + p.s.transpose());
        let mut rhs = p.nu;
        for (l_ks, row) in blocks.iter().zip(&self.rows) {
            schur -= l_ks * l_ks.transpose();
            rhs -= l_ks * row.whitened;
        }
        let diagonal = cholesky2(&schur)?;
        let whitened = solve_lower_vector(&diagonal, &rhs);
        let norm = whitened.norm_squared();
        Some((
            Row {
                pairing: *p,
                blocks,
                diagonal,
                whitened,
            },
            norm,
        ))
    }

    fn push(&mut self, grown: Grown, landmark: usize) {
        match grown {
            Grown::Row(row) => self.rows.push(*row),
            Grown::Sums(sums) => self.sums.push(sums),
        }
        self.landmarks.push(landmark);
    }

    fn pop(&mut self) {
        if self.woodbury {
            self.sums.pop();
        } else {
            self.rows.pop();
        }
        self.landmarks.pop();
    }

    fn visit(&mut self, level: usize) {
        self.nodes += 1;
        let pairings = self.landmarks.len();
        if level == self.candidates.len() {
            let better = self
                .best
                .as_ref()
                .is_none_or(|(n, d2, _)| pairings > *n || (pairings == *n && self.d2 < *d2));
            if better {
                self.best = Some((pairings, self.d2, self.chosen.clone()));
            }
            return;
        }
        for (c, p) in self.candidates[level].iter().enumerate() {
            if self.landmarks.contains(&p.landmark) {
                continue;
            }
            if let Some((grown, d2)) = self.extend(p) {
                if self.stop() {
                    return;
                }
                let before = self.d2;
                self.push(grown, p.landmark);
                self.chosen[level] = Some(c);
                self.d2 = d2;
                self.visit(level + 1);
                self.d2 = before;
                self.chosen[level] = None;
                self.pop();
            }
        }
        let remaining = self.candidates.len() - level - 1;
        let can_beat = self
            .best
            .as_ref()
            .is_none_or(|(n, _, _)| pairings + remaining > *n);
        if can_beat && !self.stop() {
            self.visit(level + 1);
        }
    }

    /// Whether to explore no further: the budget binds only once a hypothesis exists, so
    /// the first descent completes.
    fn stop(&mut self) -> bool {
        self.exhausted |= self.best.is_some() && self.nodes >= self.budget;
        self.exhausted
    }
}

/// The jointly compatible hypothesis with the most pairings over `candidates[m]`, each
/// reading's individually compatible pairings (most likely first). `gates[k - 1]` is
/// χ²_{2k}(p) for every k up to the number of readings; `budget` bounds the nodes visited.
pub fn joint_compatibility(
    candidates: &[Vec<Pairing>],
    correlations: &impl Correlations,
    gates: &[f64],
    budget: u64,
) -> JointHypothesis {
    assert!(
        gates.len() >= candidates.len(),
        "a χ² gate per possible pairing"
    );
    let woodbury =
        correlations.independent() && candidates.iter().flatten().all(|p| p.independent.is_some());
    let mut search = Search {
        candidates,
        correlations,
        pose_cov: correlations.pose().1,
        woodbury,
        gates,
        budget,
        nodes: 0,
        landmarks: Vec::with_capacity(candidates.len()),
        rows: Vec::with_capacity(candidates.len()),
        sums: Vec::with_capacity(candidates.len()),
        chosen: vec![None; candidates.len()],
        d2: 0.0,
        best: None,
        exhausted: false,
    };
    search.visit(0);
    let exhausted = search.exhausted;
    let (_, d2, pairing) = search
        .best
        .expect("the first descent always ends in a leaf");
    JointHypothesis {
        pairing,
        d2,
        nodes: search.nodes,
        exhausted,
    }
}
