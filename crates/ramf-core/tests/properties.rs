//! Property tests: the core updates on random valid inputs never produce NaN, keep
//! covariances symmetric positive definite and never larger than before, and normalize
//! weights.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2, Vector3};
use proptest::prelude::*;
use ramf_core::filters::fusion::{fuse, rigidity, PairMeasurement};
use ramf_core::filters::kalman::{ekf_update, unscented_update};
use ramf_core::filters::particles::normalize;
use ramf_core::geometry::Pose2;
use ramf_core::models::{MotionModel, Odometry, PaperStep, Unicycle};
use ramf_core::unscented::{SigmaPoints, UnscentedParameters};
use std::f64::consts::PI;

fn spd(n: usize, entries: &[f64], ridge: f64) -> DMatrix<f64> {
    let a = DMatrix::from_fn(n, n, |i, j| entries[(i * n + j) % entries.len()]);
    &a * a.transpose() + DMatrix::identity(n, n) * ridge
}

fn shrinks(before: &DMatrix<f64>, after: &DMatrix<f64>) -> bool {
    let scale = before.amax().max(1.0);
    let d = before - after;
    let eig = nalgebra::SymmetricEigen::new(0.5 * (&d + d.transpose())).eigenvalues;
    eig.iter().all(|&l| l >= -1e-9 * scale)
}

fn pd(p: &DMatrix<f64>) -> bool {
    (p - p.transpose()).amax() <= 1e-9 * p.amax().max(1.0) && p.clone().cholesky().is_some()
}

