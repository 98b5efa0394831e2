//! Motion models x' = f(x, u) with Jacobians J_f_x = ∂f/∂x, J_f_u = ∂f/∂u and the control
//! noise u_measured = u + n, n ~ N(0, diag(σ²)).
//!
//! Every control is a 3-vector u whose meaning the model names:
//! - [`PaperStep`] (Chung & Huang §V): u = (d, α, ·): move d forward, then turn α.
//! - [`Unicycle`]: u = (v, ω, Δt): constant velocities over Δt, integrated exactly on the arc.
//! - [`Odometry`] (Thrun et al., *Probabilistic Robotics*, §5.4): u = (δ_rot1, δ_trans, δ_rot2).
//! - [`Ackermann`] (Guivant & Nebot 2001): u = (v_e, α, Δt), encoder speed and steering; the
//!   pose is that of the laser, mounted ahead of the rear axle.
//!
//! A component that carries no noise (a time step) has σ = 0.

use crate::error::{non_negative, positive, Result};
use crate::geometry::Pose2;
use nalgebra::{Matrix3, Vector3};

/// A control input u; each model documents its three components.
pub type Control = Vector3<f64>;

/// The paper's step model: x' = x + d cos θ, y' = y + d sin θ, θ' = θ + α.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperStep {
    /// σ_d: standard deviation of the travelled distance per step \[m\].
    pub sigma_distance: f64,
    /// σ_α: standard deviation of the turn per step \[rad\].
    pub sigma_turn: f64,
}

/// Unicycle with constant (v, ω) over Δt:
/// x' = x + v Δt S(φ/2) cos(θ + φ/2), y' = y + v Δt S(φ/2) sin(θ + φ/2), θ' = θ + φ,
/// φ = ω Δt, S(a) = sin(a)/a — the exact arc, smooth at ω = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unicycle {
    /// σ_v [m/s].
    pub sigma_velocity: f64,
    /// σ_ω [rad/s].
    pub sigma_angular_velocity: f64,
}

/// Rotate-translate-rotate odometry:
/// x' = x + δ_t cos(θ + δ_r1), y' = y + δ_t sin(θ + δ_r1), θ' = θ + δ_r1 + δ_r2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// σ of each rotation δ_r1, δ_r2 \[rad\].
    pub sigma_rotation: f64,
    /// σ of the translation δ_t \[m\].
    pub sigma_translation: f64,
}

/// Ackermann vehicle with the encoder on the rear left wheel and the laser ahead of the rear
/// axle (Guivant & Nebot 2001). With T = tan α, v_c = v_e / (1 - T H / L) and k = v_c T / L:
/// x' = x + Δt (v_c cos φ - k (a sin φ + b cos φ)),
/// y' = y + Δt (v_c sin φ + k (a cos φ - b sin φ)), φ' = φ + Δt k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ackermann {
    /// L: wheel base \[m\].
    pub wheelbase: f64,
    /// H: lateral offset of the encoder wheel from the centre line \[m\].
    pub encoder_offset: f64,
    /// a: laser offset forward of the rear axle \[m\].
    pub laser_forward: f64,
    /// b: laser offset left of the centre line \[m\].
    pub laser_left: f64,
    /// σ of the encoder speed v_e [m/s].
    pub sigma_speed: f64,
    /// σ of the steering angle α \[rad\].
    pub sigma_steering: f64,
}

/// Any of the motion models, dispatched by value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionModel {
    PaperStep(PaperStep),
    Unicycle(Unicycle),
    Odometry(Odometry),
    Ackermann(Ackermann),
}

/// S(a) = sin(a)/a and S'(a), by series near zero where the quotients cancel.
fn sinc_and_derivative(a: f64) -> (f64, f64) {
    if a.abs() < 1e-3 {
        let a2 = a * a;
        (
            1.0 - a2 / 6.0 + a2 * a2 / 120.0,
            a * (-1.0 / 3.0 + a2 / 30.0 - a2 * a2 / 840.0),
        )
    } else {
        let (s, c) = a.sin_cos();
        (s / a, (a * c - s) / (a * a))
    }
}

impl PaperStep {
    pub fn new(sigma_distance: f64, sigma_turn: f64) -> Result<Self> {
        Ok(Self {
            sigma_distance: non_negative("sigma_distance", sigma_distance)?,
            sigma_turn: non_negative("sigma_turn", sigma_turn)?,
        })
    }
}

impl Unicycle {
    pub fn new(sigma_velocity: f64, sigma_angular_velocity: f64) -> Result<Self> {
        Ok(Self {
            sigma_velocity: non_negative("sigma_velocity", sigma_velocity)?,
            sigma_angular_velocity: non_negative("sigma_angular_velocity", sigma_angular_velocity)?,
        })
    }
}

impl Odometry {
    pub fn new(sigma_rotation: f64, sigma_translation: f64) -> Result<Self> {
        Ok(Self {
            sigma_rotation: non_negative("sigma_rotation", sigma_rotation)?,
            sigma_translation: non_negative("sigma_translation", sigma_translation)?,
        })
    }
}

