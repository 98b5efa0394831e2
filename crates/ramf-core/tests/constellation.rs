//! The constellation match: the rigid fit, the largest rigid set among distractors, and
//! the prior's gate on the fitted pose.

use nalgebra::{Matrix2, Matrix3, Vector2};
use ramf_core::constellation::{inside_prior, largest_rigid_set, rigid_fit, Pair};
use ramf_core::geometry::Pose2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const R: Matrix2<f64> = Matrix2::new(0.04, 0.0, 0.0, 3e-4); // σ_r 0.2 m, σ_b 1°
const CHI2_1_99: f64 = 6.634_896_601;

/// Reading m of landmark `f` from sensor pose `s`, paired with `landmark` at `mean`.
fn pair(
    m: usize,
    s: &Pose2,
    f: &Vector2<f64>,
    landmark: usize,
    mean: Vector2<f64>,
    d2: f64,
) -> Pair {
    let local = s.inverse().transform_point(f);
    let z = Vector2::new(local.norm(), local[1].atan2(local[0]));
    let (point, point_cov) = Pair::point_of(&z, &R);
    Pair {
        reading: m,
        landmark,
        point,
        point_cov,
        mean,
        cov: Matrix2::identity() * 1e-3,
        d2,
    }
}

#[test]
fn the_rigid_fit_recovers_the_sensor_pose() {
    let s = Pose2::new(3.0, -2.0, 0.7);
    let landmarks = [
        Vector2::new(10.0, 0.0),
        Vector2::new(0.0, 12.0),
        Vector2::new(-8.0, -5.0),
    ];
    let pairs: Vec<Pair> = landmarks
        .iter()
        .enumerate()
        .map(|(m, f)| pair(m, &s, f, m, *f, 0.0))
        .collect();
    let fit = rigid_fit(&pairs);
    assert!(fit.residual(&s).norm() < 1e-9, "{fit:?}");
}

#[test]
fn the_largest_rigid_set_is_the_true_one_among_distractors() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let s = Pose2::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-3.0..3.0),
        );
        // Four to six readings: with three, a distractor can keep both its distances by
        // chance (a tie the smaller Σ d² then breaks its way).
        let k = rng.random_range(4..=6);
        let truth: Vec<Vector2<f64>> = (0..k)
            .map(|_| {
                s.position()
                    + Vector2::new(rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0))
            })
            .collect();
        // Each reading: its own landmark and a distractor 5-10 m away, the distractor the
        // more likely by d² (as under a prediction far off).
        let pairs: Vec<Vec<Pair>> = truth
            .iter()
            .enumerate()
            .map(|(m, f)| {
                let angle = rng.random_range(0.0..std::f64::consts::TAU);
                let offset = rng.random_range(5.0..10.0) * Vector2::new(angle.cos(), angle.sin());
                vec![
                    pair(m, &s, f, 100 + m, f + offset, 1.0),
                    pair(m, &s, f, m, *f, 5.0),
                ]
            })
            .collect();
        let set = largest_rigid_set(&pairs, CHI2_1_99, 100_000);
        let mut chosen: Vec<(usize, usize)> = set.iter().map(|p| (p.reading, p.landmark)).collect();
        chosen.sort();
        let expected: Vec<(usize, usize)> = (0..k).map(|m| (m, m)).collect();
        assert_eq!(chosen, expected);
        assert!(rigid_fit(&set).residual(&s).norm() < 0.5);
    }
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
