//! RAMF's absolute map (Chung & Huang §IV.B; RAMF.md §3): ONE map of independent
//! landmarks N(f_j, P_j), each updated by a UKF that takes the pose belief N(x̂, P) into
//! account.
//!
//! Update with z of landmark j: sigma points over a = (f_j, x) ~ N((f̂_j, x̂),
//! blockdiag(P_j, P)) through h(x, f): ẑ, S = P_zz + R, P_fz; K = P_fz S⁻¹,
//! f_j ← f_j + K ν, P_j ← P_j - K S Kᵀ. New landmark: sigma points over (x, v) ~
//! N((x̂, 0), blockdiag(P, R)) through f = g(x, z + v).
//!
//! Without the pose-map cross-covariance every sighting counts the same pose error again,
//! so P_j collapses while the error grows (RAMF.md §9). [`MapUpdate::Floor`] keeps P_j
//! above G_x P G_xᵀ of its best sighting: a landmark placed from a pose cannot be known
//! better than that pose. [`MapUpdate::Intersection`] bounds the correlation instead
//! (split covariance intersection, Julier & Uhlmann 2007).

use crate::error::{Error, Result};
use crate::gaussian::{intersection_weight, raise_to};
use crate::geometry::Pose2;
use crate::map::Track;
use crate::models::RangeBearing;
use crate::spatial::Grid;
use crate::unscented::{
    stack, unscented_transform, Angles, SigmaPoints, UnscentedParameters, EUCLIDEAN,
};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector5, U5};
use std::collections::BTreeMap;

/// How a landmark is updated from a pose belief.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapUpdate {
    /// The literal design: P_j shrinks at every sighting, as if the pose errors were
    /// independent from one sighting to the next.
    Independent,
    /// As `Independent`, then P_j raised to at least G_x P G_xᵀ of its best sighting.
    Floor,
    /// Split covariance intersection: the update with blockdiag(P_j/ω, P/(1 − ω)), which
    /// bounds the unknown pose-landmark correlation ([`intersection_weight`]).
    Intersection,
}

/// One landmark of the absolute map.
#[derive(Debug, Clone, PartialEq)]
pub struct AbsoluteLandmark {
    pub mean: Vector2<f64>,
    pub cov: Matrix2<f64>,
    pub track: Track,
    /// G_x P G_xᵀ at the sighting with the smallest trace so far.
    pub floor: Matrix2<f64>,
    /// The pose covariance P at that sighting: re-observing the landmark cannot make the
    /// pose more certain than it was then.
    pub pose_floor: Matrix3<f64>,
    /// The step of the last sighting.
    pub last_seen: u64,
}

/// The absolute map with its spatial index.
#[derive(Debug, Clone)]
pub struct AbsoluteMap {
    pub landmarks: BTreeMap<usize, AbsoluteLandmark>,
    grid: Grid,
    next_id: usize,
    /// Bound on every landmark's covariance trace (the largest at initialization: the
    /// Kalman updates only shrink, the floor never exceeds the initial pose share).
    pub max_trace: f64,
    /// Covariance blocks repaired (negative eigenvalues clipped) to build sigma points.
    pub covariance_repairs: usize,
}

impl AbsoluteMap {
    pub fn new(cell_size: f64) -> Self {
        Self {
            landmarks: BTreeMap::new(),
            grid: Grid::new(cell_size),
            next_id: 0,
            max_trace: 0.0,
            covariance_repairs: 0,
        }
    }

    /// Ids of the landmarks in cells near p.
    pub fn near(&self, p: &Vector2<f64>, radius: f64) -> Vec<usize> {
        self.grid.near(p, radius)
    }

    /// Starts a landmark at g(x, z) from the pose belief; returns its id.
    #[allow(clippy::too_many_arguments)]
    pub fn initialize(
        &mut self,
        params: &UnscentedParameters,
        sensor: &RangeBearing,
        x: &Pose2,
        p_x: &Matrix3<f64>,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
        step: u64,
    ) -> Result<usize> {
        let (a, p_a) = stack::<U5>(&[
            (x.to_vector().as_slice(), p_x.as_slice()),
            (&[0.0, 0.0], r.as_slice()),
        ]);
        let sigma = SigmaPoints::new_semidefinite(params, &a, &p_a)?;
        self.covariance_repairs += sigma.repaired as usize;
        let g = |a: &Vector5<f64>| {
            sensor.inverse(
                &Pose2::new(a[0], a[1], a[2]),
                &(z + Vector2::new(a[3], a[4])),
            )
        };
        let t = unscented_transform(&sigma, g, &Angles(&[2]), &EUCLIDEAN);
        let (mean, cov) = (t.mean, t.cov);
        let id = self.next_id;
        self.next_id += 1;
        self.max_trace = self.max_trace.max(cov.trace());
        self.grid.insert(id, &mean);
        self.landmarks.insert(
            id,
            AbsoluteLandmark {
                mean,
                cov: 0.5 * (cov + cov.transpose()),
                track: Track::first_sighting(),
                floor: pose_share(sensor, x, p_x, z),
                pose_floor: *p_x,
                last_seen: step,
            },
        );
        Ok(id)
    }

