//! The scaled unscented transform (Julier 2002; Van der Merwe 2004, eqs. 3.170-3.173).
//!
//! For x ~ N(x̄, P) of dimension n and λ = α²(n + κ) - n, the 2n + 1 sigma points are
//! X₀ = x̄, Xᵢ = x̄ ± (√((n + λ) P))ᵢ, with weights W₀⁽ᵐ⁾ = λ / (n + λ),
//! W₀⁽ᶜ⁾ = W₀⁽ᵐ⁾ + 1 - α² + β, Wᵢ⁽ᵐ⁾ = Wᵢ⁽ᶜ⁾ = 1 / (2(n + λ)). Propagated through y = f(x):
//! ȳ = Σ W⁽ᵐ⁾ Yᵢ, P_yy = Σ W⁽ᶜ⁾ (Yᵢ ⊖ ȳ)(Yᵢ ⊖ ȳ)ᵀ, P_xy = Σ W⁽ᶜ⁾ (Xᵢ ⊖ x̄)(Yᵢ ⊖ ȳ)ᵀ.
//! The mean and the difference ⊖ are supplied by a [`Space`], so that angles are averaged
//! and differenced on the circle.

use crate::error::{positive, Error, Result};
use crate::gaussian::check_covariance;
use crate::geometry::wrap_angle;
use nalgebra::allocator::Allocator;
use nalgebra::{DMatrix, DVector, DefaultAllocator, Dim, Matrix3, OMatrix, OVector, Vector3, U1};

/// The scaling parameters (α, β, κ) of the scaled unscented transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnscentedParameters {
    /// Spread of the sigma points around the mean, 0 < α ≤ 1. Small α keeps the points
    /// close to the mean, which matters in high dimension (fusion over hundreds of states).
    pub alpha: f64,
    /// Prior knowledge of the distribution; β = 2 is optimal for a Gaussian.
    pub beta: f64,
    /// Secondary scaling; κ = 0 is the usual choice (Julier's κ = 3 - n for small n).
    pub kappa: f64,
}

