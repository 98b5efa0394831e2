//! Range-bearing sensor z = h(x, f) = (r, b) with an optional mounting offset o:
//! the sensor pose is s = x ⊕ o, Δ = f - t_s, r = ‖Δ‖, b = atan2(Δ_y, Δ_x) - θ_s.
//! Inverse model (landmark initialization): f = g(x, z) = t_s + r (cos(θ_s + b), sin(θ_s + b)).
//!
//! A landmark is seen when min_range ≤ r ≤ max_range and |b| ≤ field_of_view / 2. A laser
//! with beams every `beam_resolution` reports the bearing of the nearest beam, a uniform
//! error of variance res²/12 that the estimators add to σ_b² by default.
//!
//! Real readings have tails a Gaussian lacks (misread labels, multipath). With a Huber
//! threshold k the estimators weigh a reading whose innovation ν ~ N(0, S) has
//! d = √(νᵀ S⁻¹ ν) > k as if S were S·d/k: the weight k/d of Huber's M-estimator (Huber
//! 1964) on the whitened innovation, one reweighting per reading. The reading enters with
//! R' = R + (d/k − 1) S, so that S' = H P Hᵀ + R' = S·d/k and its pull on the state,
//! P Hᵀ S'⁻¹ ν, is at most that of a reading at d = k however far off it is (inflating R
//! alone would not bound it where H P Hᵀ ≫ R).

use crate::error::{non_negative, positive, Error, Result};
use crate::geometry::{wrap_angle, Pose2};
use nalgebra::{Matrix2, Matrix2x3, Vector2};
use rand::Rng;
use rand_distr::{Poisson, StandardNormal};
use std::f64::consts::{SQRT_2, TAU};

/// One range-bearing observation, with the true landmark index when it is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// r \[m\]
    pub range: f64,
    /// b \[rad\], in the sensor frame, wrapped to (-π, π]
    pub bearing: f64,
    /// Index of the observed landmark in the ground truth, if known. Estimators use it
    /// only in known-correspondence mode.
    pub landmark: Option<usize>,
}

impl Observation {
    /// z = (r, b).
    pub fn z(&self) -> Vector2<f64> {
        Vector2::new(self.range, self.bearing)
    }
}

/// The most false detections a scan may average (a bound on what a scan allocates).
pub const MAX_CLUTTER_RATE: f64 = 1e4;

/// A range-bearing sensor: geometry, noise and beam quantization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBearing {
    /// Farthest range seen \[m\].
    pub max_range: f64,
    /// Nearest range seen \[m\]; landmarks closer are not reported.
    pub min_range: f64,
    /// Full angular field of view \[rad\], centred on the sensor's heading; 2π = all around.
    pub field_of_view: f64,
    /// Angle between beams \[rad\]; 0 for a continuous bearing.
    pub beam_resolution: f64,
    /// σ_r \[m\].
    pub sigma_range: f64,
    /// σ_b \[rad\].
    pub sigma_bearing: f64,
    /// Mounting pose o of the sensor in the robot frame.
    pub offset: Pose2,
    /// P_D: the probability that a landmark in view is detected at a scan (1: always).
    pub detection_probability: f64,
    /// λ: false detections per scan, Poisson, uniform over the field of view's area.
    pub clutter_rate: f64,
    /// k: the estimators' Huber threshold on a reading's whitened innovation (None: the
    /// Gaussian update). The simulator's noise stays Gaussian either way.
    pub huber_threshold: Option<f64>,
    /// ρ \[m\]: each landmark is a disk of this radius (a tree trunk) that hides what lies
    /// behind it ([`RangeBearing::hidden`]); 0: points, nothing hidden.
    pub landmark_radius: f64,
}

/// The Huber threshold on a 2-D whitened innovation's norm that keeps the share of
/// Gaussian readings Huber's 1-D 1.345 (95 % efficiency) keeps, 82.1 %:
/// k² = −2 ln(1 − 0.821), so P(χ²₂ ≤ k²) = P(|N(0, 1)| ≤ 1.345).
pub const HUBER_THRESHOLD_2D: f64 = 1.856;