impl Ackermann {
    /// The Victoria Park utility car's (L, H, a, b) \[m\] (Guivant & Nebot 2001, `info.txt`
    /// and `car.bmp`): wheel base 2.83, encoder 0.76 off the centre line, and the laser
    /// a = 2.83 + 0.95 = 3.78 ahead of the rear axle (`car.bmp` gives 0.95 from the FRONT
    /// axle; 0.95 from the rear put every sighting 2.83 m behind the laser: EKF-SLAM 49.7 m
    /// against GPS and 409 landmarks, 16.3 m and 203 with 3.78), b = 0.5 left of the centre.
    pub const VICTORIA_PARK: [f64; 4] = [2.83, 0.76, 3.78, 0.5];

    /// The Victoria Park utility car ([`Ackermann::VICTORIA_PARK`]) with the given noise.
    pub fn victoria_park(sigma_speed: f64, sigma_steering: f64) -> Result<Self> {
        let [l, h, a, b] = Self::VICTORIA_PARK;
        Self::new(l, h, a, b, sigma_speed, sigma_steering)
    }

    pub fn new(
        wheelbase: f64,
        encoder_offset: f64,
        laser_forward: f64,
        laser_left: f64,
        sigma_speed: f64,
        sigma_steering: f64,
    ) -> Result<Self> {
        Ok(Self {
            wheelbase: positive("wheelbase", wheelbase)?,
            encoder_offset: non_negative("encoder_offset", encoder_offset)?,
            laser_forward,
            laser_left,
            sigma_speed: non_negative("sigma_speed", sigma_speed)?,
            sigma_steering: non_negative("sigma_steering", sigma_steering)?,
        })
    }

    /// (v_c, k, ∂v_c/∂v_e, ∂k/∂v_e, ∂v_c/∂α, ∂k/∂α) for the control (v_e, α).
    fn speeds(&self, v_e: f64, steering: f64) -> [f64; 6] {
        let (l, h) = (self.wheelbase, self.encoder_offset);
        let t = steering.tan();
        let sec2 = 1.0 + t * t;
        let g = 1.0 - t * h / l;
        let v_c = v_e / g;
        let k = v_c * t / l;
        let dvc_dve = 1.0 / g;
        let dvc_da = v_e * h * sec2 / (l * g * g);
        [
            v_c,
            k,
            dvc_dve,
            dvc_dve * t / l,
            dvc_da,
            (dvc_da * t + v_c * sec2) / l,
        ]
    }

    /// The world-frame velocity (ẋ, ẏ) of the laser for centre speed v_c and yaw rate k.
    fn laser_velocity(&self, phi: f64, v_c: f64, k: f64) -> (f64, f64) {
        let (s, c) = phi.sin_cos();
        let (a, b) = (self.laser_forward, self.laser_left);
        (v_c * c - k * (a * s + b * c), v_c * s + k * (a * c - b * s))
    }
}

impl MotionModel {
    /// x' = f(x, u).
    pub fn apply(&self, x: &Pose2, u: &Control) -> Pose2 {
        match self {
            Self::PaperStep(_) => {
                let (s, c) = x.theta.sin_cos();
                Pose2::new(x.x + u[0] * c, x.y + u[0] * s, x.theta + u[1])
            }
            Self::Unicycle(_) => {
                let (v, omega, dt) = (u[0], u[1], u[2]);
                let half = 0.5 * omega * dt;
                let (sinc, _) = sinc_and_derivative(half);
                let (s, c) = (x.theta + half).sin_cos();
                Pose2::new(
                    x.x + v * dt * sinc * c,
                    x.y + v * dt * sinc * s,
                    x.theta + omega * dt,
                )
            }
            Self::Odometry(_) => {
                let (s, c) = (x.theta + u[0]).sin_cos();
                Pose2::new(x.x + u[1] * c, x.y + u[1] * s, x.theta + u[0] + u[2])
            }
            Self::Ackermann(m) => {
                let [v_c, k, ..] = m.speeds(u[0], u[1]);
                let dt = u[2];
                let (vx, vy) = m.laser_velocity(x.theta, v_c, k);
                Pose2::new(x.x + dt * vx, x.y + dt * vy, x.theta + dt * k)
            }
        }
    }

