//! Kalman update kernels on a joint Gaussian N(x, P) whose measurement involves only the
//! states `cols` (the pose and one landmark, in SLAM).
//!
//! EKF (linearized): S = H P_aa Hᵀ + R, K = P_{:,a} Hᵀ S⁻¹.
//! UKF (unscented, local): sigma points over the states a = x\[cols\] give ẑ, P_zz and P_az;
//! the cross-covariance of z with every state follows by Gaussian regression on a,
//! P_{:,z} = P_{:,a} P_aa⁺ P_az — what a UT over the whole state gives (its sigma points
//! off the block move nothing that h reads), without 2n sigma points. S = P_zz + R.
//! Both: x ← x + K ν, P ← P - K S Kᵀ, written as P - Cᵀ C with C = L⁻¹ P_{z,:} (S = L Lᵀ),
//! which is symmetric to the last bit and never forms an inverse.

use crate::error::{Error, Result};
use crate::geometry::wrap_angle;
use crate::linalg::{block, columns};
use crate::unscented::{psd_solve, unscented_transform, Angles, SigmaPoints, UnscentedParameters};
use nalgebra::{DMatrix, DVector};

/// x ← x + K ν, P ← P - P_xz S⁻¹ P_xzᵀ for a cross-covariance P_xz (n × m) and S (m × m).
/// `angles` are the state components to wrap afterwards.
pub fn apply_gain(
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    cross: &DMatrix<f64>,
    s: &DMatrix<f64>,
    nu: &DVector<f64>,
    angles: &[usize],
) -> Result<()> {
    let chol = s.clone().cholesky().ok_or(Error::NotPositiveDefinite {
        what: "innovation covariance S",
    })?;
    let c =
        chol.l()
            .solve_lower_triangular(&cross.transpose())
            .ok_or(Error::NotPositiveDefinite {
                what: "innovation covariance S",
            })?;
    let w = chol
        .l()
        .solve_lower_triangular(nu)
        .ok_or(Error::NotPositiveDefinite {
            what: "innovation covariance S",
        })?;
    // K ν = P_xz S⁻¹ ν = Cᵀ (L⁻¹ ν).
    *mean += c.transpose() * w;
    for &k in angles {
        mean[k] = wrap_angle(mean[k]);
    }
    *cov -= c.transpose() * c;
    Ok(())
}

/// EKF update with the Jacobian block `h` (m × |cols|) of the measurement with respect to
/// x\[cols\], the innovation ν = z ⊖ h(x) and the noise R.
pub fn ekf_update(
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    cols: &[usize],
    h: &DMatrix<f64>,
    nu: &DVector<f64>,
    r: &DMatrix<f64>,
    angles: &[usize],
) -> Result<()> {
    let cross = columns(cov, cols) * h.transpose();
    let s = h * block(cov, cols, cols) * h.transpose() + r;
    apply_gain(mean, cov, &cross, &s, nu, angles)
}

/// An unscented innovation.
#[derive(Debug, Clone)]
pub struct Innovation {
    /// ν = z ⊖ ẑ
    pub nu: DVector<f64>,
    /// S = P_zz + R
    pub s: DMatrix<f64>,
    /// P_az
    pub cross: DMatrix<f64>,
    /// Whether P_aa had to be repaired to build the sigma points.
    pub repaired: bool,
}

/// The unscented innovation of z = h(x\[cols\]) + v.
/// `local_angles` index angles within x\[cols\]; `z_angles` within z.
#[allow(clippy::too_many_arguments)]
pub fn unscented_innovation(
    params: &UnscentedParameters,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    cols: &[usize],
    local_angles: &[usize],
    h: impl Fn(&DVector<f64>) -> DVector<f64>,
    z: &DVector<f64>,
    z_angles: &[usize],
    r: &DMatrix<f64>,
) -> Result<Innovation> {
    let a = DVector::from_iterator(cols.len(), cols.iter().map(|&c| mean[c]));
    let p_aa = block(cov, cols, cols);
    let sigma = SigmaPoints::new_semidefinite(params, &a, &p_aa)?;
    let zs = Angles(z_angles);
    let t = unscented_transform(&sigma, h, &Angles(local_angles), &zs);
    let nu = crate::unscented::Space::residual(&zs, z, &t.mean);
    Ok(Innovation {
        nu,
        s: t.cov + r,
        cross: t.cross_cov,
        repaired: sigma.repaired,
    })
}

/// UKF update: the innovation of [`unscented_innovation`], spread to every state by
/// regression on x\[cols\], then the gain applied. Returns whether P_aa was repaired.
#[allow(clippy::too_many_arguments)]
pub fn unscented_update(
    params: &UnscentedParameters,
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    cols: &[usize],
    local_angles: &[usize],
    h: impl Fn(&DVector<f64>) -> DVector<f64>,
    z: &DVector<f64>,
    z_angles: &[usize],
    r: &DMatrix<f64>,
    angles: &[usize],
) -> Result<bool> {
    let i = unscented_innovation(params, mean, cov, cols, local_angles, h, z, z_angles, r)?;
    let cross = regress(cov, cols, &i.cross)?;
    apply_gain(mean, cov, &cross, &i.s, &i.nu, angles)?;
    Ok(i.repaired)
}

/// P_{:,y} = P_{:,a} P_aa⁺ P_ay: the covariance of every state with y, given that of the
/// states a = x\[cols\] with y.
pub fn regress(cov: &DMatrix<f64>, cols: &[usize], p_ay: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let coefficients = psd_solve("regression block", &block(cov, cols, cols), p_ay)?;
    Ok(columns(cov, cols) * coefficients)
}
