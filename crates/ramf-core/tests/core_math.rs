//! Geometry, Gaussian and unscented-transform properties, each against closed-form values.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};
use ramf_core::gaussian::Gaussian;
use ramf_core::geometry::{circular_mean, wrap_angle, Pose2};
use ramf_core::unscented::{
    psd_pseudo_inverse, psd_solve, unscented_transform, Angles, SigmaPoints, UnscentedParameters,
    EUCLIDEAN,
};
use ramf_core::Error;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

#[test]
fn wrap_angle_lands_in_half_open_interval() {
    assert_eq!(wrap_angle(PI), PI);
    assert_eq!(wrap_angle(-PI), PI);
    assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(-0.5 * PI - 4.0 * PI) + 0.5 * PI).abs() < 1e-12);
    for i in -1000..1000 {
        let a = wrap_angle(i as f64 * 0.0731);
        assert!(a > -PI && a <= PI);
        assert!(
            ((i as f64 * 0.0731 - a) / (2.0 * PI)).fract().abs() < 1e-9
                || ((i as f64 * 0.0731 - a) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
        );
    }
}

#[test]
fn wrap_angle_equals_the_remainder_definition_bit_for_bit() {
    // The fast paths (a turn either side) must give exactly what rem_euclid gives.
    let reference = |a: f64| {
        if a > -PI && a <= PI {
            return a;
        }
        let r = a.rem_euclid(2.0 * PI);
        if r > PI {
            r - 2.0 * PI
        } else {
            r
        }
    };
    let edges = [PI, -PI, 2.0 * PI, -2.0 * PI, 3.0 * PI, -3.0 * PI];
    let mut angles: Vec<f64> = edges
        .iter()
        .flat_map(|&e| [e.next_down(), e, e.next_up()])
        .collect();
    angles.extend((-30_000..30_000).map(|i| i as f64 * 3.1e-4 + 1e-7));
    for a in angles {
        assert_eq!(wrap_angle(a).to_bits(), reference(a).to_bits(), "{a:e}");
    }
}

#[test]
fn circular_mean_averages_on_the_circle() {
    let m = circular_mean([179f64.to_radians(), -179f64.to_radians()], &[0.5, 0.5]);
    assert!((m.abs() - PI).abs() < 1e-12);
    let m = circular_mean([0.1, 0.3], &[0.75, 0.25]);
    assert!((m - 0.15).abs() < 1e-3);
}

#[test]
fn composition_inverse_and_between() {
    let a = Pose2::new(1.0, 2.0, 3.0);
    let b = Pose2::new(-0.5, 4.0, -2.9);
    let id = a.compose(&a.inverse());
    assert!(id.to_vector().norm() < 1e-12);
    let rel = a.between(&b);
    assert!(a.compose(&rel).residual(&b).norm() < 1e-12);
    // A point 1 m ahead of a pose facing +y is 1 m above it.
    let p = Pose2::new(1.0, 1.0, 0.5 * PI).transform_point(&Vector2::new(1.0, 0.0));
    assert!((p - Vector2::new(1.0, 2.0)).norm() < 1e-12);
    assert!(
        (Pose2::new(0.0, 0.0, PI - 0.01).residual(&Pose2::new(0.0, 0.0, -PI + 0.01))[2] + 0.02)
            .abs()
            < 1e-12
    );
}