impl RangeBearing {
    /// A sensor with checked parameters (ranges ordered, σ ≥ 0, 0 < FOV ≤ 2π).
    pub fn new(
        max_range: f64,
        min_range: f64,
        field_of_view: f64,
        beam_resolution: f64,
        sigma_range: f64,
        sigma_bearing: f64,
        offset: Pose2,
    ) -> Result<Self> {
        positive("max_range", max_range)?;
        non_negative("min_range", min_range)?;
        if min_range >= max_range {
            return Err(Error::InvalidParameter {
                name: "min_range",
                value: min_range,
                reason: "must be below max_range",
            });
        }
        positive("field_of_view", field_of_view)?;
        if field_of_view > TAU + 1e-12 {
            return Err(Error::InvalidParameter {
                name: "field_of_view",
                value: field_of_view,
                reason: "must be at most 2π (360°)",
            });
        }
        if !(offset.x.is_finite() && offset.y.is_finite() && offset.theta.is_finite()) {
            return Err(Error::NonFinite {
                what: "sensor offset",
            });
        }
        Ok(Self {
            max_range,
            min_range,
            field_of_view,
            beam_resolution: non_negative("beam_resolution", beam_resolution)?,
            sigma_range: non_negative("sigma_range", sigma_range)?,
            sigma_bearing: non_negative("sigma_bearing", sigma_bearing)?,
            offset,
            detection_probability: 1.0,
            clutter_rate: 0.0,
            huber_threshold: None,
            landmark_radius: 0.0,
        })
    }

    /// This sensor with landmarks of radius ρ ≥ 0 that hide what lies behind them.
    pub fn with_landmark_radius(self, radius: f64) -> Result<Self> {
        Ok(Self {
            landmark_radius: non_negative("landmark_radius", radius)?,
            ..self
        })
    }

    /// Which of a scene's landmarks, seen at z_j = (r_j, b_j), are hidden: landmark i's
    /// disk covers the direction of j's centre, |b_j − b_i| < asin(ρ / r_i) with r_i < r_j
    /// (a nearer one inside its own radius hides everything behind it). All false for point
    /// landmarks, and for those beyond max_range, out of view anyway: only the landmarks
    /// within range can hide one that is in view, so the O(n²) test runs over them alone
    /// (a joint filter hands over its whole map).
    pub fn hidden(&self, z: &[Vector2<f64>]) -> Vec<bool> {
        let shadows = self.shadows(z);
        z.iter().map(|zj| self.hidden_by(&shadows, zj)).collect()
    }

    /// The shadows a scene's landmarks, seen at `z`, cast: each one within range with the
    /// half-width of its shadow, asin(ρ / r_i) (none for point landmarks). With
    /// [`RangeBearing::hidden_by`], [`RangeBearing::hidden`] for a few landmarks of a scene.
    pub fn shadows(&self, z: &[Vector2<f64>]) -> Vec<(Vector2<f64>, f64)> {
        if self.landmark_radius == 0.0 {
            return Vec::new();
        }
        z.iter()
            .filter(|zi| zi[0] <= self.max_range)
            .map(|zi| (*zi, (self.landmark_radius / zi[0]).min(1.0).asin()))
            .collect()
    }

    /// Whether the landmark seen at `zj` lies in one of the `shadows` (of its scene).
    pub fn hidden_by(&self, shadows: &[(Vector2<f64>, f64)], zj: &Vector2<f64>) -> bool {
        zj[0] <= self.max_range
            && shadows.iter().any(|(zi, half_width)| {
                zi[0] < zj[0] && wrap_angle(zj[1] - zi[1]).abs() < *half_width
            })
    }

    /// This sensor as the estimators model it with Huber threshold k > 0 (None: Gaussian).
    pub fn with_huber_threshold(self, k: Option<f64>) -> Result<Self> {
        if let Some(k) = k {
            positive("huber_threshold", k)?;
        }
        Ok(Self {
            huber_threshold: k,
            ..self
        })
    }

    /// The noise a reading with innovation (ν, S) enters the update with, S formed with R:
    /// R + (d/k − 1) S when d = √(νᵀ S⁻¹ ν) exceeds the Huber threshold k, else R (always
    /// R without a threshold, or if S is not positive definite, which the update then
    /// reports).
    pub fn robust_noise(
        &self,
        r: &Matrix2<f64>,
        nu: &Vector2<f64>,
        s: &Matrix2<f64>,
    ) -> Matrix2<f64> {
        let Some(k) = self.huber_threshold else {
            return *r;
        };
        match s.cholesky() {
            Some(c) => {
                let d = c.solve(nu).dot(nu).max(0.0).sqrt();
                if d > k {
                    r + s * (d / k - 1.0)
                } else {
                    *r
                }
            }
            None => *r,
        }
    }

