//! The constellation match: the rigid fit, the largest rigid set among distractors, the
//! refusal of an ambiguous one, the prior's gate on the fitted pose, and the front end's
//! trigger.

use nalgebra::{Matrix2, Matrix3, Vector2};
use ramf_core::constellation::{fit_residual, inside_prior, rigid_fit, unique_rigid_set, Pair};
use ramf_core::geometry::Pose2;
use ramf_core::models::RangeBearing;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CHI2_1_99: f64 = 6.634_896_601;

/// A 360° sensor (σ_r 0.2 m, σ_b 1°) mounted off the robot's centre.
fn sensor() -> RangeBearing {
    sensor_at(Pose2::new(0.5, 0.2, 0.1))
}

/// The same sensor mounted at `offset`.
fn sensor_at(offset: Pose2) -> RangeBearing {
    let fov = std::f64::consts::TAU;
    RangeBearing::new(60.0, 0.0, fov, 0.0, 0.2, 1f64.to_radians(), offset).unwrap()
}

/// Reading m of landmark `f` from robot pose `x`, paired with `landmark` at `mean`: its
/// point g(0, z) in the robot frame, as the front end makes it.
fn pair(m: usize, x: &Pose2, f: &Vector2<f64>, landmark: usize, mean: Vector2<f64>) -> Pair {
    let sensor = sensor();
    let z = sensor.expected(x, f);
    let origin = Pose2::default();
    let (_, g_z) = sensor.inverse_jacobians(&origin, &z);
    Pair {
        reading: m,
        landmark,
        point: sensor.inverse(&origin, &z),
        point_cov: g_z * sensor.noise_covariance(false) * g_z.transpose(),
        mean,
        cov: Matrix2::identity() * 1e-3,
    }
}

#[test]
fn the_rigid_fit_recovers_the_robot_pose() {
    let x = Pose2::new(3.0, -2.0, 0.7);
    let landmarks = [
        Vector2::new(10.0, 0.0),
        Vector2::new(0.0, 12.0),
        Vector2::new(-8.0, -5.0),
    ];
    let pairs: Vec<Pair> = landmarks
        .iter()
        .enumerate()
        .map(|(m, f)| pair(m, &x, f, m, *f))
        .collect();
    let fit = rigid_fit(&pairs);
    assert!(fit.residual(&x).norm() < 1e-9, "{fit:?}");
}

#[test]
fn the_largest_rigid_set_is_the_true_one_among_distractors() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let x = Pose2::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-3.0..3.0),
        );
        // Four to six readings: with three, a distractor can keep both its distances by
        // chance (a tie of two sets, refused as ambiguous).
        let k = rng.random_range(4..=6);
        let truth: Vec<Vector2<f64>> = (0..k)
            .map(|_| {
                x.position()
                    + Vector2::new(rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0))
            })
            .collect();
        // Each reading: its own landmark and a distractor 5-10 m away, the distractor first
        // (the more likely under a prediction far off).
        let pairs: Vec<Vec<Pair>> = truth
            .iter()
            .enumerate()
            .map(|(m, f)| {
                let angle = rng.random_range(0.0..std::f64::consts::TAU);
                let offset = rng.random_range(5.0..10.0) * Vector2::new(angle.cos(), angle.sin());
                vec![pair(m, &x, f, 100 + m, f + offset), pair(m, &x, f, m, *f)]
            })
            .collect();
        let set = unique_rigid_set(&pairs, CHI2_1_99, 100_000, |_| true).unwrap();
        let mut chosen: Vec<(usize, usize)> = set.iter().map(|p| (p.reading, p.landmark)).collect();
        chosen.sort();
        let expected: Vec<(usize, usize)> = (0..k).map(|m| (m, m)).collect();
        assert_eq!(chosen, expected);
        assert!(rigid_fit(&set).residual(&x).norm() < 0.5);
    }
}

/// A square of four landmarks seen from its centre: its readings fit the square as it is
/// and turned by 90°, 180° or 270° (each reading paired with its neighbour).
fn square_scan(x: &Pose2) -> Vec<Vec<Pair>> {
    let corners: Vec<Vector2<f64>> = [(10.0, 0.0), (0.0, 10.0), (-10.0, 0.0), (0.0, -10.0)]
        .iter()
        .map(|&(a, b)| x.position() + Vector2::new(a, b))
        .collect();
    (0..4)
        .map(|m| {
            (0..4)
                .map(|l| pair(m, x, &corners[m], l, corners[l]))
                .collect()
        })
        .collect()
}

#[test]
fn an_ambiguous_constellation_is_refused_unless_the_prior_tells_them_apart() {
    let x = Pose2::new(1.0, 2.0, 0.3);
    let pairs = square_scan(&x);
    // Four rigid sets of four, one per turn of the square: the readings cannot tell them.
    assert!(unique_rigid_set(&pairs, CHI2_1_99, 100_000, |_| true).is_none());
    // Pairwise distances keep the mirror images too (reading m with corner −m); their fit
    // cannot explain the readings. With that test and the prior's gate, only the pose
    // near x is left: the true pairing, taken.
    let sigma = 10f64.to_radians();
    let prior = (
        x,
        Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, sigma * sigma)),
    );
    let mirror: Vec<Pair> = (0..4).map(|m| pairs[m][(4 - m) % 4]).collect();
    let chi2_5_99 = 15.086_272_47; // χ²_{2k−3}(0.99), k = 4
    assert!(fit_residual(&mirror, &rigid_fit(&mirror)) > chi2_5_99);
    let set = unique_rigid_set(&pairs, CHI2_1_99, 100_000, |set| {
        let fit = rigid_fit(set);
        fit_residual(set, &fit) <= chi2_5_99 && inside_prior(&fit, &prior, 21.107_513_67)
    })
    .unwrap();
    assert!(fit_residual(&set, &rigid_fit(&set)) < 1e-12);
    assert!(set.iter().all(|p| p.reading == p.landmark) && set.len() == 4);
}