#[test]
fn gaussian_construction_is_checked() {
    let m = Vector2::new(0.0, 0.0);
    assert!(matches!(
        Gaussian::new(m, Matrix2::new(1.0, 0.5, 0.4, 1.0)),
        Err(Error::NotSymmetric { .. })
    ));
    assert!(matches!(
        Gaussian::new(m, Matrix2::new(1.0, 2.0, 2.0, 1.0)),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Gaussian::new(m, Matrix2::new(f64::NAN, 0.0, 0.0, 1.0)),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        Gaussian::new(DVector::zeros(2), DMatrix::identity(3, 3)),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn gaussian_log_pdf_matches_closed_form() {
    // 2D: log N = -ln(2π) - ½ ln det P - ½ dᵀ P⁻¹ d, with P⁻¹ written out by hand.
    let p = Matrix2::new(2.0, 0.6, 0.6, 1.0);
    let g = Gaussian::new(Vector2::new(1.0, -1.0), p).unwrap();
    let x = Vector2::new(2.0, 0.5);
    let d = x - Vector2::new(1.0, -1.0);
    let det: f64 = 2.0 * 1.0 - 0.36;
    let inv = Matrix2::new(1.0, -0.6, -0.6, 2.0) / det;
    let expected = -(2.0 * PI).ln() - 0.5 * det.ln() - 0.5 * (d.transpose() * inv * d)[0];
    assert!((g.log_pdf(&x) - expected).abs() < 1e-12);
}

#[test]
fn gaussian_samples_have_its_moments() {
    // n = 200 000 draws: the sample mean's σ is √(P_ii / n) ≈ 0.003; 5σ bounds.
    let p = Matrix3::new(4.0, 1.0, 0.5, 1.0, 2.0, -0.3, 0.5, -0.3, 1.0);
    let mu = Vector3::new(1.0, 2.0, -3.0);
    let g = Gaussian::new(mu, p).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 200_000;
    let samples: Vec<Vector3<f64>> = (0..n).map(|_| g.sample(&mut rng)).collect();
    let mean = samples.iter().sum::<Vector3<f64>>() / n as f64;
    let cov = samples
        .iter()
        .map(|s| (s - mean) * (s - mean).transpose())
        .sum::<Matrix3<f64>>()
        / (n as f64 - 1.0);
    for i in 0..3 {
        assert!((mean[i] - mu[i]).abs() < 5.0 * (p[(i, i)] / n as f64).sqrt());
        for j in 0..3 {
            // Var of a sample covariance entry: (P_ij² + P_ii P_jj) / n.
            let sd = ((p[(i, j)].powi(2) + p[(i, i)] * p[(j, j)]) / n as f64).sqrt();
            assert!(
                (cov[(i, j)] - p[(i, j)]).abs() < 5.0 * sd,
                "cov[{i},{j}] = {}",
                cov[(i, j)]
            );
        }
    }
}

fn test_gaussian() -> (DVector<f64>, DMatrix<f64>) {
    (
        DVector::from_vec(vec![1.0, -2.0, 0.5]),
        DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.0, -0.2, 0.1, -0.2, 0.5]),
    )
}

#[test]
fn sigma_points_reproduce_mean_and_covariance() {
    let (mean, cov) = test_gaussian();
    for params in [
        UnscentedParameters::default(),
        UnscentedParameters::new(1.0, 2.0, 0.0).unwrap(),
        UnscentedParameters::new(0.5, 2.0, 3.0 - 3.0).unwrap(),
    ] {
        let sp = SigmaPoints::new(&params, &mean, &cov).unwrap();
        assert_eq!(sp.points.len(), 7);
        assert!((sp.weights_mean.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        let m: DVector<f64> = sp
            .points
            .iter()
            .zip(&sp.weights_mean)
            .map(|(p, w)| *w * p)
            .sum();
        let c: DMatrix<f64> = sp
            .points
            .iter()
            .zip(&sp.weights_mean)
            .map(|(p, w)| *w * (p - &mean) * (p - &mean).transpose())
            .sum();
        // With α = 1e-3 the weights are ~±3e5: the sums cancel to ~1e-10 of the entries.
        let tol = 1e-12 * sp.weights_mean[0].abs().max(1.0);
        let (dm, dc) = ((m - &mean).amax(), (c - &cov).amax());
        assert!(dm < tol && dc < tol, "mean off by {dm}, cov off by {dc}");
    }
}

#[test]
fn unscented_transform_is_exact_for_linear_maps() {
    let (mean, cov) = test_gaussian();
    let a = DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 0.0, -1.0, 0.5, 3.0]);
    let b = DVector::from_vec(vec![0.3, -0.7]);
    let sp = SigmaPoints::new(
        &UnscentedParameters::new(1.0, 2.0, 0.0).unwrap(),
        &mean,
        &cov,
    )
    .unwrap();
    let t = unscented_transform(&sp, |x| &a * x + &b, &EUCLIDEAN, &EUCLIDEAN);
    assert!((t.mean - (&a * &mean + &b)).amax() < 1e-12);
    assert!((t.cov - &a * &cov * a.transpose()).amax() < 1e-12);
    assert!((t.cross_cov - &cov * a.transpose()).amax() < 1e-12);
}

#[test]
fn unscented_mean_of_a_quadratic_is_exact() {
    // y = x², x ~ N(μ, σ²): E[y] = μ² + σ² for any α (the UT matches second moments).
    for alpha in [1e-3, 0.5, 1.0] {
        let sp = SigmaPoints::new(
            &UnscentedParameters::new(alpha, 2.0, 0.0).unwrap(),
            &DVector::from_vec(vec![1.5]),
            &DMatrix::from_element(1, 1, 0.25),
        )
        .unwrap();
        let t = unscented_transform(&sp, |x| x.map(|v| v * v), &EUCLIDEAN, &EUCLIDEAN);
        assert!(
            (t.mean[0] - (2.25 + 0.25)).abs() < 1e-6,
            "alpha {alpha}: {}",
            t.mean[0]
        );
    }
}

#[test]
fn unscented_angles_average_across_the_wrap() {
    // A heading at π with σ = 0.1: sigma points straddle ±π, the mean stays at π (not 0)
    // and the covariance is 0.01, not (2π)²-sized.
    let mean = DVector::from_vec(vec![0.0, PI]);
    let cov = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.01]));
    let sp = SigmaPoints::new(
        &UnscentedParameters::new(1.0, 2.0, 0.0).unwrap(),
        &mean,
        &cov,
    )
    .unwrap();
    let space = Angles(&[1]);
    let t = unscented_transform(
        &sp,
        |x| DVector::from_vec(vec![x[0], wrap_angle(x[1])]),
        &space,
        &space,
    );
    assert!((wrap_angle(t.mean[1] - PI)).abs() < 1e-12);
    assert!((t.cov[(1, 1)] - 0.01).abs() < 1e-12);
    assert!((t.cross_cov[(1, 1)] - 0.01).abs() < 1e-12);
}

