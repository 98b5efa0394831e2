//! RAMF's parts against independent references: the UGPF against a UKF on a near-linear
//! problem, the relative map against the scalar Kalman filter's closed form, the fusion
//! against its dense reference and against geometry.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2, Vector3};
use ramf_core::filters::fusion::{fuse, fuse_dense, rigidity, PairMeasurement};
use ramf_core::filters::kalman::unscented_update;
use ramf_core::filters::rmf::{scan_distance, RelativeMap};
use ramf_core::filters::ugpf::{PoseUpdate, Prediction, Sighting, Ugpf, UgpfOptions};
use ramf_core::filters::Paired;
use ramf_core::geometry::Pose2;
use ramf_core::models::{MotionModel, PaperStep, RangeBearing};
use ramf_core::random::{generator, Stream};
use ramf_core::unscented::{unscented_transform, Angles, SigmaPoints, UnscentedParameters};
use rand::Rng;
use rand_distr::StandardNormal;

const UT: UnscentedParameters = UnscentedParameters {
    alpha: 1.0,
    beta: 2.0,
    kappa: 0.0,
};

/// The reference: a plain UKF on the pose alone, with the known map.
fn ukf_step(
    motion: &MotionModel,
    sensor: &RangeBearing,
    r: &Matrix2<f64>,
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    u: &Vector3<f64>,
    zs: &[(Vector2<f64>, Vector2<f64>)],
) {
    let mut a = DVector::zeros(6);
    a.rows_mut(0, 3).copy_from(mean);
    let mut p = DMatrix::zeros(6, 6);
    p.view_mut((0, 0), (3, 3)).copy_from(cov);
    p.view_mut((3, 3), (3, 3))
        .copy_from(&motion.control_covariance());
    let sp = SigmaPoints::new_semidefinite(&UT, &a, &p).unwrap();
    let t = unscented_transform(
        &sp,
        |a| {
            let x = motion.apply(
                &Pose2::new(a[0], a[1], a[2]),
                &(u + Vector3::new(a[3], a[4], a[5])),
            );
            DVector::from_column_slice(x.to_vector().as_slice())
        },
        &Angles(&[2]),
        &Angles(&[2]),
    );
    *mean = t.mean;
    *cov = t.cov;
    let rd = DMatrix::from_column_slice(2, 2, r.as_slice());
    for (z, f) in zs {
        let h = |x: &DVector<f64>| {
            DVector::from_column_slice(sensor.expected(&Pose2::new(x[0], x[1], x[2]), f).as_slice())
        };
        let zd = DVector::from_column_slice(z.as_slice());
        unscented_update(&UT, mean, cov, &[0, 1, 2], &[2], h, &zd, &[1], &rd, &[2]).unwrap();
    }
}

#[test]
fn ugpf_agrees_with_the_ukf_on_a_near_linear_problem() {
    // Low noise, landmarks far away relative to the pose uncertainty: both filters are then
    // near-exact, and the UGPF's moments differ from the UKF's by Monte-Carlo error only,
    // σ_MC = √(P_ii / N) for the mean with N particles; 5σ bounds. Covariance entries:
    // relative σ_MC ≈ √(2/N).
    let motion = MotionModel::PaperStep(PaperStep::new(0.05, 0.2f64.to_radians()).unwrap());
    let sensor = RangeBearing::new(
        100.0,
        0.0,
        std::f64::consts::TAU,
        0.0,
        0.1,
        0.2f64.to_radians(),
        Pose2::default(),
    )
    .unwrap();
    let r = sensor.noise_covariance(false);
    let landmarks = [
        Vector2::new(30.0, 5.0),
        Vector2::new(-10.0, 40.0),
        Vector2::new(20.0, -35.0),
    ];
    let n = 20_000;
    let options = UgpfOptions {
        particles: n,
        prediction: Prediction::Retained,
        redraw_below: Some(0.5),
        covariance_floor: 1e-12,
        unscented: UT,
        pose_update: PoseUpdate::Bayes,
    };
    let x0 = Pose2::new(0.0, 0.0, 0.3);
    let mut ugpf = Ugpf::new(options, 11, x0);
    let mut mean = DVector::from_column_slice(x0.to_vector().as_slice());
    let mut cov = DMatrix::identity(3, 3) * 1e-12;
    let mut truth = x0;
    let mut rng = generator(5, Stream::Sensor);
    let u = Vector3::new(1.0, 0.05, 0.0);
    for _ in 0..5 {
        truth = motion.apply(&truth, &u);
        let zs: Vec<(Vector2<f64>, Vector2<f64>)> = landmarks
            .iter()
            .map(|f| {
                let z = sensor.expected(&truth, f);
                let noise = Vector2::new(
                    0.1 * rng.sample::<f64, _>(StandardNormal),
                    0.2f64.to_radians() * rng.sample::<f64, _>(StandardNormal),
                );
                (z + noise, *f)
            })
            .collect();
        ugpf.predict(&motion, &u).unwrap();
        let sightings: Vec<Sighting> = zs
            .iter()
            .map(|(z, f)| Sighting {
                z: *z,
                landmark: *f,
                landmark_cov: Matrix2::zeros(),
                noise: r,
            })
            .collect();
        ugpf.update(&sensor, &sightings).unwrap();
        ukf_step(&motion, &sensor, &r, &mut mean, &mut cov, &u, &zs);
    }
    let (m, p) = ugpf.belief();
    let d = m.residual(&Pose2::new(mean[0], mean[1], mean[2]));
    for i in 0..3 {
        let sigma_mc = (cov[(i, i)] / n as f64).sqrt();
        assert!(
            d[i].abs() < 5.0 * sigma_mc,
            "mean[{i}] off by {} (σ_MC {sigma_mc})",
            d[i]
        );
        let rel = (p[(i, i)] - cov[(i, i)]).abs() / cov[(i, i)];
        assert!(
            rel < 5.0 * (2.0 / n as f64).sqrt() + 0.01,
            "var[{i}] rel. off by {rel}"
        );
    }
}

