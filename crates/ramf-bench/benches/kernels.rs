//! Criterion benchmarks of the core kernels (not tests):
//!
//!     cargo bench -p ramf-bench --bench kernels
//!
//! - the unscented transform of a 5-state Gaussian through the range-bearing model (the
//!   size of RAMF's and UKF-SLAM's per-observation transforms);
//! - maximum-likelihood association of a 10-observation scan against 5 candidates each;
//! - joint compatibility over a 30-reading scan, 3 candidates each, landmarks independent
//!   of the pose (a FastSLAM particle's, RAMF's), scored by Woodbury's identity and by
//!   S_H's Cholesky factor, 10,000 nodes (the default budget);
//! - a lap (72 steps: predict + update) of every estimator on the paper's Sim II world,
//!   200 particles, with maximum-likelihood and with JCBB association (÷ 72 for a step).

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::allocator::Allocator;
use nalgebra::{
    DMatrix, DVector, DefaultAllocator, Dim, Matrix5, OMatrix, OVector, Vector2, Vector5,
};
use ramf_core::association::{maximum_likelihood, AssociationOptions, Candidate, Method};
use ramf_core::filters::{build, EstimatorOptions, Setup, ESTIMATORS};
use ramf_core::jcbb::{joint_compatibility, Correlations, Pairing};
use ramf_core::sim::{paper_world, PaperSim};
use ramf_core::unscented::{unscented_transform, Angles, SigmaPoints, UnscentedParameters};
use std::hint::black_box;

/// Benchmarks N(mean, cov) of 5 states (two positions and a heading) through
/// range-bearing, in whichever storage `D` and `Dy` give.
fn bench_transform<D: Dim, Dy: Dim>(
    c: &mut Criterion,
    name: &str,
    mean: &OVector<f64, D>,
    cov: &OMatrix<f64, D, D>,
    output: impl Fn([f64; 2]) -> OVector<f64, Dy>,
) where
    DefaultAllocator:
        Allocator<D> + Allocator<D, D> + Allocator<Dy> + Allocator<Dy, Dy> + Allocator<D, Dy>,
{
    let params = UnscentedParameters::new(1.0, 2.0, 0.0).unwrap();
    let h = |x: &OVector<f64, D>| {
        let (dx, dy) = (x[3] - x[0], x[4] - x[1]);
        output([dx.hypot(dy), dy.atan2(dx) - x[2]])
    };
    c.bench_function(name, |b| {
        b.iter(|| {
            let sigma = SigmaPoints::new_semidefinite(&params, mean, cov).unwrap();
            black_box(unscented_transform(&sigma, h, &Angles(&[2]), &Angles(&[1])))
        })
    });
}

fn unscented(c: &mut Criterion) {
    // Fixed-size storage as the UGPF and the absolute map use it, dynamic as the joint
    // filters do.
    let mean = Vector5::new(1.0, 2.0, 0.3, 15.0, 7.0);
    let cov = Matrix5::from_diagonal(&Vector5::new(0.5, 0.5, 0.02, 0.3, 0.3));
    let name = "unscented transform, 5 states → range-bearing";
    bench_transform(
        c,
        &format!("{name}, fixed size"),
        &mean,
        &cov,
        Vector2::from,
    );
    bench_transform(
        c,
        &format!("{name}, dynamic"),
        &DVector::from_column_slice(mean.as_slice()),
        &DMatrix::from_column_slice(5, 5, cov.as_slice()),
        |z| DVector::from_row_slice(&z),
    );
}

fn association(c: &mut Criterion) {
    let options = AssociationOptions::default();
    let s = nalgebra::Matrix2::new(0.09, 0.01, 0.01, 0.02);
    let candidates: Vec<Vec<Candidate>> = (0..10)
        .map(|m| {
            (0..5)
                .filter_map(|j| {
                    let nu = Vector2::new(0.1 * (m as f64 - j as f64), 0.02 * j as f64);
                    Candidate::new(m + j, &nu, &s)
                })
                .collect()
        })
        .collect();
    c.bench_function("maximum likelihood, 10 observations × 5 candidates", |b| {
        b.iter(|| black_box(maximum_likelihood(&options, black_box(&candidates))))
    });
}