/// The numerical rank of the rigidity matrix (rows (F_a - F_b)ᵀ/d at a, the negative at
/// b): the independent oracle of the pebble game.
fn numerical_rigidity_rank(points: &[Vector2<f64>], pairs: &[PairMeasurement]) -> usize {
    let mut r = DMatrix::zeros(pairs.len().max(1), 2 * points.len());
    for (row, p) in pairs.iter().enumerate() {
        let u = (points[p.a] - points[p.b]).normalize();
        r[(row, 2 * p.a)] = u[0];
        r[(row, 2 * p.a + 1)] = u[1];
        r[(row, 2 * p.b)] = -u[0];
        r[(row, 2 * p.b + 1)] = -u[1];
    }
    r.svd(false, false).rank(1e-9)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn the_pebble_game_finds_the_rank_of_the_rigidity_matrix(
        coords in prop::collection::vec(-10.0f64..10.0, 24),
        edges in prop::collection::vec((0usize..12, 0usize..12), 0..40),
        k in 2usize..12,
    ) {
        // Random (generic) positions: the generic rank is the numerical rank.
        let points: Vec<Vector2<f64>> = (0..k).map(|i| Vector2::new(coords[2 * i], coords[2 * i + 1])).collect();
        let pairs: Vec<PairMeasurement> = edges
            .iter()
            .map(|&(a, b)| (a % k, b % k))
            .filter(|(a, b)| a != b)
            .map(|(a, b)| PairMeasurement { a, b, distance: 1.0, var: 1.0 })
            .collect();
        prop_assert_eq!(rigidity(k, &pairs).rank, numerical_rigidity_rank(&points, &pairs));
    }

    #[test]
    fn kalman_updates_keep_covariances_pd_and_shrinking(
        entries in prop::collection::vec(-2.0f64..2.0, 49),
        h in prop::collection::vec(-3.0f64..3.0, 10),
        nu in prop::collection::vec(-50.0f64..50.0, 2),
        r_diag in prop::collection::vec(0.01f64..4.0, 2),
        ridge in 0.01f64..1.0,
    ) {
        let n = 7;
        let p = spd(n, &entries, ridge);
        let x = DVector::from_fn(n, |i, _| i as f64);
        let cols = [0usize, 2, 3, 5, 6];
        let h = DMatrix::from_row_slice(2, 5, &h);
        let r = DMatrix::from_diagonal(&DVector::from_vec(r_diag));
        let nu = DVector::from_vec(nu);
        let (mut xe, mut pe) = (x.clone(), p.clone());
        ekf_update(&mut xe, &mut pe, &cols, &h, &nu, &r, &[]).unwrap();
        prop_assert!(xe.iter().all(|v| v.is_finite()));
        prop_assert!(pd(&pe) && shrinks(&p, &pe));
        let params = UnscentedParameters { alpha: 1.0, beta: 2.0, kappa: 0.0 };
        let z = &h * DVector::from_iterator(5, cols.iter().map(|&c| x[c])) + &nu;
        let (mut xu, mut pu) = (x.clone(), p.clone());
        unscented_update(&params, &mut xu, &mut pu, &cols, &[], |a| &h * a, &z, &[], &r, &[]).unwrap();
        prop_assert!(xu.iter().all(|v| v.is_finite()));
        prop_assert!(pd(&pu) && shrinks(&p, &pu));
    }

    #[test]
    fn sigma_points_reproduce_any_gaussian(
        entries in prop::collection::vec(-3.0f64..3.0, 16),
        mean in prop::collection::vec(-100.0f64..100.0, 4),
        alpha in 0.1f64..1.0,
        ridge in 1e-3f64..1.0,
    ) {
        let p = spd(4, &entries, ridge);
        let m = DVector::from_vec(mean);
        let sp = SigmaPoints::new(&UnscentedParameters { alpha, beta: 2.0, kappa: 0.0 }, &m, &p).unwrap();
        let mu: DVector<f64> = sp.points.iter().zip(&sp.weights_mean).map(|(x, w)| *w * x).sum();
        let cov: DMatrix<f64> = sp.points.iter().zip(&sp.weights_mean).map(|(x, w)| *w * (x - &m) * (x - &m).transpose()).sum();
        let tol = 1e-9 * (1.0 + p.amax() + m.amax()) / (alpha * alpha);
        prop_assert!((mu - &m).amax() < tol);
        prop_assert!((cov - &p).amax() < tol);
    }

    #[test]
    fn weights_normalize(logs in prop::collection::vec(prop_oneof![-1e3f64..0.0, Just(f64::NEG_INFINITY)], 1..300)) {
        let (w, ess) = normalize(&logs);
        prop_assert!(w.iter().all(|x| x.is_finite() && *x >= 0.0));
        prop_assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        prop_assert!(ess >= 1.0 - 1e-9 && ess <= logs.len() as f64 + 1e-9);
    }

    #[test]
    fn fusion_never_grows_covariances(
        coords in prop::collection::vec(-50.0f64..50.0, 10),
        sigmas in prop::collection::vec(0.05f64..3.0, 5),
        noise in prop::collection::vec(-1.0f64..1.0, 10),
    ) {
        let means: Vec<Vector2<f64>> = (0..5).map(|i| Vector2::new(coords[2 * i] + 100.0 * i as f64, coords[2 * i + 1])).collect();
        let covs: Vec<Matrix2<f64>> = sigmas.iter().map(|s| Matrix2::<f64>::identity() * (s * s)).collect();
        let mut pairs = Vec::new();
        for a in 0..5 {
            for b in a + 1..5 {
                pairs.push(PairMeasurement { a, b, distance: (means[a] - means[b]).norm() + noise[pairs.len()], var: 0.04 });
            }
        }
        let fused = fuse(&UnscentedParameters { alpha: 1e-3, beta: 2.0, kappa: 0.0 }, &means, &covs, &pairs, None).unwrap();
        for (before, after) in covs.iter().zip(&fused.covs) {
            let (b, a) = (DMatrix::from_column_slice(2, 2, before.as_slice()), DMatrix::from_column_slice(2, 2, after.as_slice()));
            prop_assert!(pd(&a) && shrinks(&b, &a));
        }
        prop_assert!(fused.means.iter().all(|m| m.iter().all(|v| v.is_finite())));
    }

    #[test]
    fn motion_models_keep_poses_finite_and_wrapped(
        x in -1e3f64..1e3, y in -1e3f64..1e3, theta in -10.0f64..10.0,
        u0 in -5.0f64..5.0, u1 in -3.0f64..3.0, dt in 1e-3f64..2.0,
    ) {
        let pose = Pose2::new(x, y, theta);
        for m in [
            MotionModel::PaperStep(PaperStep::new(0.1, 0.1).unwrap()),
            MotionModel::Unicycle(Unicycle::new(0.1, 0.1).unwrap()),
            MotionModel::Odometry(Odometry::new(0.1, 0.1).unwrap()),
        ] {
            let next = m.apply(&pose, &Vector3::new(u0, u1, dt));
            prop_assert!(next.x.is_finite() && next.y.is_finite());
            prop_assert!(next.theta > -PI && next.theta <= PI);
        }
    }
}