#[test]
fn relative_map_is_the_scalar_kalman_filter() {
    // n readings of one pair: d̂ = Σ (d_k/σ_k²) / Σ (1/σ_k²), P = 1 / Σ (1/σ_k²); with equal
    // σ, P = σ²/n. The estimate lies within 5√P of the truth.
    let r = Matrix2::new(0.2f64.powi(2), 0.0, 0.0, 1f64.to_radians().powi(2));
    let (f1, f2) = (Vector2::new(10.0, 3.0), Vector2::new(-4.0, 12.0));
    let sensor = sensor_360(50.0);
    let mut rng = generator(3, Stream::Sensor);
    let mut rmf = RelativeMap::default();
    let (mut info, mut weighted) = (0.0, 0.0);
    for k in 0..400 {
        let x = Pose2::new(0.01 * k as f64, -0.02 * k as f64, 0.001 * k as f64);
        let noisy = |f: &Vector2<f64>, rng: &mut rand_chacha::ChaCha8Rng| {
            sensor.expected(&x, f)
                + Vector2::new(
                    0.2 * rng.sample::<f64, _>(StandardNormal),
                    1f64.to_radians() * rng.sample::<f64, _>(StandardNormal),
                )
        };
        let (z1, z2) = (noisy(&f1, &mut rng), noisy(&f2, &mut rng));
        let (d, var) = scan_distance((&z1, &r), (&z2, &r));
        info += 1.0 / var;
        weighted += d / var;
        rmf.observe(&[paired(3, z1, r), paired(8, z2, r)], &Pose2::default());
    }
    let pair = rmf.pairs[&(3, 8)];
    assert_eq!(pair.count, 400);
    assert!((pair.var - 1.0 / info).abs() < 1e-12 * pair.var.max(1e-12) + 1e-15);
    assert!((pair.mean - weighted / info).abs() < 1e-9);
    assert!((pair.mean - (f1 - f2).norm()).abs() < 5.0 * pair.var.sqrt());
}

#[test]
fn scan_distance_variance_matches_monte_carlo() {
    // The first-order σ² of d against the sample variance of 100 000 noisy readings:
    // the sample variance's relative σ is √(2/n) ≈ 0.45%; 3% leaves room for the
    // linearization (σ_b r / d ≈ 2%, its effect second order).
    let r = Matrix2::new(0.2f64.powi(2), 0.0, 0.0, 1f64.to_radians().powi(2));
    let (zm, zn) = (Vector2::new(15.0, 0.4), Vector2::new(8.0, -1.2));
    let (d0, var) = scan_distance((&zm, &r), (&zn, &r));
    let mut rng = generator(1, Stream::Sensor);
    let n = 100_000;
    let ds: Vec<f64> = (0..n)
        .map(|_| {
            let e = |z: &Vector2<f64>, rng: &mut rand_chacha::ChaCha8Rng| {
                z + Vector2::new(
                    0.2 * rng.sample::<f64, _>(StandardNormal),
                    1f64.to_radians() * rng.sample::<f64, _>(StandardNormal),
                )
            };
            scan_distance((&e(&zm, &mut rng), &r), (&e(&zn, &mut rng), &r)).0
        })
        .collect();
    let mean = ds.iter().sum::<f64>() / n as f64;
    let sample = ds.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
    assert!((sample / var - 1.0).abs() < 0.03, "{sample} vs {var}");
    assert!((mean - d0).abs() < 0.01);
}

fn grid(k: usize, spacing: f64) -> Vec<Vector2<f64>> {
    (0..k * k)
        .map(|i| Vector2::new(spacing * (i % k) as f64, spacing * (i / k) as f64))
        .collect()
}