impl Default for UnscentedParameters {
    /// α = 1e-3, β = 2, κ = 0: Van der Merwe's defaults.
    fn default() -> Self {
        Self {
            alpha: 1e-3,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

impl UnscentedParameters {
    /// Checked construction: α > 0, β and κ finite.
    pub fn new(alpha: f64, beta: f64, kappa: f64) -> Result<Self> {
        positive("unscented alpha", alpha)?;
        if !beta.is_finite() || !kappa.is_finite() {
            return Err(Error::NonFinite {
                what: "unscented beta/kappa",
            });
        }
        Ok(Self { alpha, beta, kappa })
    }

    /// Checks these parameters as the option `key` (α > 0, β and κ finite).
    pub fn validate(&self, key: &str) -> Result<()> {
        Self::new(self.alpha, self.beta, self.kappa)
            .map(drop)
            .map_err(|e| Error::InvalidOption {
                key: key.into(),
                message: e.to_string(),
            })
    }

    /// λ = α²(n + κ) - n.
    pub fn lambda(&self, n: usize) -> f64 {
        let n = n as f64;
        self.alpha * self.alpha * (n + self.kappa) - n
    }

    /// n + λ: the sigma points sit at ±√(n + λ) standard deviations.
    pub fn spread(&self, n: usize) -> f64 {
        n as f64 + self.lambda(n)
    }
}

/// How points of a vector space are averaged and differenced, for vectors of any
/// dimension type (fixed-size ones keep the per-observation filters off the heap).
pub trait Space {
    /// The weighted mean of `points` (weights sum to one, may be negative).
    fn mean<D: Dim>(&self, points: &[OVector<f64, D>], weights: &[f64]) -> OVector<f64, D>
    where
        DefaultAllocator: Allocator<D>;
    /// The difference a ⊖ b.
    fn residual<D: Dim>(&self, a: &OVector<f64, D>, b: &OVector<f64, D>) -> OVector<f64, D>
    where
        DefaultAllocator: Allocator<D>;
}

/// ℝⁿ in which the listed components are angles: their mean is taken on the circle and
/// their differences are wrapped to (-π, π]. `Angles(&[])` is plain Euclidean space.
#[derive(Debug, Clone, Copy)]
pub struct Angles<'a>(pub &'a [usize]);

impl Space for Angles<'_> {
    fn mean<D: Dim>(&self, points: &[OVector<f64, D>], weights: &[f64]) -> OVector<f64, D>
    where
        DefaultAllocator: Allocator<D>,
    {
        let reference = &points[0];
        let mut mean = OVector::<f64, D>::zeros_generic(reference.shape_generic().0, U1);
        for (p, w) in points.iter().zip(weights) {
            // Σ w (p ⊖ reference), accumulated in place: no vector per point.
            for (i, (m, (a, b))) in mean
                .iter_mut()
                .zip(p.iter().zip(reference.iter()))
                .enumerate()
            {
                let d = if self.0.contains(&i) {
                    wrap_angle(a - b)
                } else {
                    a - b
                };
                *m += w * d;
            }
        }
        mean += reference;
        for &k in self.0 {
            mean[k] = wrap_angle(mean[k]);
        }
        mean
    }

    fn residual<D: Dim>(&self, a: &OVector<f64, D>, b: &OVector<f64, D>) -> OVector<f64, D>
    where
        DefaultAllocator: Allocator<D>,
    {
        let mut d = a - b;
        for &k in self.0 {
            d[k] = wrap_angle(d[k]);
        }
        d
    }
}

/// Euclidean space: no angular components.
pub const EUCLIDEAN: Angles<'static> = Angles(&[]);

/// n + λ for N(mean, cov), after checking that the sizes agree and n + λ > 0.
fn checked_spread<D: Dim>(
    params: &UnscentedParameters,
    mean: &OVector<f64, D>,
    cov: &OMatrix<f64, D, D>,
) -> Result<f64>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    let n = mean.len();
    if cov.nrows() != n || cov.ncols() != n {
        return Err(Error::DimensionMismatch {
            what: "sigma point covariance",
            expected: n,
            got: cov.nrows(),
        });
    }
    let spread = params.spread(n);
    if spread <= 0.0 {
        return Err(Error::InvalidParameter {
            name: "unscented n + lambda",
            value: spread,
            reason: "must be > 0 (raise alpha or kappa)",
        });
    }
    Ok(spread)
}

/// The stacked Gaussian of independent parts: means end to end, covariances block-diagonal
/// (a state augmented with its noise, for one). `D` is the stacked dimension's type.
pub fn stack<D: Dim>(parts: &[(&[f64], &[f64])]) -> (OVector<f64, D>, OMatrix<f64, D, D>)
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    let d = D::from_usize(parts.iter().map(|(m, _)| m.len()).sum());
    let mut mean = OVector::<f64, D>::zeros_generic(d, U1);
    let mut cov = OMatrix::<f64, D, D>::zeros_generic(d, d);
    let mut at = 0;
    for (m, c) in parts {
        let k = m.len();
        mean.rows_mut(at, k).copy_from_slice(m);
        cov.view_mut((at, at), (k, k)).copy_from_slice(c);
        at += k;
    }
    (mean, cov)
}

/// The 2n + 1 sigma points of N(x̄, P) with their mean and covariance weights.
#[derive(Debug, Clone)]
pub struct SigmaPoints<D: Dim>
where
    DefaultAllocator: Allocator<D>,
{
    /// X₀ = x̄, then x̄ + columns of √((n+λ)P), then x̄ - columns.
    pub points: Vec<OVector<f64, D>>,
    pub weights_mean: Vec<f64>,
    pub weights_cov: Vec<f64>,
    /// Whether the covariance had negative eigenvalues beyond round-off that were clipped
    /// to build the points (counted by the estimators as covariance repairs).
    pub repaired: bool,
}

