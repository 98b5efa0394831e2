//! The scan fusion (filters::scan_fusion) against an independent dense Gauss-Newton over
//! every unknown, and on maps whose answer is known.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};
use ramf_core::filters::rmf::{Link, RelativeMap};
use ramf_core::filters::scan_fusion::{chained_fusion, fuse_scans, rigid_fit, ScanPoint};
use ramf_core::filters::Paired;
use ramf_core::geometry::Pose2;
use ramf_core::random::{generator, Stream};
use rand::Rng;
use rand_distr::StandardNormal;

/// The true landmarks, the scans, and the poses they were taken from.
type Scenario = (Vec<Vector2<f64>>, Vec<Vec<ScanPoint>>, Vec<[f64; 3]>);

/// A 5 × 4 grid at 10 m, scanned from poses along a line, each scan seeing the landmarks
/// within 20 m (every landmark is seen); points in the sensor frame with `sigma` times their noise (0 for exact
/// scans) and covariances scaled by `cov_scale`.
fn scenario(sigma: f64, cov_scale: f64, seed: u64) -> Scenario {
    let truth: Vec<Vector2<f64>> = (0..20)
        .map(|i| Vector2::new(10.0 * (i % 5) as f64, 10.0 * (i / 5) as f64))
        .collect();
    let mut rng = generator(seed, Stream::Sensor);
    let mut scans = Vec::new();
    let mut poses = Vec::new();
    for s in 0..12 {
        let pose = [3.5 * s as f64, 12.0 + (s % 3) as f64, 0.3 * s as f64 - 1.0];
        let (sn, cs) = pose[2].sin_cos();
        let mut scan = Vec::new();
        for (l, f) in truth.iter().enumerate() {
            let d = f - Vector2::new(pose[0], pose[1]);
            if d.norm() > 20.0 {
                continue;
            }
            let local = Vector2::new(cs * d.x + sn * d.y, -sn * d.x + cs * d.y);
            let cov = Matrix2::new(0.04, 0.01, 0.01, 0.09) * (1.0 + 0.1 * l as f64) * cov_scale;
            let noise = cov.cholesky().unwrap().l()
                * Vector2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
            scan.push(ScanPoint {
                landmark: l,
                point: local + sigma * noise,
                cov,
            });
        }
        scans.push(scan);
        poses.push(pose);
    }
    (truth, scans, poses)
}

/// The absolute map: the truth moved by a shear and a shift, with wide covariances.
fn prior(truth: &[Vector2<f64>]) -> (Vec<Vector2<f64>>, Vec<Matrix2<f64>>) {
    let means = truth
        .iter()
        .map(|f| Vector2::new(f.x + 0.08 * f.y + 1.0, 1.05 * f.y - 0.5))
        .collect();
    let covs = (0..truth.len())
        .map(|l| Matrix2::new(4.0, 0.5, 0.5, 3.0) * (1.0 + 0.05 * l as f64))
        .collect();
    (means, covs)
}

/// The least-squares objective's dense Gauss-Newton over [F; T]: the reference.
fn dense_reference(
    means: &[Vector2<f64>],
    covs: &[Matrix2<f64>],
    scans: &[Vec<ScanPoint>],
    start: &[[f64; 3]],
) -> (DVector<f64>, DMatrix<f64>) {
    let (k, s) = (means.len(), scans.len());
    let n = 2 * k + 3 * s;
    let mut x = DVector::zeros(n);
    for l in 0..k {
        x[2 * l] = means[l].x;
        x[2 * l + 1] = means[l].y;
    }
    for (j, p) in start.iter().enumerate() {
        for c in 0..3 {
            x[2 * k + 3 * j + c] = p[c];
        }
    }
    let mut h = DMatrix::zeros(n, n);
    for _ in 0..50 {
        h = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        for l in 0..k {
            let w = covs[l].try_inverse().unwrap();
            let e = Vector2::new(x[2 * l], x[2 * l + 1]) - means[l];
            let mut block = h.view_mut((2 * l, 2 * l), (2, 2));
            block += w;
            let ge = w * e;
            g[2 * l] += ge.x;
            g[2 * l + 1] += ge.y;
        }
        for (j, scan) in scans.iter().enumerate() {
            let o = 2 * k + 3 * j;
            let (t, phi) = (Vector2::new(x[o], x[o + 1]), x[o + 2]);
            let (sn, cs) = phi.sin_cos();
            for p in scan {
                let l = p.landmark;
                let d = Vector2::new(x[2 * l], x[2 * l + 1]) - t;
                let e = Vector2::new(cs * d.x + sn * d.y, -sn * d.x + cs * d.y) - p.point;
                // Jacobian row block over [F_l (2), t (2), φ (1)].
                let mut jac = DMatrix::zeros(2, n);
                jac[(0, 2 * l)] = cs;
                jac[(0, 2 * l + 1)] = sn;
                jac[(1, 2 * l)] = -sn;
                jac[(1, 2 * l + 1)] = cs;
                jac[(0, o)] = -cs;
                jac[(0, o + 1)] = -sn;
                jac[(1, o)] = sn;
                jac[(1, o + 1)] = -cs;
                jac[(0, o + 2)] = -sn * d.x + cs * d.y;
                jac[(1, o + 2)] = -cs * d.x - sn * d.y;
                let w = DMatrix::from_column_slice(2, 2, p.cov.try_inverse().unwrap().as_slice());
                let e = DVector::from_column_slice(e.as_slice());
                h += jac.transpose() * &w * &jac;
                g += jac.transpose() * &w * e;
            }
        }
        let step = h.clone().cholesky().unwrap().solve(&-g);
        x += &step;
        if step.amax() < 1e-12 {
            break;
        }
    }
    (x, h.try_inverse().unwrap())
}