    /// This sensor with missed detections (P_D) and clutter (λ per scan), checked:
    /// 0 < P_D ≤ 1, 0 ≤ λ ≤ [`MAX_CLUTTER_RATE`].
    pub fn with_detection(self, detection_probability: f64, clutter_rate: f64) -> Result<Self> {
        let p = detection_probability;
        if !(p > 0.0 && p <= 1.0) {
            return Err(Error::InvalidParameter {
                name: "detection_probability",
                value: p,
                reason: "must be in (0, 1]",
            });
        }
        non_negative("clutter_rate", clutter_rate)?;
        if clutter_rate > MAX_CLUTTER_RATE {
            return Err(Error::InvalidParameter {
                name: "clutter_rate",
                value: clutter_rate,
                reason: "must be at most 10,000 false detections a scan",
            });
        }
        Ok(Self {
            detection_probability: p,
            clutter_rate,
            ..self
        })
    }

    /// A scan's false detections: N ~ Poisson(λ) readings uniform over the field of view's
    /// area (range density ∝ r between min and max range, bearing uniform), quantized to
    /// the beams; none when λ = 0 (no draw is made).
    pub fn clutter<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<Vector2<f64>> {
        if self.clutter_rate == 0.0 {
            return Vec::new();
        }
        let n = Poisson::new(self.clutter_rate).map_or(0, |d| rng.sample(d) as usize);
        let (r0, r1) = (self.min_range.powi(2), self.max_range.powi(2));
        (0..n)
            .map(|_| {
                let u: f64 = rng.random();
                let v: f64 = rng.random();
                let range = (r0 + u * (r1 - r0)).sqrt();
                let bearing = self.quantize_bearing((v - 0.5) * self.field_of_view);
                Vector2::new(range.max(f64::MIN_POSITIVE), bearing)
            })
            .collect()
    }

    /// The sensor pose s = x ⊕ o and ∂t_s/∂θ (x and 0 for an unmounted sensor, without
    /// the trigonometry: the particle filters ask for it per particle and reading).
    fn sensor_pose(&self, x: &Pose2) -> (Pose2, Vector2<f64>) {
        if self.offset == Pose2::default() {
            return (*x, Vector2::zeros());
        }
        self.mounted_pose(x)
    }

    #[inline(never)] // as `mounted`: kept out of the callers' loops
    fn mounted_pose(&self, x: &Pose2) -> (Pose2, Vector2<f64>) {
        let s = x.compose(&self.offset);
        let (sn, cs) = x.theta.sin_cos();
        let (ox, oy) = (self.offset.x, self.offset.y);
        (s, Vector2::new(-sn * ox - cs * oy, cs * ox - sn * oy))
    }

    /// ẑ = h(x, f): the expected measurement (not a time update, which filters call `predict`).
    pub fn expected(&self, x: &Pose2, f: &Vector2<f64>) -> Vector2<f64> {
        // The hot path of every particle filter: no trigonometry for an unmounted sensor.
        let (t, theta) = if self.offset == Pose2::default() {
            (x.position(), x.theta)
        } else {
            self.mounted(x)
        };
        let d = f - t;
        Vector2::new(d.norm(), wrap_angle(d[1].atan2(d[0]) - theta))
    }

    /// The sensor's position and heading at x ⊕ o. Not inlined: inlined, LLVM hoisted its
    /// sin_cos and angle wrap out of the particle filters' loops over readings and ran them
    /// for every particle, mounted sensor or not (≈ 6 % of a paper Sim II run of `ramf`).
    #[inline(never)]
    fn mounted(&self, x: &Pose2) -> (Vector2<f64>, f64) {
        let s = x.compose(&self.offset);
        (s.position(), s.theta)
    }

    /// (H_x, H_f) = (∂h/∂x, ∂h/∂f). Undefined at zero range (the caller's min_range > 0
    /// keeps landmarks away from it).
    pub fn jacobians(&self, x: &Pose2, f: &Vector2<f64>) -> (Matrix2x3<f64>, Matrix2<f64>) {
        let (s, dt_dtheta) = self.sensor_pose(x);
        let d = f - s.position();
        let q = d.norm_squared();
        let r = q.sqrt();
        let h_f = Matrix2::new(d[0] / r, d[1] / r, -d[1] / q, d[0] / q);
        // Δ depends on x through -t_s(x): ∂Δ/∂x = -[I | ∂t_s/∂θ].
        let j_t_x = Matrix2x3::new(1.0, 0.0, dt_dtheta[0], 0.0, 1.0, dt_dtheta[1]);
        let mut h_x = -h_f * j_t_x;
        h_x[(1, 2)] -= 1.0;
        (h_x, h_f)
    }

    /// z ⊖ ẑ with the bearing difference wrapped.
    pub fn residual(z: &Vector2<f64>, z_hat: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(z[0] - z_hat[0], wrap_angle(z[1] - z_hat[1]))
    }