impl<D: Dim> SigmaPoints<D>
where
    DefaultAllocator: Allocator<D> + Allocator<D, D>,
{
    /// Sigma points of N(mean, cov); `cov` must be symmetric positive definite.
    pub fn new(
        params: &UnscentedParameters,
        mean: &OVector<f64, D>,
        cov: &OMatrix<f64, D, D>,
    ) -> Result<Self> {
        let spread = checked_spread(params, mean, cov)?;
        let root = check_covariance("sigma point covariance", &(cov * spread))?.unpack();
        Ok(Self::from_root(params, mean, &root))
    }

    /// Sigma points of N(mean, cov) for a positive *semi*definite `cov` (a known start
    /// pose, noise-free control components): the square root is the Cholesky factor where
    /// P is definite, else from the symmetric eigendecomposition P = V Λ Vᵀ, √P = V √Λ,
    /// with round-off negatives clipped to 0. Any root L with L Lᵀ = P gives the same
    /// transform's moments.
    pub fn new_semidefinite(
        params: &UnscentedParameters,
        mean: &OVector<f64, D>,
        cov: &OMatrix<f64, D, D>,
    ) -> Result<Self> {
        let spread = checked_spread(params, mean, cov)?;
        // Cholesky where it succeeds (the usual case, and cheaper); the eigen-root otherwise.
        let mut repaired = false;
        let root = match cov.clone().cholesky() {
            Some(c) => c.unpack(),
            None => {
                // The rare path: the eigendecomposition in dynamic storage.
                let (r, c) = cov.shape_generic();
                let dynamic = DMatrix::from_iterator(r.value(), c.value(), cov.iter().copied());
                let (root, clipped) = psd_root("sigma point covariance", &dynamic)?;
                repaired = clipped;
                OMatrix::<f64, D, D>::from_iterator_generic(r, c, root.iter().copied())
            }
        } * spread.sqrt();
        Ok(Self {
            repaired,
            ..Self::from_root(params, mean, &root)
        })
    }

    fn from_root(
        params: &UnscentedParameters,
        mean: &OVector<f64, D>,
        root: &OMatrix<f64, D, D>,
    ) -> Self {
        let n = mean.len();
        let lambda = params.lambda(n);
        let spread = params.spread(n);
        let mut points = Vec::with_capacity(2 * n + 1);
        points.push(mean.clone());
        points.extend(root.column_iter().map(|c| mean + c));
        points.extend(root.column_iter().map(|c| mean - c));
        let w = 0.5 / spread;
        let mut weights_mean = vec![w; 2 * n + 1];
        let mut weights_cov = weights_mean.clone();
        weights_mean[0] = lambda / spread;
        weights_cov[0] = lambda / spread + 1.0 - params.alpha * params.alpha + params.beta;
        Self {
            points,
            weights_mean,
            weights_cov,
            repaired: false,
        }
    }

    /// The mean x̄ the points were built around.
    pub fn center(&self) -> &OVector<f64, D> {
        &self.points[0]
    }
}

/// Relative size below which an eigenvalue of a PSD matrix counts as zero.
const PSD_TOLERANCE: f64 = 1e-12;

/// The symmetric square root factor V √Λ of a 3 × 3 positive semidefinite matrix (FastSLAM
/// 2.0 draws each particle's pose with one), on the stack; where the eigensolver's result
/// fails [`symmetric_eigen`]'s checks, that routine decides (its accurate fallback, its
/// errors).
pub fn psd_sqrt(what: &'static str, cov: &Matrix3<f64>) -> Result<Matrix3<f64>> {
    let sym = 0.5 * (cov + cov.transpose());
    let checked = cov
        .iter()
        .all(|v| v.is_finite())
        .then(|| nalgebra::SymmetricEigen::new(sym))
        .filter(|eig| {
            reproduces(&eig.eigenvectors, &eig.eigenvalues, &sym)
                && definite_enough(eig.eigenvalues.iter())
        });
    let (mut root, values) = match checked {
        Some(eig) => (eig.eigenvectors, eig.eigenvalues),
        None => {
            let eig = symmetric_eigen(what, &DMatrix::from_column_slice(3, 3, cov.as_slice()))?;
            (
                Matrix3::from_iterator(eig.eigenvectors.iter().copied()),
                Vector3::from_iterator(eig.eigenvalues.iter().copied()),
            )
        }
    };
    for (mut col, &l) in root.column_iter_mut().zip(values.iter()) {
        col *= l.max(0.0).sqrt();
    }
    Ok(root)
}