#[test]
fn scan_fusion_equals_a_dense_gauss_newton_over_poses_and_landmarks() {
    let (truth, scans, poses) = scenario(1.0, 1.0, 3);
    let (means, covs) = prior(&truth);
    let fused = fuse_scans(&means, &covs, &scans, 1.0, None).unwrap();
    let (x, cov) = dense_reference(&means, &covs, &scans, &poses);
    // The sparse solve stops once no landmark moves 1e-6 m (the reference at 1e-12): the
    // means agree to that, the covariances (linearized 1e-6 m apart over 10 m baselines)
    // to ~1e-7 of their size.
    for l in 0..truth.len() {
        let m = Vector2::new(x[2 * l], x[2 * l + 1]);
        let c = cov.fixed_view::<2, 2>(2 * l, 2 * l).into_owned();
        assert!((fused.means[l] - m).amax() < 1e-6, "mean {l}");
        assert!((fused.covs[l] - c).amax() < 1e-7 * c.amax(), "cov {l}");
    }
    assert_eq!(fused.gated, 0);
}

#[test]
fn exact_scans_give_the_true_shape() {
    // Noise-free scans that say so (covariances 1e-10 of the prior's) fix the shape
    // whatever the sheared prior says: the fused map is the truth up to a rigid motion
    // (the gauge, which the prior chooses), to ~1e-10 × the prior's metres of distortion.
    let (truth, scans, _) = scenario(0.0, 1e-10, 0);
    let (means, covs) = prior(&truth);
    let fused = fuse_scans(&means, &covs, &scans, 1.0, None).unwrap();
    let n = truth.len() as f64;
    let (c_t, c_f) = (
        truth.iter().sum::<Vector2<f64>>() / n,
        fused.means.iter().sum::<Vector2<f64>>() / n,
    );
    for a in 0..truth.len() {
        for b in a + 1..truth.len() {
            let (dt, df) = (
                (truth[a] - truth[b]).norm(),
                (fused.means[a] - fused.means[b]).norm(),
            );
            assert!((dt - df).abs() < 1e-6, "distance {a}-{b}: {dt} vs {df}");
        }
    }
    // The prior's distortion was metres: check it was there to be removed.
    assert!(((means[0] - means[19]).norm() - (truth[0] - truth[19]).norm()).abs() > 1.0);
    assert!((c_t - c_f).norm() < 5.0);
}

#[test]
fn the_gate_drops_a_misassociated_reading() {
    let (truth, mut scans, _) = scenario(1.0, 1.0, 5);
    let (means, covs) = prior(&truth);
    let clean = fuse_scans(&means, &covs, &scans, 1.0, Some(13.8)).unwrap();
    // One reading attributed to the wrong landmark 10 m away (an association error).
    let wrong = scans[4].iter().position(|p| p.landmark == 7).unwrap();
    scans[4][wrong].landmark = 8;
    let ungated = fuse_scans(&means, &covs, &scans, 1.0, None).unwrap();
    let gated = fuse_scans(&means, &covs, &scans, 1.0, Some(13.8)).unwrap();
    assert!(gated.gated >= 1);
    let error = |m: &[Vector2<f64>]| {
        (0..truth.len())
            .map(|l| (m[l] - clean.means[l]).norm())
            .fold(0.0, f64::max)
    };
    assert!(error(&gated.means) < 0.5 * error(&ungated.means));
}

