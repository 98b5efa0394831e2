//! EKF-SLAM (Smith, Self & Cheeseman 1990; Thrun et al., *Probabilistic Robotics*, §10.2).
//!
//! Prediction: x ← f(x, u); P_xx ← F_x P_xx F_xᵀ + F_u M F_uᵀ; P_xm ← F_x P_xm.
//! Update with z of landmark j: ν = z ⊖ h(x, f_j), H = [H_x H_f] on (pose, f_j),
//! S = H P Hᵀ + R, K = P Hᵀ S⁻¹, x ← x + K ν, P ← P - K S Kᵀ.
//! New landmark: f = g(x, z), P_ff = G_x P_xx G_xᵀ + G_z R G_zᵀ, P_f,: = G_x P_x,:.

use super::joint::{JointSlam, JointState, Linearization, HEADING};
use super::kalman::ekf_update;
use super::{EstimatorOptions, Setup};
use crate::error::Result;
use crate::linalg::{block, columns};
use crate::models::{Control, RangeBearing};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

/// First-order linearization: the EKF.
#[derive(Debug, Clone, Copy, Default)]
pub struct Extended;

/// EKF-SLAM.
pub type EkfSlam = JointSlam<Extended>;

/// EKF-SLAM for `setup`.
pub fn ekf_slam(setup: Setup, options: EstimatorOptions) -> Result<EkfSlam> {
    JointSlam::new(Extended, setup, options)
}

fn jacobian_block(state: &JointState, setup: &Setup, slot: usize) -> (Vector2<f64>, DMatrix<f64>) {
    let x = state.pose();
    let f = state.landmark_mean(slot);
    let (h_x, h_f) = setup.sensor.jacobians(&x, &f);
    let mut h = DMatrix::zeros(2, 5);
    h.view_mut((0, 0), (2, 3)).copy_from(&h_x);
    h.view_mut((0, 3), (2, 2)).copy_from(&h_f);
    (setup.sensor.expected(&x, &f), h)
}

impl Linearization for Extended {
    fn name(&self) -> &'static str {
        "ekf"
    }

    fn predict(&self, state: &mut JointState, setup: &Setup, control: &Control) -> Result<()> {
        let x = state.pose();
        let (j_x, j_u) = setup.motion.jacobians(&x, control);
        let n = state.mean.len();
        let q = setup.motion.process_noise(&j_u);
        let p_xx = j_x * state.pose_cov() * j_x.transpose() + q;
        let p_xm = j_x * state.cov.view((0, 3), (3, n - 3));
        let p_xm = DMatrix::from_column_slice(3, n - 3, p_xm.as_slice());
        state.set_pose(&setup.motion.apply(&x, control), &p_xx, &p_xm);
        Ok(())
    }

    fn innovation(
        &self,
        state: &JointState,
        setup: &Setup,
        slot: usize,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Result<(Vector2<f64>, Matrix2<f64>)> {
        let (z_hat, h) = jacobian_block(state, setup, slot);
        let cols = JointState::pose_and_landmark(slot);
        let s = &h * block(&state.cov, &cols, &cols) * h.transpose();
        Ok((
            RangeBearing::residual(z, &z_hat),
            Matrix2::from_iterator(s.iter().copied()) + r,
        ))
    }

    fn update(
        &self,
        state: &mut JointState,
        setup: &Setup,
        slot: usize,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Result<()> {
        let (z_hat, h) = jacobian_block(state, setup, slot);
        let nu = RangeBearing::residual(z, &z_hat);
        let cols = JointState::pose_and_landmark(slot);
        let r = DMatrix::from_column_slice(2, 2, r.as_slice());
        ekf_update(
            &mut state.mean,
            &mut state.cov,
            &cols,
            &h,
            &DVector::from_column_slice(nu.as_slice()),
            &r,
            &[HEADING],
        )
    }

    fn initialize(
        &self,
        state: &JointState,
        setup: &Setup,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Result<(Vector2<f64>, Matrix2<f64>, DMatrix<f64>)> {
        let x = state.pose();
        let (g_x, g_z) = setup.sensor.inverse_jacobians(&x, z);
        let p_ff = g_x * state.pose_cov() * g_x.transpose() + g_z * r * g_z.transpose();
        let g_x = DMatrix::from_column_slice(2, 3, g_x.as_slice());
        let p_fx = g_x * columns(&state.cov, &[0, 1, 2]).transpose();
        Ok((
            setup.sensor.inverse(&x, z),
            0.5 * (p_ff + p_ff.transpose()),
            p_fx,
        ))
    }
}