/// [`psd_sqrt`] of any size, and whether eigenvalues below round-off (-1e-12 of the
/// largest) had to be clipped: a repair of a covariance that lost definiteness.
fn psd_root(what: &'static str, cov: &DMatrix<f64>) -> Result<(DMatrix<f64>, bool)> {
    let eig = symmetric_eigen(what, cov)?;
    let largest = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let clipped = eig.eigenvalues.iter().any(|&l| l < -1e-12 * largest);
    let mut root = eig.eigenvectors;
    for (mut col, &l) in root.column_iter_mut().zip(eig.eigenvalues.iter()) {
        col *= l.max(0.0).sqrt();
    }
    Ok((root, clipped))
}

/// P⁺ B for a positive semidefinite P: by Cholesky where P is well enough conditioned
/// (every pivot above 1e-12 of the largest diagonal entry), else by the pseudo-inverse.
/// Cholesky first also sidesteps nalgebra's symmetric eigensolver, which on some
/// matrices pairs eigenvalues with the wrong eigenvectors (dimforge/nalgebra#1109; seen
/// here breaking UKF-SLAM's regression).
pub fn psd_solve(what: &'static str, p: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let scale = p.diagonal().amax();
    if let Some(c) = p.clone().cholesky() {
        if c.l_dirty()
            .diagonal()
            .iter()
            .all(|&d| d * d > PSD_TOLERANCE * scale)
        {
            return Ok(c.solve(b));
        }
    }
    Ok(psd_pseudo_inverse(what, p)? * b)
}

/// The Moore-Penrose pseudo-inverse P⁺ of a positive semidefinite matrix (eigenvalues
/// below 1e-12 of the largest count as zero).
pub fn psd_pseudo_inverse(what: &'static str, cov: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let eig = symmetric_eigen(what, cov)?;
    let largest = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b));
    let inv = eig.eigenvalues.map(|l| {
        if l > PSD_TOLERANCE * largest && l > 0.0 {
            1.0 / l
        } else {
            0.0
        }
    });
    Ok(&eig.eigenvectors * DMatrix::from_diagonal(&inv) * eig.eigenvectors.transpose())
}

fn symmetric_eigen(
    what: &'static str,
    cov: &DMatrix<f64>,
) -> Result<nalgebra::SymmetricEigen<f64, nalgebra::Dyn>> {
    if cov.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite { what });
    }
    let sym = 0.5 * (cov + cov.transpose());
    let eig = nalgebra::SymmetricEigen::new(sym.clone());
    let eig = if reproduces(&eig.eigenvectors, &eig.eigenvalues, &sym) {
        eig
    } else {
        accurate_eigen(what, &sym)?
    };
    match definite_enough(eig.eigenvalues.iter()) {
        true => Ok(eig),
        false => Err(Error::NotPositiveDefinite { what }),
    }
}

/// Whether V Λ Vᵀ gives `sym` back to 1e-8 of its largest entry. nalgebra's eigensolver
/// (the fast path) sometimes does not: it may pair eigenvalues with the wrong eigenvectors
/// (dimforge/nalgebra#1109, seen on a badly scaled rank-2 3 × 3, FastSLAM 2.0's proposal
/// on Victoria Park), and its closed-form 2 × 2 step loses eight digits of an eigenvector
/// when two eigenvalues nearly coincide (a rank-2 unicycle motion prior, relative error
/// 2e-8; `experiments/random_worlds.py` world 157, the regression test in
/// `crates/ramf-core/tests/core_math.rs`).
fn reproduces<D: Dim>(
    vectors: &OMatrix<f64, D, D>,
    values: &OVector<f64, D>,
    sym: &OMatrix<f64, D, D>,
) -> bool
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    let back = vectors * OMatrix::from_diagonal(values) * vectors.transpose();
    (back - sym).amax() <= 1e-8 * sym.amax().max(f64::MIN_POSITIVE)
}

