//! UKF-SLAM: the joint pose-and-map Gaussian propagated by the scaled unscented transform
//! (Julier & Uhlmann 1997; Martinez-Cantin & Castellanos 2005), noise augmented.
//!
//! Prediction: sigma points over a = (x, y, θ, n_u) ~ N((x̂, 0), blockdiag(P_xx, M)) through
//! x' = f(x, u + n_u); the map's cross-covariances by regression on the pose,
//! P_x'm = P_x'x P_xx⁺ P_xm (landmarks do not move).
//! Update with z of landmark j: sigma points over (pose, f_j) through h, S = P_zz + R,
//! P_:,z by regression on (pose, f_j) (see `kalman`), then the Kalman gain.
//! New landmark: sigma points over (pose, v) ~ N((x̂, 0), blockdiag(P_xx, R)) through
//! f = g(x, z + v); P_f,: by regression on the pose.
//!
//! Each transform runs over the few states it reads (≤ 6), so the sigma-point spread is
//! that of a small UT whatever the map size.

use super::joint::{JointSlam, JointState, Linearization, HEADING};
use super::kalman::{self, regress};
use super::{EstimatorOptions, Setup};
use crate::error::{Error, Result};
use crate::geometry::Pose2;
use crate::linalg::block;
use crate::models::Control;
use crate::unscented::{
    psd_solve, stack, unscented_transform, Angles, SigmaPoints, UnscentedParameters, EUCLIDEAN,
};
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};
use std::f64::consts::PI;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The unscented transform as the linearization: the UKF. Counts the covariance blocks it
/// had to repair (negative eigenvalues clipped) to build sigma points.
#[derive(Debug)]
pub struct Unscented {
    pub params: UnscentedParameters,
    repairs: AtomicUsize,
}

impl Unscented {
    pub fn new(params: UnscentedParameters) -> Self {
        Self {
            params,
            repairs: AtomicUsize::new(0),
        }
    }

