//! Sparse symmetric positive definite matrices: faer's supernodal Cholesky factor with a
//! fill-reducing (AMD) ordering, solves with it, and the selected inverse — the entries of
//! A⁻¹ on the factor's pattern — by Takahashi's recurrence (Takahashi, Fagan & Chen 1973)
//! taken a supernode at a time (Lin et al., SelInv, 2011).
//!
//! For a supernode with diagonal block L₁₁ and rows below L₂₁ on the pattern P, with
//! Y = L₂₁ L₁₁⁻¹ and Z_PP the inverse's entries among P (already computed: P lies in
//! later supernodes):
//!
//!   Z₂₁ = -Z_PP Y,    Z₁₁ = L₁₁⁻ᵀ L₁₁⁻¹ - Yᵀ Z₂₁.
//!
//! The cost is that of the factorization (O(K^1.5) for a planar graph of K nodes under a
//! nested-dissection-like ordering) and the memory that of L.

use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::sparse::linalg::cholesky::supernodal::{SupernodalLltRef, SymbolicSupernodalCholesky};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Accum, Conj, Mat, MatMut, Par, Side};

/// A = L Lᵀ of a sparse SPD matrix, L supernodal under a fill-reducing permutation.
pub struct SparseCholesky {
    /// A's upper-triangle pattern, kept to refactor a matrix of the same pattern.
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
}

/// The compressed columns of the n × n upper triangle given by `entries` (row ≤ column;
/// repeated entries add up): its pattern and values.
fn compress(
    n: usize,
    mut entries: Vec<(usize, usize, f64)>,
) -> (SymbolicSparseColMat<usize>, Vec<f64>) {
    if !entries.is_sorted_by_key(|&(r, c, _)| (c, r)) {
        entries.sort_unstable_by_key(|&(r, c, _)| (c, r));
    }
    let mut col_ptr = vec![0usize; n + 1];
    let mut row_idx: Vec<usize> = Vec::with_capacity(entries.len());
    let mut values: Vec<f64> = Vec::with_capacity(entries.len());
    let mut last = None;
    for (r, c, v) in entries {
        assert!(
            r <= c && c < n,
            "sparse: entry ({r}, {c}) outside the upper triangle"
        );
        if last == Some((r, c)) {
            *values.last_mut().expect("a previous entry") += v;
        } else {
            row_idx.push(r);
            values.push(v);
            col_ptr[c + 1] += 1;
            last = Some((r, c));
        }
    }
    for c in 0..n {
        col_ptr[c + 1] += col_ptr[c];
    }
    (
        SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
        values,
    )
}

/// The numeric factor of A (pattern `pattern`, values `values`) on `symbolic`.
fn factor(
    symbolic: &SymbolicCholesky<usize>,
    pattern: &SymbolicSparseColMat<usize>,
    values: &[f64],
    what: &'static str,
) -> Result<Vec<f64>> {
    let a = SparseColMatRef::new(pattern.as_ref(), values);
    let mut factor = vec![0.0; symbolic.len_val()];
    let mut memory =
        MemBuffer::new(symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()));
    symbolic
        .factorize_numeric_llt(
            &mut factor,
            a,
            Side::Upper,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut memory),
            Default::default(),
        )
        .map_err(|_| Error::NotPositiveDefinite { what })?;
    Ok(factor)
}

impl SparseCholesky {
    /// Factors the n × n matrix whose upper triangle is `entries` (row ≤ column; repeated
    /// entries add up). `what` names the matrix in the error if it is not PD.
    pub fn new(n: usize, entries: Vec<(usize, usize, f64)>, what: &'static str) -> Result<Self> {
        let (pattern, values) = compress(n, entries);
        Self::from_compressed(pattern, &values, what)
    }

