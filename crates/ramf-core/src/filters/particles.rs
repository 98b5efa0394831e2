//! What every particle filter (the UGPF of RAMF, FastSLAM) does with its weights and poses:
//! normalization in the log domain, the effective sample size, weighted pose moments.

use crate::geometry::Pose2;
use nalgebra::{Matrix3, Vector3};

/// Weights normalized from log-weights: w_i = exp(l_i - max l) / Σ_j exp(l_j - max l).
#[derive(Debug, Clone, PartialEq)]
pub struct Normalized {
    pub weights: Vec<f64>,
    /// log Σ_i exp(l_i): subtracting it from every log-weight normalizes them.
    pub log_total: f64,
    /// N_eff = 1 / Σ w².
    pub effective_size: f64,
}

/// The normalized weights of `log_weights`; None when none is finite (every likelihood
/// underflowed), which each filter answers by resetting its weights (counted).
pub fn normalize_log_weights(log_weights: &[f64]) -> Option<Normalized> {
    let max = log_weights
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return None;
    }
    let w: Vec<f64> = log_weights.iter().map(|l| (l - max).exp()).collect();
    let total: f64 = w.iter().sum();
    let weights: Vec<f64> = w.into_iter().map(|x| x / total).collect();
    let effective_size = 1.0 / weights.iter().map(|x| x * x).sum::<f64>();
    Some(Normalized {
        weights,
        log_total: total.ln() + max,
        effective_size,
    })
}

/// Normalized weights and N_eff; uniform (N_eff = N) when no log-weight is finite.
pub fn normalize(log_weights: &[f64]) -> (Vec<f64>, f64) {
    let n = log_weights.len();
    normalize_log_weights(log_weights).map_or_else(
        || (vec![1.0 / n as f64; n], n as f64),
        |w| (w.weights, w.effective_size),
    )
}

/// Weighted mean of poses, circular in θ: the first pose ⊞ the weighted residuals
/// against it (weights sum to one).
pub fn weighted_mean(poses: &[Pose2], weights: &[f64]) -> Pose2 {
    let reference = poses[0];
    let mut d = Vector3::zeros();
    for (p, w) in poses.iter().zip(weights) {
        d += *w * p.residual(&reference);
    }
    reference.plus(&d)
}

/// Weighted mean and covariance Σ w (x - x̂)(x - x̂)ᵀ of poses; weights sum to one.
pub fn weighted_moments(poses: &[Pose2], weights: &[f64]) -> (Pose2, Matrix3<f64>) {
    let mean = weighted_mean(poses, weights);
    let mut cov = Matrix3::zeros();
    for (p, w) in poses.iter().zip(weights) {
        let e = p.residual(&mean);
        cov += *w * e * e.transpose();
    }
    (mean, cov)
}