/// The decomposition by faer's self-adjoint eigensolver (backward stable), where
/// nalgebra's fails [`reproduces`]; refused if even it does not reproduce the matrix.
fn accurate_eigen(
    what: &'static str,
    sym: &DMatrix<f64>,
) -> Result<nalgebra::SymmetricEigen<f64, nalgebra::Dyn>> {
    let n = sym.nrows();
    let evd = faer::Mat::<f64>::from_fn(n, n, |i, j| sym[(i, j)])
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|_| Error::NotPositiveDefinite { what })?;
    let (u, s) = (evd.U(), evd.S());
    let eigenvectors = DMatrix::from_fn(n, n, |i, j| u[(i, j)]);
    let eigenvalues = DVector::from_fn(n, |i, _| s[i]);
    match reproduces(&eigenvectors, &eigenvalues, sym) {
        true => Ok(nalgebra::SymmetricEigen {
            eigenvectors,
            eigenvalues,
        }),
        false => Err(Error::NotPositiveDefinite { what }),
    }
}

/// Long joint-filter runs accumulate round-off in P (P - Cᵀ C, hundreds of states, many
/// updates); its blocks may then carry small negative eigenvalues. Down to -1e-3 of the
/// largest they are clipped to 0 by the callers (a bounded repair); below, a real fault.
fn definite_enough<'a>(eigenvalues: impl Iterator<Item = &'a f64> + Clone) -> bool {
    let largest = eigenvalues.clone().fold(0.0f64, |a, &b| a.max(b.abs()));
    eigenvalues
        .into_iter()
        .all(|&l| l >= -1e-3 * largest.max(f64::MIN_POSITIVE))
}

/// The moments of y = f(x) estimated by the unscented transform.
#[derive(Debug, Clone)]
pub struct Transformed<Dx: Dim, Dy: Dim>
where
    DefaultAllocator: Allocator<Dy> + Allocator<Dy, Dy> + Allocator<Dx, Dy>,
{
    /// ȳ
    pub mean: OVector<f64, Dy>,
    /// P_yy
    pub cov: OMatrix<f64, Dy, Dy>,
    /// P_xy (input residuals × output residuals)
    pub cross_cov: OMatrix<f64, Dx, Dy>,
}

/// Propagates sigma points through `f`: x-residuals in `input`, y-mean and residuals in `output`.
pub fn unscented_transform<Dx: Dim, Dy: Dim>(
    sigma: &SigmaPoints<Dx>,
    f: impl Fn(&OVector<f64, Dx>) -> OVector<f64, Dy>,
    input: &impl Space,
    output: &impl Space,
) -> Transformed<Dx, Dy>
where
    DefaultAllocator:
        Allocator<Dx> + Allocator<Dx, Dx> + Allocator<Dy> + Allocator<Dy, Dy> + Allocator<Dx, Dy>,
{
    let ys: Vec<OVector<f64, Dy>> = sigma.points.iter().map(f).collect();
    let mean = output.mean(&ys, &sigma.weights_mean);
    let (nx, ny) = (sigma.center().shape_generic().0, mean.shape_generic().0);
    let mut cov = OMatrix::<f64, Dy, Dy>::zeros_generic(ny, ny);
    let mut cross_cov = OMatrix::<f64, Dx, Dy>::zeros_generic(nx, ny);
    for ((x, y), w) in sigma.points.iter().zip(&ys).zip(&sigma.weights_cov) {
        let dy = output.residual(y, &mean);
        let dx = input.residual(x, sigma.center());
        cov.ger(*w, &dy, &dy, 1.0);
        cross_cov.ger(*w, &dx, &dy, 1.0);
    }
    Transformed {
        mean,
        cov,
        cross_cov,
    }
}