    /// The UKF update of landmark `id` with z from the pose belief N(x, P).
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        params: &UnscentedParameters,
        rule: MapUpdate,
        sensor: &RangeBearing,
        x: &Pose2,
        p_x: &Matrix3<f64>,
        id: usize,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
        step: u64,
    ) -> Result<()> {
        let lm = self
            .landmarks
            .get_mut(&id)
            .ok_or_else(|| Error::Internal(format!("absolute map: no landmark {id}")))?;
        // The intersection's update with blockdiag(P_j/ω, P/(1 − ω)) and R, done as the
        // same update with every covariance times c = min(ω, 1 − ω) and the posterior
        // covariance over c (the same mean and, linearized, the same posterior): no sigma
        // point spreads wider than the beliefs' own.
        let c = match rule {
            MapUpdate::Intersection => {
                let (h_x, h_f) = sensor.jacobians(x, &lm.mean);
                let q = h_x * p_x * h_x.transpose();
                Some(intersection_weight(&lm.cov, &h_f, &q, r)?)
            }
            _ => None,
        }
        .map(|omega| (omega, omega.min(1.0 - omega)));
        let (p_f, p_xx, r) = match c {
            Some((omega, c)) => (lm.cov * (c / omega), p_x * (c / (1.0 - omega)), r * c),
            None => (lm.cov, *p_x, *r),
        };
        let (a, p_a) = stack::<U5>(&[
            (lm.mean.as_slice(), p_f.as_slice()),
            (x.to_vector().as_slice(), p_xx.as_slice()),
        ]);
        let sigma = SigmaPoints::new_semidefinite(params, &a, &p_a)?;
        self.covariance_repairs += sigma.repaired as usize;
        let h = |a: &Vector5<f64>| {
            sensor.expected(&Pose2::new(a[2], a[3], a[4]), &Vector2::new(a[0], a[1]))
        };
        let t = unscented_transform(&sigma, h, &Angles(&[4]), &Angles(&[1]));
        let s = t.cov + r;
        let p_fz = t.cross_cov.fixed_view::<2, 2>(0, 0).into_owned();
        let s_inv = s.try_inverse().ok_or(Error::NotPositiveDefinite {
            what: "AMF innovation covariance",
        })?;
        let k = p_fz * s_inv;
        let nu = RangeBearing::residual(z, &t.mean);
        lm.mean += k * nu;
        let posterior = (p_f - k * s * k.transpose()) / c.map_or(1.0, |(_, c)| c);
        lm.cov = 0.5 * (posterior + posterior.transpose());
        let share = pose_share(sensor, x, p_x, z);
        if share.trace() < lm.floor.trace() {
            lm.floor = share;
            lm.pose_floor = *p_x;
        }
        if rule == MapUpdate::Floor {
            lm.cov = raise_to(&lm.cov, &lm.floor);
        }
        lm.last_seen = step;
        self.grid.insert(id, &lm.mean);
        Ok(())
    }

    /// Sets a landmark's estimate (the `replace` feedback of fusion).
    pub fn set(&mut self, id: usize, mean: Vector2<f64>, cov: Matrix2<f64>) {
        if let Some(lm) = self.landmarks.get_mut(&id) {
            lm.mean = mean;
            lm.cov = cov;
            self.grid.insert(id, &mean);
        }
    }

    /// Removes a landmark.
    pub fn remove(&mut self, id: usize) {
        self.landmarks.remove(&id);
        self.grid.remove(id);
    }
}

/// G_x P G_xᵀ: the pose's share of a landmark placed from z.
fn pose_share(
    sensor: &RangeBearing,
    x: &Pose2,
    p_x: &Matrix3<f64>,
    z: &Vector2<f64>,
) -> Matrix2<f64> {
    let (g_x, _) = sensor.inverse_jacobians(x, z);
    let f = g_x * p_x * g_x.transpose();
    0.5 * (f + f.transpose())
}