    /// (J_f_x, J_f_u): the Jacobians of f with respect to the pose and the control.
    pub fn jacobians(&self, x: &Pose2, u: &Control) -> (Matrix3<f64>, Matrix3<f64>) {
        match self {
            Self::PaperStep(_) => {
                let (s, c) = x.theta.sin_cos();
                let d = u[0];
                (
                    Matrix3::new(1.0, 0.0, -d * s, 0.0, 1.0, d * c, 0.0, 0.0, 1.0),
                    Matrix3::new(c, 0.0, 0.0, s, 0.0, 0.0, 0.0, 1.0, 0.0),
                )
            }
            Self::Unicycle(_) => {
                let (v, omega, dt) = (u[0], u[1], u[2]);
                let half = 0.5 * omega * dt;
                let (sinc, dsinc) = sinc_and_derivative(half);
                let (s, c) = (x.theta + half).sin_cos();
                let dist = v * dt * sinc;
                // ∂/∂(half) of (dist_factor · cos, · sin) with dist_factor = v Δt S(half).
                let dx_dhalf = v * dt * (dsinc * c - sinc * s);
                let dy_dhalf = v * dt * (dsinc * s + sinc * c);
                (
                    Matrix3::new(1.0, 0.0, -dist * s, 0.0, 1.0, dist * c, 0.0, 0.0, 1.0),
                    Matrix3::new(
                        dt * sinc * c,
                        0.5 * dt * dx_dhalf,
                        v * sinc * c + 0.5 * omega * dx_dhalf,
                        dt * sinc * s,
                        0.5 * dt * dy_dhalf,
                        v * sinc * s + 0.5 * omega * dy_dhalf,
                        0.0,
                        dt,
                        omega,
                    ),
                )
            }
            Self::Odometry(_) => {
                let (s, c) = (x.theta + u[0]).sin_cos();
                let t = u[1];
                (
                    Matrix3::new(1.0, 0.0, -t * s, 0.0, 1.0, t * c, 0.0, 0.0, 1.0),
                    Matrix3::new(-t * s, c, 0.0, t * c, s, 0.0, 1.0, 0.0, 1.0),
                )
            }
            Self::Ackermann(m) => {
                let [v_c, k, dvc_dve, dk_dve, dvc_da, dk_da] = m.speeds(u[0], u[1]);
                let dt = u[2];
                let phi = x.theta;
                let (s, c) = phi.sin_cos();
                let (a, b) = (m.laser_forward, m.laser_left);
                let (vx, vy) = m.laser_velocity(phi, v_c, k);
                // The laser velocity is linear in (v_c, k): its partials are the coefficients.
                let (vx_vc, vy_vc) = (c, s);
                let (vx_k, vy_k) = (-(a * s + b * c), a * c - b * s);
                let j_x = Matrix3::new(
                    1.0,
                    0.0,
                    dt * (-v_c * s - k * (a * c - b * s)),
                    0.0,
                    1.0,
                    dt * (v_c * c + k * (-a * s - b * c)),
                    0.0,
                    0.0,
                    1.0,
                );
                let j_u = Matrix3::new(
                    dt * (vx_vc * dvc_dve + vx_k * dk_dve),
                    dt * (vx_vc * dvc_da + vx_k * dk_da),
                    vx,
                    dt * (vy_vc * dvc_dve + vy_k * dk_dve),
                    dt * (vy_vc * dvc_da + vy_k * dk_da),
                    vy,
                    dt * dk_dve,
                    dt * dk_da,
                    k,
                );
                (j_x, j_u)
            }
        }
    }

    /// σ of each control component (zero for the noise-free time step).
    pub fn control_sigmas(&self) -> Vector3<f64> {
        match self {
            Self::PaperStep(m) => Vector3::new(m.sigma_distance, m.sigma_turn, 0.0),
            Self::Unicycle(m) => Vector3::new(m.sigma_velocity, m.sigma_angular_velocity, 0.0),
            Self::Odometry(m) => {
                Vector3::new(m.sigma_rotation, m.sigma_translation, m.sigma_rotation)
            }
            Self::Ackermann(m) => Vector3::new(m.sigma_speed, m.sigma_steering, 0.0),
        }
    }

    /// M = diag(σ²): the covariance of the control noise.
    pub fn control_covariance(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&self.control_sigmas().map(|s| s * s))
    }

    /// The pose-space process noise Q = J_f_u M J_f_uᵀ, from J_f_u at (x, u).
    pub fn process_noise(&self, j_u: &Matrix3<f64>) -> Matrix3<f64> {
        j_u * self.control_covariance() * j_u.transpose()
    }

    /// The control that travels `distance` and turns by `turn` within `dt` seconds
    /// (approximately, for models that turn while they move): used to generate paths.
    pub fn command(&self, distance: f64, turn: f64, dt: f64) -> Control {
        match self {
            Self::PaperStep(_) => Vector3::new(distance, turn, 0.0),
            Self::Unicycle(_) => Vector3::new(distance / dt, turn / dt, dt),
            Self::Odometry(_) => Vector3::new(0.0, distance, turn),
            Self::Ackermann(m) => {
                let (v_c, k) = (distance / dt, turn / dt);
                let t = if v_c.abs() > 0.0 {
                    k * m.wheelbase / v_c
                } else {
                    0.0
                };
                let v_e = v_c * (1.0 - t * m.encoder_offset / m.wheelbase);
                Vector3::new(v_e, t.atan(), dt)
            }
        }
    }

    /// The model's name as used in scenario files.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::PaperStep(_) => "paper_step",
            Self::Unicycle(_) => "unicycle",
            Self::Odometry(_) => "odometry",
            Self::Ackermann(_) => "ackermann",
        }
    }
}