#[test]
fn sigma_points_refuse_bad_input() {
    let (mean, cov) = test_gaussian();
    let p = UnscentedParameters::default();
    assert!(matches!(
        SigmaPoints::new(&p, &mean, &DMatrix::zeros(3, 3)),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        SigmaPoints::new(&p, &mean, &DMatrix::identity(2, 2)),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(UnscentedParameters::new(0.0, 2.0, 0.0).is_err());
    let tiny = UnscentedParameters::new(1e-3, 2.0, -3.0).unwrap();
    assert!(matches!(
        SigmaPoints::new(&tiny, &mean, &cov),
        Err(Error::InvalidParameter { .. })
    ));
}

#[test]
fn semidefinite_sigma_points_repair_round_off_and_refuse_real_faults() {
    // A covariance with an eigenvalue of -1e-6 of its largest: clipped, and flagged as a
    // repair; one of -0.1 of its largest is no round-off and is refused.
    let mean = DVector::zeros(2);
    let params = UnscentedParameters::default();
    let slightly = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1e-6]);
    let sp = SigmaPoints::new_semidefinite(&params, &mean, &slightly).unwrap();
    assert!(sp.repaired && sp.points.iter().all(|p| p.iter().all(|v| v.is_finite())));
    let fine = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    assert!(
        !SigmaPoints::new_semidefinite(&params, &mean, &fine)
            .unwrap()
            .repaired
    );
    let bad = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -0.1]);
    assert!(matches!(
        SigmaPoints::new_semidefinite(&params, &mean, &bad),
        Err(Error::NotPositiveDefinite { .. })
    ));
}

