//! Multivariate Gaussian N(μ, P) with checked construction.
//!
//! log N(x; μ, P) = -½ (n ln 2π + ln det P + (x - μ)ᵀ P⁻¹ (x - μ)), evaluated through the
//! Cholesky factor P = L Lᵀ (never an explicit inverse). Samples are μ + L z, z ~ N(0, I).

use crate::error::{Error, Result};
use nalgebra::allocator::Allocator;
use nalgebra::{Cholesky, DefaultAllocator, Dim, OMatrix, OVector};
use rand::Rng;
use rand_distr::StandardNormal;
use std::f64::consts::TAU;

/// Relative tolerance of the symmetry check: |P - Pᵀ| ≤ tol · max(1, max |P|).
pub const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// Checks that a covariance is finite and symmetric; returns its Cholesky factor if it is
/// also positive definite.
pub fn check_covariance<D: Dim>(
    what: &'static str,
    cov: &OMatrix<f64, D, D>,
) -> Result<Cholesky<f64, D>>
where
    DefaultAllocator: Allocator<D, D>,
{
    if cov.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite { what });
    }
    let scale = cov.amax().max(1.0);
    if (cov - cov.transpose()).amax() > SYMMETRY_TOLERANCE * scale {
        return Err(Error::NotSymmetric { what });
    }
    Cholesky::new(cov.clone()).ok_or(Error::NotPositiveDefinite { what })
}

/// A Gaussian belief N(mean, cov) whose covariance is known to be symmetric positive definite.
#[derive(Debug, Clone)]
pub struct Gaussian<D: Dim>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    mean: OVector<f64, D>,
    cov: OMatrix<f64, D, D>,
    /// The Cholesky factor L of the covariance (zero above the diagonal), kept once.
    lower: OMatrix<f64, D, D>,
    /// -½ (n ln 2π + ln det P), computed once.
    log_normalizer: f64,
}

impl<D: Dim> Gaussian<D>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// N(mean, cov); fails if the sizes differ, a value is not finite, or `cov` is not
    /// symmetric positive definite.
    pub fn new(mean: OVector<f64, D>, cov: OMatrix<f64, D, D>) -> Result<Self> {
        if cov.nrows() != mean.len() {
            return Err(Error::DimensionMismatch {
                what: "Gaussian covariance",
                expected: mean.len(),
                got: cov.nrows(),
            });
        }
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "Gaussian mean",
            });
        }
        let lower = check_covariance("Gaussian covariance", &cov)?.unpack();
        let log_det = 2.0 * lower.diagonal().map(f64::ln).sum();
        let log_normalizer = -0.5 * (mean.len() as f64 * TAU.ln() + log_det);
        Ok(Self {
            mean,
            cov,
            lower,
            log_normalizer,
        })
    }

    /// The mean μ.
    pub fn mean(&self) -> &OVector<f64, D> {
        &self.mean
    }

    /// The covariance P.
    pub fn cov(&self) -> &OMatrix<f64, D, D> {
        &self.cov
    }

    /// The dimension n.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Squared Mahalanobis distance dᵀ P⁻¹ d of a residual d = x ⊖ μ.
    pub fn mahalanobis_squared(&self, residual: &OVector<f64, D>) -> f64 {
        let solved = self.lower.solve_lower_triangular(residual);
        solved.map_or(f64::INFINITY, |v| v.norm_squared())
    }

    /// log N(x; μ, P) of a residual d = x ⊖ μ, so that callers difference angles themselves.
    pub fn log_pdf_of_residual(&self, residual: &OVector<f64, D>) -> f64 {
        self.log_normalizer - 0.5 * self.mahalanobis_squared(residual)
    }

    /// log N(x; μ, P) for a Euclidean x.
    pub fn log_pdf(&self, x: &OVector<f64, D>) -> f64 {
        self.log_pdf_of_residual(&(x - &self.mean))
    }

    /// One draw μ + L z with z ~ N(0, I).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> OVector<f64, D> {
        let (rows, cols) = self.mean.shape_generic();
        let z = OVector::<f64, D>::from_fn_generic(rows, cols, |_, _| rng.sample(StandardNormal));
        &self.mean + &self.lower * z
    }
}

/// P raised to dominate `floor` in the Loewner order: floor + (P - floor)₊, where (A)₊
/// clips A's negative eigenvalues to 0. Equals P (symmetrized) when P ⪰ floor already —
/// the usual case, settled by a Cholesky factorization instead of an eigendecomposition.
/// With floor = f·I it raises every eigenvalue of P to at least f.
pub fn raise_to<D>(p: &OMatrix<f64, D, D>, floor: &OMatrix<f64, D, D>) -> OMatrix<f64, D, D>
where
    D: nalgebra::DimSub<nalgebra::U1>,
    DefaultAllocator:
        Allocator<D, D> + Allocator<D> + Allocator<nalgebra::DimDiff<D, nalgebra::U1>>,
{
    let sym = (p + p.transpose()) * 0.5;
    let d = &sym - floor;
    if d.clone().cholesky().is_some() {
        return sym;
    }
    let eig = nalgebra::SymmetricEigen::new(d);
    if eig.eigenvalues.iter().all(|&l| l >= 0.0) {
        return sym;
    }
    let clipped = eig.eigenvalues.map(|l| l.max(0.0));
    floor + &eig.eigenvectors * OMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose()
}

/// Split covariance intersection's weight (Julier & Uhlmann, "Using covariance
/// intersection for SLAM", Robotics and Autonomous Systems 55, 2007): an estimate N(a, A)
/// is updated with z = h(a, b) + v, where b ~ N(b̂, B) is correlated with a by an unknown
/// cross-covariance and v ~ N(0, R) is independent of both. For every ω in (0, 1),
/// blockdiag(A/ω, B/(1 − ω)) bounds the true joint covariance from above, so the update
/// with it is consistent whatever the correlation. Returns the ω of the grid 0.05, 0.10,
/// …, 0.95 whose linearized posterior information about a, ω A⁻¹ + H_aᵀ (R + Q/(1 − ω))⁻¹
/// H_a with Q = H_b B H_bᵀ, has the largest determinant (the smallest posterior volume).
pub fn intersection_weight<const N: usize>(
    a: &nalgebra::SMatrix<f64, N, N>,
    h_a: &nalgebra::SMatrix<f64, 2, N>,
    q: &nalgebra::Matrix2<f64>,
    r: &nalgebra::Matrix2<f64>,
) -> Result<f64>
where
    nalgebra::Const<N>: nalgebra::DimMin<nalgebra::Const<N>, Output = nalgebra::Const<N>>,
{
    let a_info = a.try_inverse().ok_or(Error::NotPositiveDefinite {
        what: "covariance intersection: the estimate's covariance",
    })?;
    let mut best = (f64::NEG_INFINITY, 0.5);
    for k in 1..20 {
        let omega = 0.05 * k as f64;
        let Some(s_inv) = (r + q / (1.0 - omega)).try_inverse() else {
            continue;
        };
        let volume = (a_info * omega + h_a.transpose() * s_inv * h_a).determinant();
        if volume > best.0 {
            best = (volume, omega);
        }
    }
    Ok(best.1)
}
