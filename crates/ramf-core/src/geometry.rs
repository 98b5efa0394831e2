//! Planar rigid-body geometry: SE(2) poses, angle wrapping, circular means.
//!
//! A pose x = (x, y, θ) maps points of its own frame to the world frame:
//! p_world = R(θ) p + t. Composition a ⊕ b = (t_a + R(θ_a) t_b, θ_a + θ_b).
//! Jacobians follow the `J_out_in` naming (Solà et al., "A micro Lie theory", 2018).

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use std::f64::consts::{PI, TAU};

/// The largest coordinate a pose may have \[m\]: a million kilometres, far past any planar
/// world, and small enough that covariances of such poses (products of squares, 1e36)
/// stay far from float64 overflow (1e308). A control that leaves it is refused.
pub const MAX_COORDINATE: f64 = 1e9;

/// Wraps an angle to the half-open interval (-π, π].
pub fn wrap_angle(angle: f64) -> f64 {
    // Most angles are already wrapped, and most others a turn away (a difference of two
    // wrapped angles): skip the division then. Within a turn, angle ∓ 2π is exact
    // (Sterbenz), the same value rem_euclid gives.
    if angle > -PI && angle <= PI {
        return angle;
    }
    if angle > PI && angle <= TAU {
        return angle - TAU;
    }
    if angle > -TAU && angle <= -PI {
        return angle + TAU;
    }
    let a = angle.rem_euclid(TAU);
    if a > PI {
        a - TAU
    } else {
        a
    }
}

/// Weighted circular mean atan2(Σ wᵢ sin aᵢ, Σ wᵢ cos aᵢ) of angles.
///
/// The ordinary mean of 179° and -179° is 0°; the circular mean is 180°.
pub fn circular_mean(angles: impl IntoIterator<Item = f64>, weights: &[f64]) -> f64 {
    let (s, c) = angles
        .into_iter()
        .zip(weights)
        .fold((0.0, 0.0), |(s, c), (a, w)| {
            (s + w * a.sin(), c + w * a.cos())
        });
    s.atan2(c)
}

/// Rotation matrix R(θ).
pub fn rotation(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, -s, s, c)
}

/// A pose in the plane: position (x, y) in metres and heading θ in radians, wrapped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// a ⊕ b ([`Pose2::compose`]).
impl std::ops::Mul for Pose2 {
    type Output = Pose2;
    fn mul(self, b: Pose2) -> Pose2 {
        self.compose(&b)
    }
}

/// x ⊞ δ ([`Pose2::plus`]).
impl std::ops::Add<Vector3<f64>> for Pose2 {
    type Output = Pose2;
    fn add(self, d: Vector3<f64>) -> Pose2 {
        self.plus(&d)
    }
}

/// a ⊖ b ([`Pose2::residual`]).
impl std::ops::Sub for Pose2 {
    type Output = Vector3<f64>;
    fn sub(self, b: Pose2) -> Vector3<f64> {
        self.residual(&b)
    }
}

impl Pose2 {
    /// A pose with its heading wrapped to (-π, π].
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            x,
            y,
            theta: wrap_angle(theta),
        }
    }

    /// The pose from a vector (x, y, θ).
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Self::new(v[0], v[1], v[2])
    }

    /// The vector (x, y, θ).
    pub fn to_vector(&self) -> Vector3<f64> {
        Vector3::new(self.x, self.y, self.theta)
    }

    /// Whether x, y and θ are all finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }

    /// Whether the pose is finite and within [`MAX_COORDINATE`] of the origin on each axis.
    pub fn in_world(&self) -> bool {
        self.is_finite() && self.x.abs() <= MAX_COORDINATE && self.y.abs() <= MAX_COORDINATE
    }

    /// The position (x, y).
    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    /// a ⊕ b: the pose b, given in the frame of a, expressed in the world frame.
    pub fn compose(&self, b: &Pose2) -> Pose2 {
        let p = self.transform_point(&b.position());
        Pose2::new(p[0], p[1], self.theta + b.theta)
    }

    /// Jacobians (J_ab_a, J_ab_b) of a ⊕ b with respect to a and to b, in (x, y, θ).
    pub fn compose_jacobians(&self, b: &Pose2) -> (Matrix3<f64>, Matrix3<f64>) {
        let (s, c) = self.theta.sin_cos();
        let j_a = Matrix3::new(
            1.0,
            0.0,
            -s * b.x - c * b.y,
            0.0,
            1.0,
            c * b.x - s * b.y,
            0.0,
            0.0,
            1.0,
        );
        let j_b = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        (j_a, j_b)
    }

    /// The inverse pose a⁻¹, so that a ⊕ a⁻¹ is the identity.
    pub fn inverse(&self) -> Pose2 {
        let t = -rotation(self.theta).transpose() * self.position();
        Pose2::new(t[0], t[1], -self.theta)
    }

    /// a⁻¹ ⊕ b: the pose b seen from the frame of a.
    pub fn between(&self, b: &Pose2) -> Pose2 {
        self.inverse().compose(b)
    }

    /// R(θ) p + t: a point of this pose's frame in the world frame.
    pub fn transform_point(&self, p: &Vector2<f64>) -> Vector2<f64> {
        rotation(self.theta) * p + self.position()
    }

    /// x ⊞ δ = (x + δx, y + δy, θ + δθ), θ wrapped: a correction δ in (x, y, θ) — a Kalman
    /// step, a sampled deviation, a weighted mean's offset — applied to the pose. It undoes
    /// [`Pose2::residual`]: a ⊞ (b ⊖ a) = b.
    pub fn plus(&self, d: &Vector3<f64>) -> Pose2 {
        Pose2::new(self.x + d[0], self.y + d[1], self.theta + d[2])
    }

    /// Jacobians (J_ab_a, J_ab_b) of a⁻¹ ⊕ b (= [`Pose2::between`]) with respect to a and
    /// to b, in (x, y, θ).
    pub fn between_jacobians(&self, b: &Pose2) -> (Matrix3<f64>, Matrix3<f64>) {
        let (s, c) = self.theta.sin_cos();
        let (dx, dy) = (b.x - self.x, b.y - self.y);
        let j_a = Matrix3::new(
            -c,
            -s,
            -s * dx + c * dy,
            s,
            -c,
            -c * dx - s * dy,
            0.0,
            0.0,
            -1.0,
        );
        let j_b = Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0);
        (j_a, j_b)
    }

    /// The difference self ⊖ other in (x, y, θ) with the heading difference wrapped:
    /// the residual every filter and metric uses for poses.
    pub fn residual(&self, other: &Pose2) -> Vector3<f64> {
        Vector3::new(
            self.x - other.x,
            self.y - other.y,
            wrap_angle(self.theta - other.theta),
        )
    }
}