#[test]
fn association_scores_match_the_gaussian_density() {
    // The closed-form 2 × 2 score against the Cholesky-based Gaussian log-pdf.
    use ramf_core::association::Candidate;
    for (s, nu) in [
        (Matrix2::new(2.0, 0.3, 0.3, 0.5), Vector2::new(0.7, -0.2)),
        (
            Matrix2::new(1e-4, -2e-5, -2e-5, 3e-4),
            Vector2::new(1e-2, 3e-2),
        ),
        (
            Matrix2::new(400.0, 1.0, 1.0, 0.01),
            Vector2::new(-30.0, 0.1),
        ),
    ] {
        let c = Candidate::new(7, &nu, &s).unwrap();
        let g = Gaussian::new(Vector2::zeros(), s).unwrap();
        assert!((c.log_likelihood - g.log_pdf(&nu)).abs() < 1e-9 * g.log_pdf(&nu).abs().max(1.0));
        assert!((c.d2 - g.mahalanobis_squared(&nu)).abs() < 1e-9 * c.d2.max(1.0));
    }
    assert!(Candidate::new(
        0,
        &Vector2::new(1.0, 0.0),
        &Matrix2::new(1.0, 2.0, 2.0, 1.0)
    )
    .is_none());
    assert!(Candidate::new(
        0,
        &Vector2::new(1.0, 0.0),
        &Matrix2::new(f64::NAN, 0.0, 0.0, 1.0)
    )
    .is_none());
}

#[test]
fn raise_to_dominates_the_floor_and_keeps_what_already_does() {
    use ramf_core::gaussian::raise_to;
    let p = Matrix2::new(1.0, 0.2, 0.2, 0.05);
    let floor = Matrix2::new(0.3, 0.0, 0.0, 0.3);
    let r = raise_to(&p, &floor);
    // r ⪰ floor and r ⪰ p (eigenvalues of the differences ≥ 0).
    assert!((r - floor)
        .symmetric_eigenvalues()
        .iter()
        .all(|&l| l >= -1e-12));
    assert!((r - p).symmetric_eigenvalues().iter().all(|&l| l >= -1e-12));
    // Already above the floor: unchanged.
    assert_eq!(raise_to(&p, &(Matrix2::identity() * 1e-3)), p);
    // floor = f·I raises each eigenvalue of P to max(λ, f).
    let q = Matrix3::new(2.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1e-6);
    let raised = raise_to(&q, &(Matrix3::identity() * 0.01));
    let mut before: Vec<f64> = q
        .symmetric_eigenvalues()
        .iter()
        .map(|l| l.max(0.01))
        .collect();
    let mut after: Vec<f64> = raised.symmetric_eigenvalues().iter().copied().collect();
    before.sort_by(f64::total_cmp);
    after.sort_by(f64::total_cmp);
    for (a, b) in after.iter().zip(&before) {
        assert!((a - b).abs() < 1e-12, "{after:?} vs {before:?}");
    }
}

#[test]
fn psd_solve_inverts_the_block_that_broke_ukf_slam() {
    // The pose-and-landmark block of UKF-SLAM's covariance at step 64 of the noise-ladder
    // run (σ_θ = 1.5°, seed 4) where the pseudo-inverse through nalgebra's symmetric
    // eigensolver came out wrong (dimforge/nalgebra#1109) and the update made the joint
    // covariance indefinite. P⁺ B must satisfy P (P⁺ B) = B; the eigen path must either
    // reproduce P or refuse.
    #[rustfmt::skip]
    let p = DMatrix::from_row_slice(5, 5, &[
        5.207482812248898, -1.734851421632844, 0.049695905395075596, 5.002362021203505, -1.8930544533599465,
        -1.734851421632844, 4.316481803380737, -0.05696781724267958, -1.504951277979291, 4.497616199032829,
        0.049695905395075596, -0.05696781724267958, 0.0017409075426946005, 0.044010416494106364, -0.06279115691343842,
        5.002362021203505, -1.504951277979291, 0.044010416494106364, 4.841218290051572, -1.6550096142418724,
        -1.8930544533599465, 4.497616199032829, -0.06279115691343842, -1.6550096142418724, 4.716184035499836,
    ]);
    let b = DMatrix::identity(5, 5);
    let x = psd_solve("test", &p, &b).unwrap();
    assert!((&p * &x - &b).amax() < 1e-9);
    if let Ok(pinv) = psd_pseudo_inverse("test", &p) {
        assert!((&p * pinv - &b).amax() < 1e-6);
    }
}