    fn from_compressed(
        pattern: SymbolicSparseColMat<usize>,
        values: &[f64],
        what: &'static str,
    ) -> Result<Self> {
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Upper,
            SymmetricOrdering::Amd,
            params,
        )
        .map_err(|_| {
            Error::TooLarge(format!(
                "{what}: out of memory in the symbolic factorization"
            ))
        })?;
        let values = factor(&symbolic, &pattern, values, what)?;
        Ok(Self {
            pattern,
            symbolic,
            values,
        })
    }

    /// Factors a new matrix of the same order: on the kept ordering and symbolic factor
    /// when its pattern is the same (Gauss-Newton iterations), from scratch otherwise.
    pub fn refactor(
        &mut self,
        entries: Vec<(usize, usize, f64)>,
        what: &'static str,
    ) -> Result<()> {
        let n = self.len();
        let (pattern, values) = compress(n, entries);
        let same = pattern.col_ptr() == self.pattern.col_ptr()
            && pattern.row_idx() == self.pattern.row_idx();
        if same {
            self.values = factor(&self.symbolic, &self.pattern, &values, what)?;
        } else {
            *self = Self::from_compressed(pattern, &values, what)?;
        }
        Ok(())
    }

    /// The order n.
    pub fn len(&self) -> usize {
        self.symbolic.nrows()
    }

    /// Whether the matrix is 0 × 0.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// x with A x = b, in place.
    pub fn solve(&self, b: &mut [f64]) {
        let n = self.len();
        assert_eq!(b.len(), n, "sparse: right-hand side length");
        let mut memory = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(b, n, 1),
            Par::Seq,
            MemStack::new(&mut memory),
        );
    }

    fn supernodal(&self) -> &SymbolicSupernodalCholesky<usize> {
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Supernodal(s) => s,
            SymbolicCholeskyRaw::Simplicial(_) => unreachable!("factored as supernodal"),
        }
    }

    /// Every entry of A⁻¹ on the pattern of L (module docs).
    pub fn selected_inverse(&self) -> SelectedInverse<'_> {
        let symbolic = self.supernodal();
        let factor = SupernodalLltRef::new(symbolic, &self.values);
        let supernodes = symbolic.n_supernodes();
        let mut owner = vec![0usize; self.len()];
        for s in 0..supernodes {
            let (b, e) = (symbolic.supernode_begin()[s], symbolic.supernode_end()[s]);
            owner[b..e].fill(s);
        }
        let mut z = SelectedInverse {
            symbolic,
            perm_inv: self.symbolic.perm().map(|p| p.arrays().1),
            owner,
            values: vec![0.0; self.values.len()],
        };
        for s in (0..supernodes).rev() {
            let node = factor.supernode(s);
            let pattern = node.pattern();
            let l = node.val();
            let (cols, below) = (l.ncols(), pattern.len());
            let l11 = l.submatrix(0, 0, cols, cols);
            // Yᵀ = L₁₁⁻ᵀ L₂₁ᵀ.
            let mut yt = l.submatrix(cols, 0, below, cols).transpose().to_owned();
            solve_upper_triangular_in_place(l11.transpose(), yt.as_mut(), Par::Seq);
            let zpp = z.gather(pattern);
            let mut z21 = Mat::<f64>::zeros(below, cols);
            matmul(
                z21.as_mut(),
                Accum::Replace,
                zpp.as_ref(),
                yt.transpose(),
                -1.0,
                Par::Seq,
            );
            let mut l11_inv = Mat::<f64>::identity(cols, cols);
            solve_lower_triangular_in_place(l11, l11_inv.as_mut(), Par::Seq);
            let mut z11 = Mat::<f64>::zeros(cols, cols);
            matmul(
                z11.as_mut(),
                Accum::Replace,
                l11_inv.transpose(),
                l11_inv.as_ref(),
                1.0,
                Par::Seq,
            );
            matmul(
                z11.as_mut(),
                Accum::Add,
                yt.as_ref(),
                z21.as_ref(),
                -1.0,
                Par::Seq,
            );
            let at = symbolic.col_ptr_for_val()[s];
            let block = &mut z.values[at..at + (cols + below) * cols];
            for c in 0..cols {
                let column = &mut block[c * (cols + below)..(c + 1) * (cols + below)];
                for r in 0..cols {
                    column[r] = z11[(r, c)];
                }
                for r in 0..below {
                    column[cols + r] = z21[(r, c)];
                }
            }
        }
        z
    }
}

/// The entries of A⁻¹ on the pattern of A's Cholesky factor.
pub struct SelectedInverse<'a> {
    symbolic: &'a SymbolicSupernodalCholesky<usize>,
    /// Original index → factored (permuted) index.
    perm_inv: Option<&'a [usize]>,
    /// The supernode of each factored column.
    owner: Vec<usize>,
    values: Vec<f64>,
}