    fn count(&self, repaired: bool) {
        if repaired {
            self.repairs.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// UKF-SLAM.
pub type UkfSlam = JointSlam<Unscented>;

/// UKF-SLAM for `setup`, with the sigma-point scaling of `options.unscented`.
pub fn ukf_slam(setup: Setup, options: EstimatorOptions) -> Result<UkfSlam> {
    JointSlam::new(Unscented::new(options.unscented), setup, options)
}

const POSE: [usize; 3] = [0, 1, 2];

fn measure(setup: &Setup) -> impl Fn(&DVector<f64>) -> DVector<f64> + '_ {
    |a: &DVector<f64>| {
        let z = setup
            .sensor
            .expected(&Pose2::new(a[0], a[1], a[2]), &Vector2::new(a[3], a[4]));
        DVector::from_column_slice(z.as_slice())
    }
}

fn dmatrix2(m: &Matrix2<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(2, 2, m.as_slice())
}

impl Linearization for Unscented {
    fn name(&self) -> &'static str {
        "ukf"
    }

    fn predict(&self, state: &mut JointState, setup: &Setup, control: &Control) -> Result<()> {
        let n = state.mean.len();
        let (a, p_a) = stack(&[
            (
                state.pose().to_vector().as_slice(),
                state.pose_cov().as_slice(),
            ),
            (&[0.0; 3], setup.motion.control_covariance().as_slice()),
        ]);
        let sigma = SigmaPoints::new_semidefinite(&self.params, &a, &p_a)?;
        self.count(sigma.repaired);
        let f = |a: &DVector<f64>| {
            let u = control + Vector3::new(a[3], a[4], a[5]);
            let x = setup.motion.apply(&Pose2::new(a[0], a[1], a[2]), &u);
            DVector::from_column_slice(x.to_vector().as_slice())
        };
        let t = unscented_transform(&sigma, f, &Angles(&[HEADING]), &Angles(&[HEADING]));
        // P_x'm = (P_x'x P_xx⁺) P_xm, with P_x'x the pose rows of the transform's cross term.
        let p_xxnew = t.cross_cov.rows(0, 3).into_owned();
        let map: Vec<usize> = (3..n).collect();
        let p_xm = block(&state.cov, &POSE, &map);
        let pose_cov = DMatrix::from_column_slice(3, 3, state.pose_cov().as_slice());
        let gain = psd_solve("pose covariance", &pose_cov, &p_xxnew)?.transpose();
        let p_newm = gain * p_xm;
        let p_xx = Matrix3::from_iterator(t.cov.iter().copied());
        state.set_pose(&Pose2::new(t.mean[0], t.mean[1], t.mean[2]), &p_xx, &p_newm);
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
        let cols = JointState::pose_and_landmark(slot);
        let i = kalman::unscented_innovation(
            &self.params,
            &state.mean,
            &state.cov,
            &cols,
            &[HEADING],
            measure(setup),
            &DVector::from_column_slice(z.as_slice()),
            &[1],
            &dmatrix2(r),
        )?;
        Ok((
            Vector2::new(i.nu[0], i.nu[1]),
            Matrix2::from_iterator(i.s.iter().copied()),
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
        let cols = JointState::pose_and_landmark(slot);
        let repaired = kalman::unscented_update(
            &self.params,
            &mut state.mean,
            &mut state.cov,
            &cols,
            &[HEADING],
            measure(setup),
            &DVector::from_column_slice(z.as_slice()),
            &[1],
            &dmatrix2(r),
            &[HEADING],
        )?;
        self.count(repaired);
        Ok(())
    }

    fn diagnostics(&self) -> Vec<(&'static str, f64)> {
        vec![(
            "covariance_repairs",
            self.repairs.load(Ordering::Relaxed) as f64,
        )]
    }

    /// A covariance that lost definiteness once the heading's sigma points (±√(n+λ) σ_θ,
    /// n = 5 for an update) reach around the circle: the transform can no longer represent
    /// the heading, the filter has lost it.
    fn explain(&self, state: &JointState, error: Error) -> Error {
        let sigma = state.cov[(HEADING, HEADING)].sqrt();
        let reach = self.params.spread(5).sqrt() * sigma;
        if !matches!(error, Error::NotPositiveDefinite { .. }) || reach <= PI {
            return error;
        }
        Error::Diverged(format!(
            "UKF-SLAM lost its heading: σ_θ = {:.0}°, so its sigma points (±{:.0}°) wrap \
             around the circle and the joint covariance lost definiteness ({error}); \
             EKF-SLAM, which linearizes instead, may keep going",
            sigma.to_degrees(),
            reach.to_degrees(),
        ))
    }

    fn initialize(
        &self,
        state: &JointState,
        setup: &Setup,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Result<(Vector2<f64>, Matrix2<f64>, DMatrix<f64>)> {
        let (a, p_a) = stack(&[
            (
                state.pose().to_vector().as_slice(),
                state.pose_cov().as_slice(),
            ),
            (&[0.0; 2], r.as_slice()),
        ]);
        let sigma = SigmaPoints::new_semidefinite(&self.params, &a, &p_a)?;
        self.count(sigma.repaired);
        let g = |a: &DVector<f64>| {
            let f = setup.sensor.inverse(
                &Pose2::new(a[0], a[1], a[2]),
                &(z + Vector2::new(a[3], a[4])),
            );
            DVector::from_column_slice(f.as_slice())
        };
        let t = unscented_transform(&sigma, g, &Angles(&[HEADING]), &EUCLIDEAN);
        let p_xf = t.cross_cov.rows(0, 3).into_owned();
        let p_fx = regress(&state.cov, &POSE, &p_xf)?.transpose();
        let p_ff = Matrix2::from_iterator(t.cov.iter().copied());
        Ok((
            Vector2::new(t.mean[0], t.mean[1]),
            0.5 * (p_ff + p_ff.transpose()),
            p_fx,
        ))
    }
}