#[test]
fn psd_root_of_the_matrix_nalgebras_eigensolver_mispairs() {
    // FastSLAM 2.0's proposal covariance on Victoria Park (rank 2, badly scaled): nalgebra's
    // symmetric eigensolver returns eigenvectors that do not reproduce it (nalgebra#1109);
    // the accurate fallback gives a root R with R Rᵀ = Σ.
    let sigma = Matrix3::from_row_slice(&[
        0.0016835694679491313,
        -0.000006336915954936528,
        0.000010833174759653591,
        -0.000006336915954936528,
        0.000000023949442604119436,
        -0.000000040750047949759544,
        0.000010833174759653591,
        -0.000000040750047949759544,
        0.00000006971446658397163,
    ]);
    let root = ramf_core::unscented::psd_sqrt("proposal", &sigma).unwrap();
    let back = root * root.transpose();
    assert!((back - sigma).amax() < 1e-9 * sigma.amax());
}

#[test]
fn psd_root_of_a_motion_prior_with_two_nearly_equal_eigenvalues() {
    // FastSLAM 2.0's unicycle motion prior F_u M F_uᵀ (rank 2, eigenvalues 0.01003 and
    // 0.00994) on `experiments/random_worlds.py` world 157: nalgebra's closed-form 2 × 2 step
    // reproduces it only to 2e-8 of its largest entry, which the check refused, so the
    // run stopped ("covariance is not positive definite"). The root must reproduce Σ to
    // round-off.
    let sigma = Matrix3::from_row_slice(&[
        0.00904668423007634,
        0.0025243655663845246,
        0.0014469327780516708,
        0.0025243655663845246,
        0.003299625872757302,
        -0.00397383399503579,
        0.0014469327780516708,
        -0.00397383399503579,
        0.007615435494667714,
    ]);
    let root = ramf_core::unscented::psd_sqrt("proposal", &sigma).unwrap();
    let back = root * root.transpose();
    assert!((back - sigma).amax() < 1e-14 * sigma.amax());
}

mod landmark_existence {
    use nalgebra::{Matrix2, Vector2};
    use ramf_core::association::AssociationOptions;
    use ramf_core::geometry::Pose2;
    use ramf_core::map::{Existence, Track, TrackPolicy};
    use ramf_core::models::RangeBearing;
    use std::f64::consts::PI;

    fn policy(p_d: f64, clutter: f64) -> TrackPolicy {
        let sensor = RangeBearing::new(25.0, 2.0, PI, 0.0, 0.2, 0.02, Pose2::default())
            .unwrap()
            .with_detection(p_d, clutter)
            .unwrap();
        let mut policy = TrackPolicy::default();
        policy.existence = Existence::Evidence;
        policy.for_sensor(&sensor, &AssociationOptions::default())
    }

    #[test]
    fn a_perfect_sensor_confirms_at_the_second_sighting_and_drops_at_the_first_miss() {
        // P_D = 1, no clutter: P_a = p_gate = 0.99, P_FA = 1 - p_gate = 0.01, so one
        // sighting adds ln 99 (P(exists) 0.5 → 0.99) and one sure miss takes it back.
        let p = policy(1.0, 0.0);
        let mut t = Track::first_sighting();
        assert!(!t.confirmed(&p, false));
        t.seen(&p);
        assert!(t.confirmed(&p, false));
        let mut tentative = Track::first_sighting();
        assert!(
            !tentative.missed(&p, false, 0.0),
            "not in view: no evidence"
        );
        assert_eq!(tentative.log_odds, 0.0);
        assert!(tentative.missed(&p, false, 1.0));
        // A confirmed landmark goes too, once the misses outweigh its sightings.
        let mut misses = 0;
        while !t.missed(&p, false, 1.0) {
            misses += 1;
        }
        assert_eq!(misses, 1);
    }

    #[test]
    fn detection_and_clutter_rates_weigh_the_evidence() {
        // P_D = 0.8 and λ = 2 a scan: a miss weighs ln((1 - 0.792) / (1 - P_FA)), P_FA the
        // 1 - p_gate floor (λ's share of a gate is smaller here), so a landmark seen k
        // times survives about 2.8 k misses.
        let p = policy(0.8, 2.0);
        let mut t = Track::first_sighting();
        t.seen(&p);
        let expected = (0.8f64 * 0.99 / 0.01).ln();
        assert!((t.log_odds - expected).abs() < 1e-12);
        assert!(
            !t.confirmed(&p, false),
            "ln 79.2 < ln 99: a third sighting is needed"
        );
        t.seen(&p);
        assert!(t.confirmed(&p, false));
        let miss = ((1.0f64 - 0.792) / 0.99).ln();
        let before = t.log_odds;
        t.missed(&p, false, 1.0);
        assert!((t.log_odds - before - miss).abs() < 1e-12);
        // Counts ignore all of it.
        let counts = TrackPolicy::default();
        let mut c = Track::first_sighting();
        c.seen(&counts);
        assert!(c.confirmed(&counts, false) && !c.missed(&counts, false, 1.0));
    }