#[test]
fn fewer_than_three_pairings_make_no_constellation() {
    let x = Pose2::new(0.0, 0.0, 0.0);
    let pairs: Vec<Vec<Pair>> = [Vector2::new(10.0, 0.0), Vector2::new(0.0, 12.0)]
        .iter()
        .enumerate()
        .map(|(m, f)| vec![pair(m, &x, f, m, *f)])
        .collect();
    assert!(unique_rigid_set(&pairs, CHI2_1_99, 100_000, |_| true).is_none());
}

#[test]
fn the_prior_gate_takes_a_three_sigma_turn_and_refuses_a_five_sigma_one() {
    let sigma = 10f64.to_radians();
    let prior = (
        Pose2::new(0.0, 0.0, 0.0),
        Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, sigma * sigma)),
    );
    let gate = 21.107_513_67; // χ²₃(0.9999)
    assert!(inside_prior(
        &Pose2::new(0.0, 0.0, 3.0 * sigma),
        &prior,
        gate
    ));
    assert!(!inside_prior(
        &Pose2::new(0.0, 0.0, 5.0 * sigma),
        &prior,
        gate
    ));
}

/// FastSLAM 2.0's prior over a step of MR.CLAM (robot 3, seed 2, traced): rank 2, its
/// numerical inverse gave d² = −2.5 × 10²⁴ for a fit 3.5 m and 47° away, which the gate
/// took. A prior that is not positive definite bounds no gate: every pose is refused.
#[test]
fn the_prior_gate_refuses_what_a_singular_prior_cannot_bound() {
    let p = Matrix3::new(
        1.6755771351539608e-7,
        -2.5576464642996036e-7,
        -3.4024007262215447e-8,
        -2.5576464642996036e-7,
        3.906092341111542e-7,
        -2.2388875200330197e-8,
        -3.4024007262215447e-8,
        -2.2388875200330197e-8,
        2.7201801985882038e-5,
    );
    let prior = (Pose2::new(3.97, 1.21, 123.6f64.to_radians()), p);
    let fit = Pose2::new(4.79, 4.63, 170.7f64.to_radians());
    assert!(!inside_prior(&fit, &prior, 21.107_513_67));
    // Zero (FastSLAM 1.0's point) bounds nothing either.
    assert!(!inside_prior(
        &prior.0,
        &(prior.0, Matrix3::zeros()),
        21.107_513_67
    ));
}

/// One landmark, independent of a nearly certain pose at the origin.
struct OneLandmark(Vector2<f64>);

impl ramf_core::jcbb::Correlations for OneLandmark {
    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        (Pose2::default(), Matrix3::identity() * 1e-8)
    }
    fn landmark_mean(&self, _id: usize) -> Vector2<f64> {
        self.0
    }
    fn landmark_cov(&self, _id: usize) -> Matrix2<f64> {
        Matrix2::identity() * 1e-8
    }
}

#[test]
fn a_directionless_reading_is_no_evidence_of_a_prediction_far_off() {
    use ramf_core::association::{AssociationOptions, Decision, Frontend};
    use ramf_core::jcbb::Correlations;
    use ramf_core::models::Observation;
    // Two readings 5 cm from the sensor (within 2σ_r: no direction) and one 3.6σ_b off its
    // landmark, between the gates (d² ≈ 13): one discard, and the match needs two. FastSLAM's
    // quorum asks `far_off` and the match asks its own trigger: both must read it alike.
    let sensor = sensor_at(Pose2::default());
    let options = AssociationOptions {
        constellation: true,
        ..AssociationOptions::default()
    };
    let frontend = Frontend::new(options, sensor, sensor.noise_covariance(false));
    let belief = OneLandmark(Vector2::new(5.0, 0.0));
    let reading = |range: f64, bearing_deg: f64| Observation {
        range,
        bearing: bearing_deg.to_radians(),
        landmark: None,
    };
    let scan = [reading(0.05, 10.0), reading(0.05, -40.0), reading(5.0, 3.6)];
    let near = vec![vec![0]; scan.len()];
    let truth = std::collections::HashMap::<usize, usize>::new();
    let (x, p) = belief.pose();
    let propose = || {
        frontend
            .propose(&scan, &truth, &near, &belief, |_, z| {
                let (h_x, h_f) = sensor.jacobians(&x, &belief.0);
                let s = h_x * p * h_x.transpose()
                    + h_f * belief.landmark_cov(0) * h_f.transpose()
                    + sensor.noise_covariance(false);
                Ok((
                    RangeBearing::residual(z, &sensor.expected(&x, &belief.0)),
                    s,
                ))
            })
            .unwrap()
    };
    assert!(!frontend.far_off(&propose(), &scan));
    let matched = frontend.settle(propose(), &scan, Some(&belief));
    assert_eq!(matched, vec![Decision::Discard; 3]);
    assert_eq!(matched, frontend.unmatched(propose(), &scan));
}
