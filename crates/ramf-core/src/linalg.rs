//! Small linear-algebra helpers shared by the filters: sub-blocks of a covariance by index,
//! symmetrization in place.

use nalgebra::DMatrix;

/// The rows `rows` and columns `cols` of P.
pub fn block(cov: &DMatrix<f64>, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols.len(), |i, j| cov[(rows[i], cols[j])])
}

/// The columns `cols` of P (all rows).
pub fn columns(cov: &DMatrix<f64>, cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(cov.nrows(), cols.len(), |i, j| cov[(i, cols[j])])
}

/// P ← (P + Pᵀ) / 2 without a temporary (P square).
pub fn symmetrize(p: &mut DMatrix<f64>) {
    for j in 0..p.ncols() {
        for i in 0..j {
            let mean = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = mean;
            p[(j, i)] = mean;
        }
    }
}