    /// A record of `h` sightings after the first and `m` sure misses, in that order.
    fn record(p: &TrackPolicy, h: usize, m: usize) -> Track {
        let mut t = Track::first_sighting();
        (0..h).for_each(|_| t.seen(p));
        (0..m).for_each(|_| {
            t.missed(p, false, 1.0);
        });
        t
    }

    #[test]
    fn a_landmarks_own_detection_rate_is_integrated_out() {
        // κ = 10 about P_a = 0.8 · 0.99: Beta(7.92, 2.08) on [P_FA, 1] = [0.01, 1]. The
        // log-odds of a record is ln ∫ Beta(P) P^h (1 − P)^m dP / ∫ Beta(P) dP −
        // ln(P_FA^h (1 − P_FA)^m), both integrals over [P_FA, 1], checked by the midpoint
        // rule on 200,000 cells (the integrand is smooth for α, β > 1).
        let mut p = policy(0.8, 0.0);
        p.concentration = Some(10.0);
        let (a, b, low) = (10.0 * 0.792, 10.0 * 0.208, 0.01);
        let n = 200_000;
        let integral = |h: f64, m: f64| -> f64 {
            (0..n)
                .map(|i| {
                    let x = low + (1.0 - low) * (i as f64 + 0.5) / n as f64;
                    x.powf(a - 1.0 + h) * (1.0 - x).powf(b - 1.0 + m)
                })
                .sum::<f64>()
        };
        let norm = integral(0.0, 0.0);
        for (h, m) in [(1, 0), (3, 2), (0, 5), (6, 20)] {
            let t = record(&p, h, m);
            let (hf, mf) = (h as f64, m as f64);
            let expected = (integral(hf, mf) / norm).ln() - hf * 0.01f64.ln() - mf * 0.99f64.ln();
            assert!(
                (t.log_odds - expected).abs() < 1e-6,
                "{h}, {m}: {} vs {expected}",
                t.log_odds
            );
        }
        // κ → ∞ is the sensor-wide rule (at κ = 10⁸ the Beta's spread and lnΓ's rounding
        // each leave ≲ 10⁻⁵).
        p.concentration = Some(1e8);
        let mut plain = policy(0.8, 0.0);
        plain.concentration = None;
        for (h, m) in [(1, 0), (3, 2), (6, 20)] {
            assert!((record(&p, h, m).log_odds - record(&plain, h, m).log_odds).abs() < 1e-4);
        }
    }

    #[test]
    fn a_rarely_reported_landmark_survives_when_its_rate_is_its_own() {
        // Victoria Park's rate, P_D = 0.23 a step; a tree reported in one step of twenty.
        // With the sensor's rate each miss costs ln((1 − 0.228) / 0.99) = −0.25 and 19
        // misses outweigh a sighting's +3.1: removed within the first 200 steps. With its
        // own rate (κ = 2) its record soon shows it rare and it stays.
        let run = |kappa: Option<f64>| {
            let mut p = policy(0.23, 0.0);
            p.concentration = kappa;
            let mut t = Track::first_sighting();
            for step in 1..=200 {
                if step % 20 == 0 {
                    t.seen(&p);
                } else if t.missed(&p, false, 1.0) {
                    return Some(step);
                }
            }
            None
        };
        assert!(run(None).is_some_and(|step| step < 200));
        assert_eq!(run(Some(2.0)), None);
        // A landmark seen once and never again is still removed, and never confirmed on
        // the way: a rate below clutter's is no landmark.
        let mut p = policy(0.23, 0.0);
        p.concentration = Some(2.0);
        let mut once = Track::first_sighting();
        let mut misses = 0;
        while !once.missed(&p, false, 1.0) {
            misses += 1;
            assert!(!once.confirmed(&p, false) && misses < 100_000);
        }
        assert!(
            misses > 20,
            "{misses}: a rare landmark has time to be seen again"
        );
    }