impl SelectedInverse<'_> {
    /// Position of factored entry (r, c), r ≥ c, in `values` (None off the pattern).
    fn position(&self, r: usize, c: usize) -> Option<usize> {
        let s = self.owner[c];
        let (b, e) = (
            self.symbolic.supernode_begin()[s],
            self.symbolic.supernode_end()[s],
        );
        let rows = e - b + self.symbolic.nnz_per_super()[s];
        let row = if r < e {
            r - b
        } else {
            e - b
                + self
                    .symbolic
                    .supernode(s)
                    .pattern()
                    .binary_search(&r)
                    .ok()?
        };
        Some(self.symbolic.col_ptr_for_val()[s] + (c - b) * rows + row)
    }

    /// (A⁻¹)_ij in the original indexing; None where it is not on the factor's pattern.
    pub fn get(&self, i: usize, j: usize) -> Option<f64> {
        let (i, j) = match self.perm_inv {
            Some(inv) => (inv[i], inv[j]),
            None => (i, j),
        };
        let (r, c) = if i >= j { (i, j) } else { (j, i) };
        self.position(r, c).map(|at| self.values[at])
    }

    /// Z_PP among the (sorted, factored) rows P of a supernode, from the later supernodes
    /// that hold them: P's tail from a supernode's first column on lies in its rows.
    fn gather(&self, pattern: &[usize]) -> Mat<f64> {
        let n = pattern.len();
        let mut zpp = Mat::<f64>::zeros(n, n);
        let mut j = 0;
        while j < n {
            let s = self.owner[pattern[j]];
            let e = self.symbolic.supernode_end()[s];
            let run_end = j + pattern[j..].partition_point(|&c| c < e);
            for jj in j..run_end {
                for ii in jj..n {
                    let at = self
                        .position(pattern[ii], pattern[jj])
                        .expect("the pattern of a supernode's ancestors holds its rows");
                    zpp[(ii, jj)] = self.values[at];
                    zpp[(jj, ii)] = self.values[at];
                }
            }
            j = run_end;
        }
        zpp
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A sparse SPD matrix on a ragged 2D-grid-like pattern, and its dense twin.
    fn example(n: usize) -> (Vec<(usize, usize, f64)>, DMatrix<f64>) {
        let mut entries = Vec::new();
        let mut dense = DMatrix::zeros(n, n);
        for c in 0..n {
            for r in 0..=c {
                let near = c - r == 1 || c - r == 7 || (c - r == 3 && c % 2 == 0);
                let v = if r == c {
                    6.0 + (c % 4) as f64 * 0.5
                } else if near {
                    ((r * 7 + c * 3) % 5) as f64 * 0.2 - 0.4
                } else {
                    continue;
                };
                // Split each entry in two to exercise the summing of repeats.
                entries.push((r, c, 0.25 * v));
                entries.push((r, c, 0.75 * v));
                dense[(r, c)] = v;
                dense[(c, r)] = v;
            }
        }
        (entries, dense)
    }

    /// The sparse solve of A x = b against nalgebra's dense Cholesky, b_i = sin(0.37 i).
    fn assert_solves_like_dense(chol: &SparseCholesky, dense: &DMatrix<f64>) {
        let n = dense.nrows();
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut x = b.clone();
        chol.solve(&mut x);
        let reference = dense
            .clone()
            .cholesky()
            .unwrap()
            .solve(&nalgebra::DVector::from_vec(b));
        for i in 0..n {
            assert!((x[i] - reference[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn solve_and_selected_inverse_match_dense() {
        let n = 60;
        let (entries, dense) = example(n);
        let chol = SparseCholesky::new(n, entries, "test").unwrap();
        assert_solves_like_dense(&chol, &dense);
        let z = chol.selected_inverse();
        let inv = dense.clone().try_inverse().unwrap();
        let mut checked = 0;
        for r in 0..n {
            for c in 0..n {
                if let Some(v) = z.get(r, c) {
                    assert!((v - inv[(r, c)]).abs() < 1e-12, "({r}, {c})");
                    checked += 1;
                }
                // The pattern of L holds the pattern of A.
                if dense[(r, c)] != 0.0 {
                    assert!(z.get(r, c).is_some(), "({r}, {c}) of A off L's pattern");
                }
            }
        }
        assert!(checked >= n);
    }

    #[test]
    fn refactoring_gives_the_new_matrix_with_the_same_or_another_pattern() {
        let n = 30;
        let (entries, dense) = example(n);
        let mut chol = SparseCholesky::new(n, entries.clone(), "test").unwrap();
        // Same pattern, new values: the diagonal doubled.
        let doubled: Vec<_> = entries
            .iter()
            .map(|&(r, c, v)| (r, c, if r == c { 2.0 * v } else { v }))
            .collect();
        chol.refactor(doubled, "test").unwrap();
        assert_solves_like_dense(&chol, &(&dense + DMatrix::from_diagonal(&dense.diagonal())));
        // Another pattern: the diagonal alone.
        let diagonal: Vec<_> = entries.iter().copied().filter(|e| e.0 == e.1).collect();
        chol.refactor(diagonal, "test").unwrap();
        assert_solves_like_dense(&chol, &DMatrix::from_diagonal(&dense.diagonal()));
    }

    #[test]
    fn an_indefinite_matrix_is_refused() {
        let entries = vec![(0, 0, 1.0), (0, 1, 2.0), (1, 1, 1.0)];
        assert!(matches!(
            SparseCholesky::new(2, entries, "test"),
            Err(Error::NotPositiveDefinite { what: "test" })
        ));
    }
}
