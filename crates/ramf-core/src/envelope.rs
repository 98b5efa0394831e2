//! Symmetric positive definite matrices stored by their lower envelope (profile, skyline):
//! row r keeps the columns first[r] ..= r. The Cholesky factor L of A = L Lᵀ has the same
//! envelope (no fill outside it), and so does the part of A⁻¹ that Takahashi's recurrence
//! needs (Takahashi, Fagan & Chen 1973):
//!
//!   Z_ji = (δ_ij / L_jj - Σ_{k>j} L_kj Z_ki) / L_jj,   for j ≤ i, j from the last row up,
//!
//! which gives every entry of Z = A⁻¹ inside the envelope in O(Σ_j (column j's length)²),
//! the cost of the factorization, without forming the dense inverse.

use crate::error::{Error, Result};

/// A symmetric matrix by its lower envelope.
#[derive(Debug, Clone)]
pub struct Envelope {
    first: Vec<usize>,
    /// Start of row r's entries in `values`; row r holds columns first[r] ..= r.
    start: Vec<usize>,
    values: Vec<f64>,
}

impl Envelope {
    /// A zero matrix whose row r spans columns first[r] ..= r (first[r] ≤ r).
    pub fn zeros(first: Vec<usize>) -> Self {
        let mut start = Vec::with_capacity(first.len() + 1);
        let mut size = 0;
        for (r, &f) in first.iter().enumerate() {
            assert!(f <= r, "envelope: first column after the diagonal");
            start.push(size);
            size += r - f + 1;
        }
        start.push(size);
        Self {
            first,
            start,
            values: vec![0.0; size],
        }
    }

    /// The order n.
    pub fn len(&self) -> usize {
        self.first.len()
    }

    /// Whether the matrix is 0 × 0.
    pub fn is_empty(&self) -> bool {
        self.first.is_empty()
    }

    /// Stored entries (the memory is eight bytes each).
    pub fn stored(&self) -> usize {
        self.values.len()
    }

    fn index(&self, r: usize, c: usize) -> Option<usize> {
        let (r, c) = if r >= c { (r, c) } else { (c, r) };
        (c >= self.first[r]).then(|| self.start[r] + c - self.first[r])
    }

    /// A_rc (symmetric; 0 outside the envelope).
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.index(r, c).map_or(0.0, |i| self.values[i])
    }

    /// A_rc += v (and A_cr, the same entry); (r, c) must lie inside the envelope.
    pub fn add(&mut self, r: usize, c: usize, v: f64) {
        let i = self
            .index(r, c)
            .expect("envelope: entry outside the profile");
        self.values[i] += v;
    }

    fn row(&self, r: usize) -> &[f64] {
        &self.values[self.start[r]..self.start[r + 1]]
    }

    /// The Cholesky factor L (A = L Lᵀ) in the same envelope.
    pub fn cholesky(&self, what: &'static str) -> Result<Cholesky> {
        let mut l = self.clone();
        for r in 0..l.len() {
            let fr = l.first[r];
            for c in fr..=r {
                let fc = l.first[c];
                let from = fr.max(fc);
                let (row_r, row_c) = (l.start[r], l.start[c]);
                let mut sum = l.values[row_r + c - fr];
                for k in from..c {
                    sum -= l.values[row_r + k - fr] * l.values[row_c + k - fc];
                }
                if c < r {
                    let diag = l.values[l.start[c + 1] - 1];
                    l.values[row_r + c - fr] = sum / diag;
                } else if sum > 0.0 && sum.is_finite() {
                    l.values[row_r + c - fr] = sum.sqrt();
                } else {
                    return Err(Error::NotPositiveDefinite { what });
                }
            }
        }
        Ok(Cholesky { l })
    }
}

/// A = L Lᵀ, L in envelope storage.
#[derive(Debug, Clone)]
pub struct Cholesky {
    l: Envelope,
}

impl Cholesky {
    fn diag(&self, r: usize) -> f64 {
        self.l.values[self.l.start[r + 1] - 1]
    }

    /// x with A x = b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let n = self.l.len();
        let mut x = b.to_vec();
        for r in 0..n {
            let fr = self.l.first[r];
            let row = self.l.row(r);
            let mut sum = x[r];
            for c in fr..r {
                sum -= row[c - fr] * x[c];
            }
            x[r] = sum / self.diag(r);
        }
        for r in (0..n).rev() {
            x[r] /= self.diag(r);
            let fr = self.l.first[r];
            let row = self.l.row(r);
            for c in fr..r {
                x[c] -= row[c - fr] * x[r];
            }
        }
        x
    }

    /// Every entry of A⁻¹ inside the envelope (Takahashi's recurrence, module docs).
    pub fn selected_inverse(&self) -> Envelope {
        let l = &self.l;
        let n = l.len();
        // Column j of L below the diagonal: rows k > j with first[k] ≤ j, and L_kj.
        let mut below: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for k in 0..n {
            let fk = l.first[k];
            for (j, &v) in (fk..k).zip(l.row(k)) {
                below[j].push((k, v));
            }
        }
        let mut z = Envelope::zeros(l.first.clone());
        for j in (0..n).rev() {
            let d = self.diag(j);
            // Rows i ≥ j whose envelope reaches column j, from the bottom up.
            let mut rows: Vec<usize> = below[j].iter().map(|&(k, _)| k).collect();
            rows.reverse();
            rows.push(j);
            for i in rows {
                let mut sum = if i == j { 1.0 / d } else { 0.0 };
                for &(k, l_kj) in &below[j] {
                    sum -= l_kj * z.get(k, i);
                }
                let v = sum / d;
                let at = z.index(i, j).expect("inside the envelope");
                z.values[at] = v;
            }
        }
        z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A banded SPD matrix with a ragged profile, and its dense twin.
    fn example(n: usize) -> (Envelope, DMatrix<f64>) {
        let first: Vec<usize> = (0..n).map(|r| r.saturating_sub(1 + r % 3)).collect();
        let mut e = Envelope::zeros(first.clone());
        let mut d = DMatrix::zeros(n, n);
        for r in 0..n {
            for c in first[r]..=r {
                let v = if r == c {
                    4.0 + r as f64 * 0.1
                } else {
                    ((r * 7 + c * 3) % 5) as f64 * 0.2 - 0.4
                };
                e.add(r, c, v);
                d[(r, c)] = v;
                d[(c, r)] = v;
            }
        }
        (e, d)
    }

    #[test]
    fn cholesky_solve_and_selected_inverse_match_dense() {
        let (e, d) = example(40);
        let chol = e.cholesky("test").unwrap();
        let b: Vec<f64> = (0..40).map(|i| (i as f64 * 0.37).sin()).collect();
        let x = chol.solve(&b);
        let dense_x = d
            .clone()
            .cholesky()
            .unwrap()
            .solve(&nalgebra::DVector::from_vec(b));
        for i in 0..40 {
            assert!((x[i] - dense_x[i]).abs() < 1e-12);
        }
        let z = chol.selected_inverse();
        let inv = d.try_inverse().unwrap();
        for r in 0..40 {
            for c in 0..=r {
                if z.index(r, c).is_some() {
                    assert!((z.get(r, c) - inv[(r, c)]).abs() < 1e-12, "({r}, {c})");
                }
            }
        }
    }

    #[test]
    fn an_indefinite_matrix_is_refused() {
        let mut e = Envelope::zeros(vec![0, 0]);
        e.add(0, 0, 1.0);
        e.add(1, 0, 2.0);
        e.add(1, 1, 1.0);
        assert!(e.cholesky("test").is_err());
    }
}