    #[test]
    fn probability_in_view_is_the_normal_mass_inside_the_limits() {
        let s = RangeBearing::new(25.0, 2.0, PI, 0.0, 0.2, 0.02, Pose2::default()).unwrap();
        let cov = Matrix2::new(0.25, 0.0, 0.0, 0.01);
        // On the range limit: half; deep inside: all; on the field of view's edge: half.
        assert!((s.probability_in_view(&Vector2::new(25.0, 0.0), &cov) - 0.5).abs() < 1e-12);
        assert!((s.probability_in_view(&Vector2::new(10.0, 0.0), &cov) - 1.0).abs() < 1e-12);
        let edge = s.probability_in_view(&Vector2::new(10.0, 0.5 * PI), &cov);
        assert!((edge - 0.5).abs() < 1e-12);
        // One σ_r beyond the range: Φ(-1).
        let out = s.probability_in_view(&Vector2::new(25.5, 0.0), &cov);
        assert!((out - 0.158_655_253_931_457).abs() < 1e-9);
    }
}

#[test]
fn the_huber_noise_is_hubers_weight_on_the_whitened_innovation() {
    use ramf_core::models::{RangeBearing, HUBER_THRESHOLD_2D};
    // The 2-D threshold keeps the share of Gaussian readings that 1.345 keeps in 1-D.
    let k = HUBER_THRESHOLD_2D;
    let kept_1d = statrs::function::erf::erf(1.345 / 2f64.sqrt());
    assert!((1.0 - (-0.5 * k * k).exp() - kept_1d).abs() < 5e-4);
    let sensor = RangeBearing::new(10.0, 0.0, 6.0, 0.0, 0.1, 0.02, Pose2::default()).unwrap();
    let r = Matrix2::new(0.01, 0.0, 0.0, 4e-4);
    let hph = Matrix2::new(0.3, 0.1, 0.1, 0.05);
    let s = hph + r;
    let whitened = |nu: &Vector2<f64>| (nu.transpose() * s.try_inverse().unwrap() * nu)[0].sqrt();
    let inside = Vector2::new(0.5, 0.1);
    let outside = inside * (3.0 * k / whitened(&inside));
    assert_eq!(sensor.robust_noise(&r, &outside, &s), r, "no threshold: R");
    let robust = sensor.with_huber_threshold(Some(k)).unwrap();
    let d = whitened(&outside);
    assert!(whitened(&inside) < k && (d - 3.0 * k).abs() < 1e-9);
    assert_eq!(robust.robust_noise(&r, &inside, &s), r, "d ≤ k: R");
    let inflated = hph + robust.robust_noise(&r, &outside, &s);
    assert!((inflated - s * (d / k)).amax() < 1e-12, "d > k: S' = S·d/k");
    for bad in [0.0, -1.0, f64::NAN] {
        assert!(
            sensor.with_huber_threshold(Some(bad)).is_err(),
            "{bad} accepted"
        );
    }
}

/// Landmarks as disks of radius ρ (`RangeBearing::landmark_radius`): what a nearer one
/// hides is neither read by the simulator nor counted as missed by the filters.
mod occlusion {
    use nalgebra::{Matrix2, Matrix3, Vector2};
    use ramf_core::association::{AssociationOptions, Frontend};
    use ramf_core::geometry::Pose2;
    use ramf_core::map::{Existence, Track, TrackPolicy};
    use ramf_core::models::RangeBearing;
    use std::f64::consts::PI;

    fn sensor(radius: f64) -> RangeBearing {
        RangeBearing::new(25.0, 1.0, PI, 0.0, 0.2, 0.02, Pose2::default())
            .unwrap()
            .with_landmark_radius(radius)
            .unwrap()
    }