/// A belief whose landmarks are independent of the pose and of each other; `woodbury`
/// tells the search so.
struct IndependentBelief {
    pose: ramf_core::geometry::Pose2,
    pose_cov: nalgebra::Matrix3<f64>,
    landmarks: Vec<Vector2<f64>>,
    woodbury: bool,
}

impl Correlations for IndependentBelief {
    fn pose(&self) -> (ramf_core::geometry::Pose2, nalgebra::Matrix3<f64>) {
        (self.pose, self.pose_cov)
    }
    fn landmark_mean(&self, id: usize) -> Vector2<f64> {
        self.landmarks[id]
    }
    fn landmark_cov(&self, _id: usize) -> nalgebra::Matrix2<f64> {
        nalgebra::Matrix2::identity() * 0.01
    }
    fn independent(&self) -> bool {
        self.woodbury
    }
}

fn joint(c: &mut Criterion) {
    use ramf_core::geometry::Pose2;
    use ramf_core::models::RangeBearing;
    let sensor = RangeBearing::new(
        30.0,
        0.0,
        std::f64::consts::TAU,
        0.0,
        0.2,
        0.02,
        Pose2::default(),
    )
    .unwrap();
    let r = sensor.noise_covariance(false);
    // 30 landmarks on a ring 10 m out; reading m sees landmark m and lists its neighbours.
    let landmarks: Vec<Vector2<f64>> = (0..30)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 30.0;
            Vector2::new(10.0 * a.cos(), 10.0 * a.sin())
        })
        .collect();
    let pose_cov = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(0.5, 0.5, 0.05));
    let gates: Vec<f64> = (1..=30)
        .map(|k| {
            use statrs::distribution::{ChiSquared, ContinuousCDF};
            ChiSquared::new(2.0 * k as f64).unwrap().inverse_cdf(0.99)
        })
        .collect();
    for woodbury in [true, false] {
        let belief = IndependentBelief {
            pose: Pose2::new(0.1, -0.1, 0.02),
            pose_cov,
            landmarks: landmarks.clone(),
            woodbury,
        };
        let candidates: Vec<Vec<Pairing>> = (0..30)
            .map(|m| {
                let z = sensor.expected(&Pose2::default(), &landmarks[m]);
                [m, (m + 1) % 30, (m + 29) % 30]
                    .iter()
                    .map(|&id| {
                        let f = landmarks[id];
                        let (h_x, h_f) = sensor.jacobians(&belief.pose, &f);
                        let s = h_x * pose_cov * h_x.transpose()
                            + h_f * belief.landmark_cov(id) * h_f.transpose()
                            + r;
                        let nu = RangeBearing::residual(&z, &sensor.expected(&belief.pose, &f));
                        Pairing::new(id, nu, s, &belief, |x, f| sensor.jacobians(x, f))
                    })
                    .collect()
            })
            .collect();
        let name = if woodbury { "Woodbury" } else { "Cholesky" };
        c.bench_function(
            &format!("joint compatibility, 30 readings × 3 candidates, {name}, 10,000 nodes"),
            |b| b.iter(|| black_box(joint_compatibility(&candidates, &belief, &gates, 10_000))),
        );
    }
}

fn steps(c: &mut Criterion) {
    let scenario = paper_world(PaperSim::Two).simulate(1).unwrap();
    let mut group = c.benchmark_group("a lap of Sim II (72 steps), 200 particles");
    group.sample_size(20);
    for &name in ESTIMATORS {
        for (label, method) in [("ml", Method::Ml), ("jcbb", Method::Jcbb)] {
            if name == "dr" && method == Method::Jcbb {
                continue; // associates nothing
            }
            let mut options = EstimatorOptions::default();
            options.association.method = method;
            group.bench_function(format!("{name} {label}"), |b| {
                b.iter(|| {
                    let mut e = build(name, &Setup::of(&scenario), &options).unwrap();
                    for (u, scan) in scenario.controls.iter().zip(&scenario.scans).take(72) {
                        e.predict(u).unwrap();
                        black_box(e.update(scan).unwrap());
                    }
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, unscented, association, joint, steps);
criterion_main!(benches);