fn all_pairs(truth: &[Vector2<f64>], var: f64) -> Vec<PairMeasurement> {
    let mut pairs = Vec::new();
    for a in 0..truth.len() {
        for b in a + 1..truth.len() {
            pairs.push(PairMeasurement {
                a,
                b,
                distance: (truth[a] - truth[b]).norm(),
                var,
            });
        }
    }
    pairs
}

fn aligned_rmse(est: &[Vector2<f64>], truth: &[Vector2<f64>]) -> f64 {
    // Least-squares rigid alignment in closed form (2D Procrustes).
    let n = est.len() as f64;
    let (me, mt) = (
        est.iter().sum::<Vector2<f64>>() / n,
        truth.iter().sum::<Vector2<f64>>() / n,
    );
    let (mut s_cos, mut s_sin) = (0.0, 0.0);
    for (e, t) in est.iter().zip(truth) {
        let (a, b) = (e - me, t - mt);
        s_cos += a.dot(&b);
        s_sin += a[0] * b[1] - a[1] * b[0];
    }
    let angle = s_sin.atan2(s_cos);
    let rot = ramf_core::geometry::rotation(angle);
    (est.iter()
        .zip(truth)
        .map(|(e, t)| (rot * (e - me) + mt - t).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt()
}

#[test]
fn fusion_straightens_a_distorted_map() {
    // A 4 × 4 grid, 10 m apart, scaled by 1.05 and sheared by 0.05, each landmark with
    // σ = 1 m; exact distances (σ = 1 mm) over the complete, rigid pair graph. One fusion
    // is one Gauss-Newton step on the distances, whose error is quadratic in the
    // distortion (≈ (0.05)² of 30 m): the aligned error must fall to under 10% of before.
    let truth = grid(4, 10.0);
    let distorted: Vec<Vector2<f64>> = truth
        .iter()
        .map(|p| Vector2::new(1.05 * p[0] + 0.05 * p[1], 1.05 * p[1]))
        .collect();
    let covs = vec![Matrix2::identity(); truth.len()];
    let pairs = all_pairs(&truth, 1e-6);
    assert!(rigidity(truth.len(), &pairs).rigid());
    let params = UnscentedParameters {
        alpha: 1e-3,
        beta: 2.0,
        kappa: 0.0,
    };
    let fused = fuse(&params, &distorted, &covs, &pairs, None).unwrap();
    let before = aligned_rmse(&distorted, &truth);
    let after = aligned_rmse(&fused.means, &truth);
    assert!(after < 0.1 * before, "aligned RMSE {before} -> {after}");
    for (c0, c1) in covs.iter().zip(&fused.covs) {
        let shrink = (c0 - c1).symmetric_eigenvalues();
        assert!(
            shrink.iter().all(|&l| l >= -1e-12),
            "covariance grew: {shrink}"
        );
        assert!(c1.cholesky().is_some() && (c1 - c1.transpose()).amax() < 1e-15);
    }
}

#[test]
fn fusion_leaves_a_true_map_in_place() {
    // True means, noise-free distances: the only pull is the UT's second-order mean shift
    // E‖F_a - F_b‖ - ‖F̂_a - F̂_b‖ ≈ σ²/(2d) ≈ 5e-6 m here (σ = 1 cm, d ≥ 10 m); allow 1e-4.
    let truth = grid(3, 10.0);
    let covs = vec![Matrix2::identity() * 1e-4; truth.len()];
    let pairs = all_pairs(&truth, 1e-10);
    let params = UnscentedParameters {
        alpha: 1e-3,
        beta: 2.0,
        kappa: 0.0,
    };
    let fused = fuse(&params, &truth, &covs, &pairs, None).unwrap();
    for (a, b) in fused.means.iter().zip(&truth) {
        assert!((a - b).norm() < 1e-4, "moved by {}", (a - b).norm());
    }
}

#[test]
fn sparse_fusion_equals_dense_fusion() {
    let mut rng = generator(21, Stream::Estimator);
    let k = 7;
    let means: Vec<Vector2<f64>> = (0..k)
        .map(|_| Vector2::new(rng.random::<f64>() * 40.0, rng.random::<f64>() * 40.0))
        .collect();
    let covs: Vec<Matrix2<f64>> = (0..k)
        .map(|_| {
            let a = Matrix2::new(
                rng.random::<f64>(),
                rng.random::<f64>(),
                rng.random::<f64>(),
                rng.random::<f64>(),
            );
            a * a.transpose() + Matrix2::identity() * 0.05
        })
        .collect();
    let mut pairs: Vec<PairMeasurement> = Vec::new();
    for p in all_pairs(&means, 0.01) {
        if rng.random::<f64>() < 0.6 {
            let noise: f64 = rng.sample(StandardNormal);
            pairs.push(PairMeasurement {
                distance: p.distance + 0.3 * noise,
                ..p
            });
        }
    }
    let mut with_outlier = pairs.clone();
    with_outlier[0].distance += 5.0; // a 50σ outlier for the gate to catch
                                     // The dense form is eq. 17 as written: with α = 1e-3 its W₀⁽ᶜ⁾ m mᵀ ≈ -1e6 m mᵀ cancels
                                     // against the other points' +1e6 m mᵀ, costing it ~6 digits, so it is compared at 1e-6
                                     // there and at 1e-9 where the weights are O(1).
    for (params, tol) in [
        (
            UnscentedParameters {
                alpha: 0.5,
                beta: 2.0,
                kappa: 1.0,
            },
            1e-9,
        ),
        (
            UnscentedParameters {
                alpha: 1.0,
                beta: 2.0,
                kappa: 0.0,
            },
            1e-9,
        ),
        (
            UnscentedParameters {
                alpha: 1e-3,
                beta: 2.0,
                kappa: 0.0,
            },
            1e-6,
        ),
    ] {
        for (pairs, gate) in [
            (&pairs, None),
            (&pairs, Some(3.0)),
            (&with_outlier, Some(3.0)),
        ] {
            let (dense, full) = fuse_dense(&params, &means, &covs, pairs, gate).unwrap();
            let sparse = fuse(&params, &means, &covs, pairs, gate).unwrap();
            assert_eq!(sparse.used, dense.used);
            for l in 0..k {
                let (dm, dc) = (
                    (sparse.means[l] - dense.means[l]).amax(),
                    (sparse.covs[l] - dense.covs[l]).amax(),
                );
                assert!(
                    dm < tol && dc < tol,
                    "α {} {gate:?} landmark {l}: mean {dm:e}, cov {dc:e}",
                    params.alpha
                );
            }
            // The dense result is a symmetric PD joint covariance.
            assert!((&full - full.transpose()).amax() < 1e-12);
            assert!(full.clone().cholesky().is_some());
        }
    }
    let gated = fuse(
        &UnscentedParameters {
            alpha: 1e-3,
            beta: 2.0,
            kappa: 0.0,
        },
        &means,
        &covs,
        &with_outlier,
        Some(3.0),
    )
    .unwrap();
    assert!(gated.gated >= 1);
}

#[test]
fn rigidity_of_simple_graphs() {
    let square = [
        Vector2::new(0.0, 0.0),
        Vector2::new(1.0, 0.0),
        Vector2::new(1.0, 1.0),
        Vector2::new(0.0, 1.0),
    ];
    let cycle: Vec<PairMeasurement> = (0..4)
        .map(|i| PairMeasurement {
            a: i,
            b: (i + 1) % 4,
            distance: 1.0,
            var: 1.0,
        })
        .collect();
    let r = rigidity(square.len(), &cycle);
    assert_eq!((r.rank, r.needed, r.rigid()), (4, 5, false));
    let mut braced = cycle.clone();
    braced.push(PairMeasurement {
        a: 0,
        b: 2,
        distance: 2f64.sqrt(),
        var: 1.0,
    });
    assert!(rigidity(square.len(), &braced).rigid());
}

#[test]
fn sparse_fusion_equals_dense_fusion_on_a_map_with_local_pairs() {
    // A 8 × 5 grid at 20 m with the pairs a 25 m sensor sees together (neighbours and
    // diagonals): the Woodbury core is then sparse, not the whole matrix.
    let mut rng = generator(5, Stream::Estimator);
    let means: Vec<Vector2<f64>> = (0..40)
        .map(|i| {
            let jitter = Vector2::new(rng.random::<f64>(), rng.random::<f64>());
            Vector2::new(20.0 * (i % 8) as f64, 20.0 * (i / 8) as f64) + jitter
        })
        .collect();
    let covs: Vec<Matrix2<f64>> = (0..40)
        .map(|i| Matrix2::new(0.3, 0.05, 0.05, 0.2) * (1.0 + 0.1 * (i % 5) as f64))
        .collect();
    let pairs: Vec<PairMeasurement> = all_pairs(&means, 0.04)
        .into_iter()
        .filter(|p| p.distance < 30.0)
        .map(|p| PairMeasurement {
            distance: p.distance + 0.2 * rng.sample::<f64, _>(StandardNormal),
            ..p
        })
        .collect();
    let params = UnscentedParameters {
        alpha: 1.0,
        beta: 2.0,
        kappa: 0.0,
    };
    let (dense, _) = fuse_dense(&params, &means, &covs, &pairs, None).unwrap();
    let sparse = fuse(&params, &means, &covs, &pairs, None).unwrap();
    for l in 0..40 {
        assert!((sparse.means[l] - dense.means[l]).amax() < 1e-9, "mean {l}");
        assert!((sparse.covs[l] - dense.covs[l]).amax() < 1e-9, "cov {l}");
    }
}

#[test]
fn the_relative_map_keeps_the_newest_scans_of_each_landmark() {
    let r = Matrix2::new(0.01, 0.0, 0.0, 1e-4);
    let z = |d: f64| Vector2::new(5.0 + d, 0.1 * d);
    let mut map = RelativeMap::new(3);
    // One early scan is the only one of landmarks 5 and 6; then 1,000 of 0-1 and 1-2.
    map.observe(
        &[paired(5, z(0.0), r), paired(6, z(1.0), r)],
        &Pose2::default(),
    );
    for k in 0..1000 {
        let pair = if k % 2 == 0 { [0, 1] } else { [1, 2] };
        map.observe(
            &[paired(pair[0], z(0.0), r), paired(pair[1], z(2.0), r)],
            &Pose2::default(),
        );
    }
    let readings: usize = map.scans.iter().map(Vec::len).sum();
    // Pruning runs when the readings double (from 64): at most 128 remain, not 2,002.
    assert!(readings <= 128, "{readings} readings kept");
    assert!(map.scans.iter().any(|s| s.iter().any(|p| p.landmark == 5)));
    let newest = map.scans.last().unwrap();
    assert_eq!((newest[0].landmark, newest[1].landmark), (1, 2));
    for id in [0, 1, 2] {
        let n = map
            .scans
            .iter()
            .filter(|s| s.iter().any(|p| p.landmark == id))
            .count();
        assert!(n >= 3, "landmark {id}: {n} scans");
    }
    // The distances are kept in full either way.
    assert_eq!(map.pairs[&(0, 1)].count, 500);
}

/// Reading z of landmark `landmark` with noise r.
fn paired(landmark: usize, z: Vector2<f64>, noise: Matrix2<f64>) -> Paired {
    Paired { landmark, z, noise }
}

/// A 360° sensor with σ_r = 0.2 m, σ_b = 1°.
fn sensor_360(max_range: f64) -> RangeBearing {
    RangeBearing::new(
        max_range,
        0.0,
        std::f64::consts::TAU,
        0.0,
        0.2,
        1f64.to_radians(),
        Pose2::default(),
    )
    .unwrap()
}

/// A draw of that sensor's noise.
fn reading_noise(rng: &mut impl Rng) -> Vector2<f64> {
    Vector2::new(
        0.2 * rng.sample::<f64, _>(StandardNormal),
        1f64.to_radians() * rng.sample::<f64, _>(StandardNormal),
    )
}

/// The 99.9% quantile of the mean of n χ²_k draws: χ²_{kn}(0.999) / n.
fn mean_chi2_bound(k: usize, n: usize) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    ChiSquared::new((k * n) as f64).unwrap().inverse_cdf(0.999) / n as f64
}

#[test]
fn covariance_intersection_keeps_a_landmark_consistent_under_the_pose_correlation() {
    // The literal map's fault (RAMF.md §9): a landmark placed from a pose carries that
    // pose's error, and re-sighting it from the same pose belief cancels the error in the
    // innovation, so the independent update shrinks P_j while the error stays. Each trial:
    // the pose estimate's error e_x ~ N(0, P); the landmark placed from the estimate; then
    // 20 sightings from the same true pose (no pose update in between). The landmark's
    // NEES, averaged over the trials, must stay within the χ²₂ bound of a consistent
    // estimate (99.9% quantile of the mean of n χ²₂ draws: χ²_{2n}(0.999)/n) with split
    // covariance intersection, and exceed it under the independent update.
    use ramf_core::filters::amf::{AbsoluteMap, MapUpdate};
    let (sensor, r) = (sensor_360(30.0), sensor_360(30.0).noise_covariance(false));
    let p_x = nalgebra::Matrix3::from_diagonal(&Vector3::new(0.5, 0.5, 3f64.to_radians().powi(2)));
    let chol = p_x.cholesky().unwrap().l();
    let (truth, landmark) = (Pose2::new(0.0, 0.0, 0.0), Vector2::new(12.0, 5.0));
    let trials = 500;
    let bound = mean_chi2_bound(2, trials);
    let mut rng = generator(3, Stream::Sensor);
    let mut nees = |rule: MapUpdate| {
        let mut total = 0.0;
        for _ in 0..trials {
            let e: Vector3<f64> = chol * Vector3::from_fn(|_, _| rng.sample(StandardNormal));
            let x_hat = truth.plus(&e);
            let reading = |rng: &mut rand_chacha::ChaCha8Rng| {
                sensor.expected(&truth, &landmark) + reading_noise(rng)
            };
            let mut map = AbsoluteMap::new(10.0, rule, Some(20), Pose2::new(0.0, 0.0, 0.0));
            let id = map
                .initialize(&UT, &sensor, &x_hat, &p_x, &reading(&mut rng), &r, 0)
                .unwrap();
            for step in 1..=20 {
                let z = reading(&mut rng);
                map.update(&UT, &sensor, &x_hat, &p_x, id, &z, &r, step)
                    .unwrap();
            }
            let lm = &map.landmarks[&id];
            let d = lm.mean - landmark;
            total += (d.transpose() * lm.cov.try_inverse().unwrap() * d)[0];
        }
        total / trials as f64
    };
    let independent = nees(MapUpdate::Independent);
    let intersection = nees(MapUpdate::Intersection);
    assert!(
        intersection <= bound,
        "intersection: mean NEES {intersection} > {bound}"
    );
    assert!(
        independent > bound,
        "independent: mean NEES {independent} ≤ {bound}"
    );
}

#[test]
fn covariance_intersection_keeps_the_pose_consistent_under_the_map_correlation() {
    // The pose's side of the same fault: two landmarks placed from the pose estimate carry
    // its error, and re-sighting them (10 scans, no motion) tells the UGPF nothing about
    // that error, while the Bayes update, taking them as independent of the pose, shrinks
    // P. The pose NEES averaged over the trials must stay within the χ²₃ bound (99.9%
    // quantile of the mean of n χ²₃ draws) with the intersection and exceed it with Bayes.
    let (sensor, r) = (sensor_360(30.0), sensor_360(30.0).noise_covariance(false));
    let p_x = nalgebra::Matrix3::from_diagonal(&Vector3::new(0.3, 0.3, 2f64.to_radians().powi(2)));
    let chol = p_x.cholesky().unwrap().l();
    let truth = Pose2::new(0.0, 0.0, 0.0);
    let landmarks = [Vector2::new(12.0, 5.0), Vector2::new(-4.0, 10.0)];
    let trials = 200;
    let bound = mean_chi2_bound(3, trials);
    let mut rng = generator(4, Stream::Sensor);
    let mut nees = |pose_update: PoseUpdate| {
        let mut total = 0.0;
        for trial in 0..trials {
            let e: Vector3<f64> = chol * Vector3::from_fn(|_, _| rng.sample(StandardNormal));
            let x_hat = truth.plus(&e);
            let options = UgpfOptions {
                particles: 3000, // few enough particles understate P (500: NEES 3.4)
                prediction: Prediction::Retained,
                redraw_below: None,
                covariance_floor: 1e-12,
                unscented: UT,
                pose_update,
            };
            let mut ugpf = Ugpf::new(options, trial as u64, x_hat);
            ugpf.set_belief(x_hat, p_x).unwrap();
            // Each landmark as its first sighting from the estimate placed it: f̂ = g(x̂, z),
            // P_f = G_x P G_xᵀ + G_z R G_zᵀ.
            let placed: Vec<(Vector2<f64>, Matrix2<f64>)> = landmarks
                .iter()
                .map(|f| {
                    let z = sensor.expected(&truth, f);
                    let (g_x, g_z) = sensor.inverse_jacobians(&x_hat, &z);
                    let cov = g_x * p_x * g_x.transpose() + g_z * r * g_z.transpose();
                    (sensor.inverse(&x_hat, &z), cov)
                })
                .collect();
            for _ in 0..10 {
                let sightings: Vec<Sighting> = landmarks
                    .iter()
                    .zip(&placed)
                    .map(|(f, (mean, cov))| Sighting {
                        z: sensor.expected(&truth, f) + reading_noise(&mut rng),
                        landmark: *mean,
                        landmark_cov: *cov,
                        noise: r,
                    })
                    .collect();
                ugpf.update(&sensor, &sightings).unwrap();
            }
            let (mean, cov) = ugpf.belief();
            let d = mean.residual(&truth);
            total += (d.transpose() * cov.try_inverse().unwrap() * d)[0];
        }
        total / trials as f64
    };
    let bayes = nees(PoseUpdate::Bayes);
    let intersection = nees(PoseUpdate::Intersection);
    assert!(
        intersection <= bound,
        "intersection: mean NEES {intersection} > {bound}"
    );
    assert!(bayes > bound, "Bayes: mean NEES {bayes} ≤ {bound}");
}

#[test]
fn the_correlated_window_keeps_the_pose_and_the_landmarks_consistent() {
    // The same fault as the two tests above, removed by keeping the correlation instead of
    // bounding it (`MapUpdate::Correlated`, with either prediction): two landmarks are
    // placed from a pose estimate with error e ~ N(0, P), then the robot moves 10 noisy
    // steps and re-sights both at each. Averaged over the trials, the final pose NEES must
    // stay within the χ²₃ bound and the landmarks' within the χ²₂ bound of a consistent
    // estimate (99.9% quantile of the mean of n draws). The independent map with the same
    // pose filter exceeds the pose bound (it counts the placing pose's error again).
    use ramf_core::filters::amf::{AbsoluteMap, MapUpdate};
    let (sensor, r) = (sensor_360(40.0), sensor_360(40.0).noise_covariance(false));
    let motion = MotionModel::PaperStep(PaperStep::new(0.3, 1f64.to_radians()).unwrap());
    let u = Vector3::new(1.0, 2f64.to_radians(), 0.0);
    let p_x = nalgebra::Matrix3::from_diagonal(&Vector3::new(0.3, 0.3, 2f64.to_radians().powi(2)));
    let chol = p_x.cholesky().unwrap().l();
    let landmarks = [Vector2::new(12.0, 5.0), Vector2::new(-4.0, 10.0)];
    let trials = 200;
    let (pose_bound, landmark_bound) = (mean_chi2_bound(3, trials), mean_chi2_bound(2, 2 * trials));
    let mut rng = generator(5, Stream::Sensor);
    let mut nees = |rule: MapUpdate, prediction: Prediction| {
        let (mut pose, mut map_total) = (0.0, 0.0);
        for trial in 0..trials {
            let mut truth = Pose2::new(0.0, 0.0, 0.0);
            let x_hat = truth.plus(&(chol * Vector3::from_fn(|_, _| rng.sample(StandardNormal))));
            let options = UgpfOptions {
                particles: 1000,
                prediction,
                redraw_below: None,
                covariance_floor: 1e-12,
                unscented: UT,
                pose_update: PoseUpdate::Bayes,
            };
            let mut ugpf = Ugpf::new(options, trial as u64, x_hat);
            ugpf.set_belief(x_hat, p_x).unwrap();
            let mut map = AbsoluteMap::new(10.0, rule, Some(20), Pose2::new(0.0, 0.0, 0.0));
            let ids: Vec<usize> = landmarks
                .iter()
                .map(|f| {
                    let z = sensor.expected(&truth, f) + reading_noise(&mut rng);
                    map.initialize(&UT, &sensor, &x_hat, &p_x, &z, &r, 0)
                        .unwrap()
                })
                .collect();
            for step in 1..=10 {
                let noise = Vector3::new(
                    0.3 * rng.sample::<f64, _>(StandardNormal),
                    1f64.to_radians() * rng.sample::<f64, _>(StandardNormal),
                    0.0,
                );
                truth = motion.apply(&truth, &(u + noise));
                if rule == MapUpdate::Correlated {
                    map.predict(&motion, &u);
                }
                ugpf.predict(&motion, &u).unwrap();
                let sighted: Vec<Paired> = ids
                    .iter()
                    .zip(&landmarks)
                    .map(|(id, f)| {
                        paired(*id, sensor.expected(&truth, f) + reading_noise(&mut rng), r)
                    })
                    .collect();
                if rule == MapUpdate::Correlated {
                    map.refresh_window(step, &ids);
                    let given = map.conditional().unwrap();
                    ugpf.update_joint(&sensor, &given.sightings(&sighted).unwrap())
                        .unwrap();
                    let (x, p) = ugpf.belief();
                    map.update_window(&UT, &sensor, &given, &x, &p, &sighted, step)
                        .unwrap();
                } else {
                    let sightings: Vec<Sighting> = sighted
                        .iter()
                        .map(|s| Sighting {
                            z: s.z,
                            landmark: map.landmarks[&s.landmark].mean,
                            landmark_cov: map.landmarks[&s.landmark].cov,
                            noise: r,
                        })
                        .collect();
                    ugpf.update(&sensor, &sightings).unwrap();
                    let (x, p) = ugpf.belief();
                    for s in &sighted {
                        map.update(&UT, &sensor, &x, &p, s.landmark, &s.z, &r, step)
                            .unwrap();
                    }
                }
            }
            let (mean, cov) = ugpf.belief();
            let d = mean.residual(&truth);
            pose += (d.transpose() * cov.try_inverse().unwrap() * d)[0];
            for (id, f) in ids.iter().zip(&landmarks) {
                let lm = &map.landmarks[id];
                let d = lm.mean - f;
                map_total += (d.transpose() * lm.cov.try_inverse().unwrap() * d)[0];
            }
        }
        (pose / trials as f64, map_total / (2 * trials) as f64)
    };
    // The particles' own predicted moments too: the window regresses on its own pose belief,
    // so their Monte-Carlo error cannot break the shared error's cancellation.
    for prediction in [Prediction::Unscented, Prediction::Retained] {
        let (pose, map) = nees(MapUpdate::Correlated, prediction);
        assert!(
            pose <= pose_bound,
            "correlated, {prediction:?}: pose NEES {pose} > {pose_bound}"
        );
        assert!(
            map <= landmark_bound,
            "correlated, {prediction:?}: landmark NEES {map} > {landmark_bound}"
        );
    }
    let (independent, _) = nees(MapUpdate::Independent, Prediction::Unscented);
    assert!(
        independent > pose_bound,
        "independent: pose NEES {independent} ≤ {pose_bound}"
    );
}

/// Two landmarks seen from one uncertain pose N(x, P_x): the sensor and the readings.
struct TwoReadings {
    sensor: RangeBearing,
    p_x: nalgebra::Matrix3<f64>,
    x: Pose2,
    za: Vector2<f64>,
    zb: Vector2<f64>,
}

impl TwoReadings {
    fn new() -> Self {
        Self {
            sensor: sensor_360(30.0),
            p_x: nalgebra::Matrix3::from_diagonal(&Vector3::new(
                0.3,
                0.3,
                2f64.to_radians().powi(2),
            )),
            x: Pose2::new(1.0, 2.0, 0.3),
            za: Vector2::new(12.0, 0.4),
            zb: Vector2::new(8.0, -1.9),
        }
    }

    /// A map with the two landmarks placed at step 0, and their ids.
    fn place(
        &self,
        rule: ramf_core::filters::amf::MapUpdate,
        window_steps: Option<u64>,
    ) -> (ramf_core::filters::amf::AbsoluteMap, usize, usize) {
        let r = self.sensor.noise_covariance(false);
        let mut map = ramf_core::filters::amf::AbsoluteMap::new(10.0, rule, window_steps, self.x);
        let mut place = |z| {
            map.initialize(&UT, &self.sensor, &self.x, &self.p_x, z, &r, 0)
                .unwrap()
        };
        let (a, b) = (place(&self.za), place(&self.zb));
        (map, a, b)
    }
}

#[test]
fn landmarks_placed_from_one_pose_are_correlated_through_it() {
    // Two landmarks placed from the same uncertain pose share its error: under the
    // correlated window their cross-covariance is C_aᵀ P⁻¹ C_b (they depend on each other
    // only through the pose), which JCBB reads through `Correlations::between`; under the
    // independent rule it is zero. Checked against a Monte-Carlo estimate of Cov(f_a, f_b).
    use ramf_core::filters::amf::MapUpdate;
    let t = TwoReadings::new();
    let (map, a, b) = t.place(MapUpdate::Correlated, Some(20));
    let between = map.between(a, b);
    let chol = t.p_x.cholesky().unwrap().l();
    let mut rng = generator(6, Stream::Sensor);
    let n = 40_000;
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        let pose =
            t.x.plus(&(chol * Vector3::from_fn(|_, _| rng.sample(StandardNormal))));
        let fa = t.sensor.inverse(&pose, &(t.za + reading_noise(&mut rng)));
        let fb = t.sensor.inverse(&pose, &(t.zb + reading_noise(&mut rng)));
        samples.push((fa, fb));
    }
    let (ma, mb) = samples.iter().fold(
        (Vector2::zeros(), Vector2::zeros()),
        |(sa, sb), (fa, fb)| (sa + fa / n as f64, sb + fb / n as f64),
    );
    let empirical = samples
        .iter()
        .map(|(fa, fb)| (fa - ma) * (fb - mb).transpose())
        .sum::<Matrix2<f64>>()
        / (n - 1) as f64;
    // Monte-Carlo error of a covariance entry: about √((σ_a² σ_b² + c²) / n) ≤ 2% of the
    // larger σ² here; 5 standard errors.
    let scale = empirical.abs().max();
    assert!(
        (between - empirical).abs().max() < 0.1 * scale,
        "between {between} against {empirical}"
    );
    let (independent, a, b) = t.place(MapUpdate::Independent, Some(20));
    assert_eq!(independent.between(a, b), Matrix2::zeros());
}

#[test]
fn a_landmark_leaves_the_window_after_window_steps_unseen_unless_the_window_is_unbounded() {
    // `window_steps`: a landmark unseen for more than that many steps drops its
    // correlations (independent of the pose and of the others from then on); None keeps
    // every landmark in the window, as EKF-SLAM keeps its whole map.
    use ramf_core::filters::amf::MapUpdate;
    let t = TwoReadings::new();
    let between_after = |window_steps: Option<u64>, step: u64| {
        let (mut map, a, b) = t.place(MapUpdate::Correlated, window_steps);
        let placed = map.between(a, b);
        map.refresh_window(step, &[b]); // only b sighted again
        (placed, map.between(a, b))
    };
    let (placed, kept) = between_after(Some(20), 20);
    assert!(placed.abs().max() > 0.0, "placed from one pose: correlated");
    assert_eq!(
        kept, placed,
        "unseen for 20 steps: still in a 20-step window"
    );
    assert_eq!(
        between_after(Some(20), 21).1,
        Matrix2::zeros(),
        "unseen for 21: left"
    );
    assert_eq!(between_after(None, 10_000).1, placed, "unbounded: kept");
}