    #[test]
    fn a_nearer_disk_hides_the_centres_within_its_angular_radius() {
        // A trunk of 0.2 m at 5 m spans ±asin(0.04) = ±0.0400 rad.
        let z = [
            Vector2::new(5.0, 0.0),
            Vector2::new(10.0, 0.039),  // behind it, inside the shadow
            Vector2::new(10.0, -0.041), // just outside it
            Vector2::new(4.0, 0.1),     // nearer, beside it (its own shadow 0.05 rad)
            Vector2::new(12.0, 0.3),
        ];
        assert_eq!(
            sensor(0.2).hidden(&z),
            vec![false, true, false, false, false]
        );
        assert_eq!(
            sensor(0.0).hidden(&z),
            vec![false; 5],
            "points hide nothing"
        );
        // Within its own radius a trunk hides the whole half-plane behind it.
        let inside = [Vector2::new(0.1, 0.0), Vector2::new(3.0, 1.5)];
        assert_eq!(sensor(0.2).hidden(&inside), vec![false, true]);
        assert!(sensor(0.0).with_landmark_radius(-0.1).is_err());
    }

    #[test]
    fn a_hidden_landmark_records_no_miss() {
        // At the origin facing +x: a tree 5 m ahead, seen; a tentative one 10 m behind it,
        // unseen. With trunks of 0.2 m the second is hidden, not missed.
        let mut policy = TrackPolicy::default();
        policy.existence = Existence::Evidence;
        let unseen = |radius: f64| {
            let s = sensor(radius);
            let frontend =
                Frontend::new(AssociationOptions::default(), s, s.noise_covariance(true));
            let policy = policy.for_sensor(&s, &AssociationOptions::default());
            let cov = Matrix2::identity() * 1e-4;
            let landmarks = [
                (0, Vector2::new(5.0, 0.0), cov, Track::first_sighting()),
                (1, Vector2::new(10.0, 0.1), cov, Track::first_sighting()),
            ];
            frontend.unseen_in_view(
                &policy,
                &Pose2::default(),
                &Matrix3::zeros(),
                landmarks,
                |id| id == 0,
            )
        };
        assert!(unseen(0.2).is_empty());
        let missed = unseen(0.0);
        assert_eq!(missed.len(), 1);
        assert_eq!(missed[0].0, 1);
    }
}

/// The spatial index against a brute-force scan: after random inserts, moves and removals
/// a query returns, sorted and once each, exactly the ids whose cell the disc's bounding
/// box overlaps (so every id within the radius), and a clone taken earlier is untouched by
/// the later edits (each particle owns one).
#[test]
fn grid_queries_match_a_brute_force_scan_and_clones_are_independent() {
    use ramf_core::spatial::Grid;
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cell = 2.5;
    let cell_of = |p: &Vector2<f64>| ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
    let mut grid = Grid::new(cell);
    let mut truth: std::collections::BTreeMap<usize, Vector2<f64>> = Default::default();
    let mut snapshot = None;
    for step in 0..3_000 {
        let id = rng.random_range(0..60);
        match rng.random_range(0..4) {
            0 => {
                grid.remove(id);
                truth.remove(&id);
            }
            _ => {
                let p = Vector2::new(rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0));
                grid.insert(id, &p);
                truth.insert(id, p);
            }
        }
        if step == 1_500 {
            snapshot = Some((grid.clone(), truth.clone()));
        }
        let centre = Vector2::new(rng.random_range(-25.0..25.0), rng.random_range(-25.0..25.0));
        let radius = rng.random_range(0.0..30.0);
        let (lo, hi) = (
            cell_of(&(centre - Vector2::repeat(radius))),
            cell_of(&(centre + Vector2::repeat(radius))),
        );
        let expected: Vec<usize> = truth
            .iter()
            .filter(|(_, p)| {
                let c = cell_of(p);
                (lo.0..=hi.0).contains(&c.0) && (lo.1..=hi.1).contains(&c.1)
            })
            .map(|(&id, _)| id)
            .collect();
        assert_eq!(grid.near(&centre, radius), expected, "step {step}");
        assert!(truth
            .iter()
            .filter(|(_, p)| (*p - centre).norm() <= radius)
            .all(|(id, _)| expected.contains(id)));
        assert_eq!(grid.len(), truth.len());
    }
    let (old, old_truth) = snapshot.expect("taken mid-run");
    let everything: Vec<usize> = old_truth.keys().copied().collect();
    assert_eq!(old.near(&Vector2::zeros(), 1e3), everything);
}