/// Poses along a 180° sensor's sweep: each scan sees one landmark (so the scans alone fix
/// no shape), exact; the odometry between consecutive poses exact, its covariance small.
#[test]
fn chained_scans_of_one_reading_give_the_true_shape() {
    let truth: Vec<Vector2<f64>> = (0..20)
        .map(|i| Vector2::new(10.0 * (i % 5) as f64, 10.0 * (i / 5) as f64))
        .collect();
    let poses: Vec<Pose2> = (0..60)
        .map(|s| {
            Pose2::new(
                0.7 * s as f64,
                12.0 + (0.2 * s as f64).sin(),
                0.1 * s as f64,
            )
        })
        .collect();
    let mut scans = Vec::new();
    let mut links = Vec::new();
    for (s, pose) in poses.iter().enumerate() {
        let l = s % truth.len();
        let point = pose.inverse().transform_point(&truth[l]);
        let cov = Matrix2::new(0.04, 0.01, 0.01, 0.09);
        scans.push(vec![ScanPoint {
            landmark: l,
            point,
            cov,
        }]);
        let delta = if s == 0 {
            *pose
        } else {
            poses[s - 1].between(pose)
        };
        links.push(Link::step(
            delta,
            &Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 1e-4)),
        ));
    }
    let (means, covs) = prior(&truth);
    // Gauss-Newton starts a metre and 0.1 rad off.
    let starts: Vec<Pose2> = poses
        .iter()
        .map(|p| p.plus(&Vector3::new(1.0, -1.0, 0.1)))
        .collect();
    let fused = chained_fusion(&means, &covs, &scans, &links, &starts, None).unwrap();
    let worst = |estimate: &[Vector2<f64>]| {
        let matches: Vec<_> = estimate
            .iter()
            .zip(&truth)
            .map(|(a, b)| (*a, *b, 1.0))
            .collect();
        let fit = rigid_fit(&matches);
        let onto = Pose2::new(fit.x, fit.y, fit.z);
        estimate
            .iter()
            .zip(&truth)
            .map(|(f, t)| (onto.transform_point(f) - t).norm())
            .fold(0.0, f64::max)
    };
    assert!(worst(&fused.means) < 1e-6, "{}", worst(&fused.means));
    // The scans alone fix no shape here (each scan's one reading is explained by its
    // pose): the absolute map's shear stays.
    let alone = fuse_scans(&means, &covs, &scans, 1.0, None).unwrap();
    assert!(worst(&alone.means) > 0.5);
}

/// A scan dropped from the chain (its one landmark removed) leaves its neighbours linked by
/// the composition of both links, and the odometry since the last scan goes on from there.
#[test]
fn the_chain_composes_the_odometry_of_a_dropped_scan() {
    let step = |x: f64, theta: f64, v: f64| {
        Link::step(
            Pose2::new(x, 0.1 * x, theta),
            &Matrix3::from_diagonal(&Vector3::new(v, 0.5 * v, 0.1 * v)),
        )
    };
    let (a, b, c) = (
        step(1.0, 0.2, 0.01),
        step(2.0, -0.4, 0.02),
        step(0.5, 0.9, 0.03),
    );
    let reading = |landmark: usize| Paired {
        landmark,
        z: Vector2::new(3.0, 0.1),
        noise: Matrix2::new(0.04, 0.0, 0.0, 0.0003),
    };
    let mut map = RelativeMap::chained(50);
    let at = |x: f64| Pose2::new(x, 0.0, 0.0);
    map.observe(&[reading(1)], &at(0.0));
    map.advance(&a);
    map.observe(&[reading(2)], &at(1.0));
    map.advance(&b);
    map.observe(&[reading(3)], &at(2.0));
    map.advance(&c);
    map.remove(2);
    let chain = map.chain.as_ref().unwrap();
    assert_eq!(map.scans.len(), 2);
    assert_eq!(chain.starts, vec![at(0.0), at(2.0)]);
    let composed = a.then(&b);
    assert_eq!(chain.links[1], composed);
    // Σ = J_a Σ_a J_aᵀ + J_b Σ_b J_bᵀ, written out.
    let (j_a, j_b) = a.delta.compose_jacobians(&b.delta);
    let expected = j_a * a.cov * j_a.transpose() + j_b * b.cov * j_b.transpose();
    assert!((composed.cov - expected).norm() < 1e-15);
    // Removing the last scan too carries its link into the odometry since: the next scan
    // is linked to the first by all three steps.
    map.remove(3);
    map.observe(&[reading(4)], &at(3.0));
    let chain = map.chain.as_ref().unwrap();
    let all = a.then(&b).then(&c);
    assert!((chain.links[1].delta.to_vector() - all.delta.to_vector()).norm() < 1e-12);
    assert!((chain.links[1].cov - all.cov).norm() < 1e-12);
}
