//! Dead reckoning: the odometry integrated, its covariance propagated, the scans ignored.
//!
//! x̂_k = f(x̂_{k-1}, u_k); P_k = J_f_x P_{k-1} J_f_xᵀ + J_f_u M J_f_uᵀ (the EKF time update).

use super::{Estimate, Estimator, UpdateReport};
use crate::error::Result;
use crate::geometry::Pose2;
use crate::models::{Control, MotionModel, Observation};
use nalgebra::Matrix3;

/// Odometry-only pose estimation: the "path without correction" of the paper's figures.
#[derive(Debug, Clone)]
pub struct DeadReckoning {
    motion: MotionModel,
    pose: Pose2,
    cov: Matrix3<f64>,
}

impl DeadReckoning {
    /// Starts at the known pose x₀ with P₀ = 0.
    pub fn new(motion: MotionModel, initial_pose: Pose2) -> Self {
        Self {
            motion,
            pose: initial_pose,
            cov: Matrix3::zeros(),
        }
    }
}

impl Estimator for DeadReckoning {
    fn name(&self) -> &'static str {
        "dr"
    }

    fn predict(&mut self, control: &Control) -> Result<()> {
        let (j_x, j_u) = self.motion.jacobians(&self.pose, control);
        self.cov = j_x * self.cov * j_x.transpose() + self.motion.process_noise(&j_u);
        self.cov = 0.5 * (self.cov + self.cov.transpose());
        self.pose = self.motion.apply(&self.pose, control);
        Ok(())
    }

    fn update(&mut self, scan: &[Observation]) -> Result<UpdateReport> {
        Ok(UpdateReport {
            associations: vec![None; scan.len()],
        })
    }

    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        (self.pose, self.cov)
    }

    fn estimate(&self) -> Estimate {
        Estimate {
            pose: self.pose,
            pose_cov: self.cov,
            landmarks: Vec::new(),
        }
    }
}