    /// f = g(x, z): the landmark that would produce z from x.
    pub fn inverse(&self, x: &Pose2, z: &Vector2<f64>) -> Vector2<f64> {
        let (s, _) = self.sensor_pose(x);
        let (sn, cs) = (s.theta + z[1]).sin_cos();
        s.position() + z[0] * Vector2::new(cs, sn)
    }

    /// (G_x, G_z) = (∂g/∂x, ∂g/∂z).
    pub fn inverse_jacobians(&self, x: &Pose2, z: &Vector2<f64>) -> (Matrix2x3<f64>, Matrix2<f64>) {
        let (s, dt_dtheta) = self.sensor_pose(x);
        let (sn, cs) = (s.theta + z[1]).sin_cos();
        let r = z[0];
        let g_x = Matrix2x3::new(
            1.0,
            0.0,
            dt_dtheta[0] - r * sn,
            0.0,
            1.0,
            dt_dtheta[1] + r * cs,
        );
        let g_z = Matrix2::new(cs, -r * sn, sn, r * cs);
        (g_x, g_z)
    }

    /// R = diag(σ_r², σ_b² + res²/12 · \[quantization\]) — the noise an estimator assumes.
    pub fn noise_covariance(&self, include_quantization: bool) -> Matrix2<f64> {
        let q = if include_quantization {
            self.beam_resolution.powi(2) / 12.0
        } else {
            0.0
        };
        Matrix2::new(
            self.sigma_range.powi(2),
            0.0,
            0.0,
            self.sigma_bearing.powi(2) + q,
        )
    }

    /// Whether a landmark at the true (r, b) lies within range and field of view.
    pub fn in_view(&self, z: &Vector2<f64>) -> bool {
        z[0] >= self.min_range
            && z[0] <= self.max_range
            && z[1].abs() <= 0.5 * self.field_of_view + 1e-12
    }

    /// P(in view) of a landmark whose reading is predicted at ẑ with covariance S (from the
    /// pose and the landmark's uncertainty, without the sensor noise): range and bearing
    /// taken as independent normals, P(r_min ≤ r ≤ r_max) · P(|b| ≤ FOV/2) (the bearing
    /// factor is 1 for a 360° sensor).
    pub fn probability_in_view(&self, z: &Vector2<f64>, s: &Matrix2<f64>) -> f64 {
        let between = |mean: f64, var: f64, low: f64, high: f64| {
            let sd = var.max(0.0).sqrt();
            if sd == 0.0 {
                return f64::from(u8::from(mean >= low && mean <= high));
            }
            let cdf = |v: f64| 0.5 * statrs::function::erf::erfc(-(v - mean) / (sd * SQRT_2));
            (cdf(high) - cdf(low)).max(0.0)
        };
        let range = between(z[0], s[(0, 0)], self.min_range, self.max_range);
        let half = 0.5 * self.field_of_view;
        let bearing = if self.field_of_view >= TAU - 1e-12 {
            1.0
        } else {
            between(z[1], s[(1, 1)], -half, half)
        };
        range * bearing
    }

    /// Rounds a bearing to the nearest beam (no-op for a continuous sensor).
    pub fn quantize_bearing(&self, bearing: f64) -> f64 {
        if self.beam_resolution > 0.0 {
            wrap_angle((bearing / self.beam_resolution).round() * self.beam_resolution)
        } else {
            wrap_angle(bearing)
        }
    }

    /// A simulated reading of landmark f from the true pose x: None if out of view (or if
    /// the noise would make the range non-positive: no return), else
    /// h(x, f) + N(0, diag(σ_r², σ_b²)) with the bearing quantized to the beams.
    pub fn observe<R: Rng + ?Sized>(
        &self,
        x: &Pose2,
        f: &Vector2<f64>,
        rng: &mut R,
    ) -> Option<Vector2<f64>> {
        let z = self.expected(x, f);
        if !self.in_view(&z) {
            return None;
        }
        // A miss is drawn only where misses happen, so P_D = 1 keeps every draw as it was.
        if self.detection_probability < 1.0 && rng.random::<f64>() >= self.detection_probability {
            return None;
        }
        let n_r: f64 = rng.sample(StandardNormal);
        let n_b: f64 = rng.sample(StandardNormal);
        let range = z[0] + self.sigma_range * n_r;
        let bearing = self.quantize_bearing(z[1] + self.sigma_bearing * n_b);
        (range > 0.0).then(|| Vector2::new(range, bearing))
    }
}
