//! JCBB against an independent oracle: every hypothesis enumerated, its D²_H computed from
//! the dense joint covariance S_H = H P Hᵀ + R (nalgebra's Cholesky), on random scans of
//! clustered landmarks with a correlated pose-and-map belief, and with one whose landmarks
//! are independent of the pose and of each other (the search's Woodbury path).

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Matrix3x2, Vector2};
use ramf_core::geometry::Pose2;
use ramf_core::jcbb::{joint_compatibility, Correlations, Pairing};
use ramf_core::models::RangeBearing;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use statrs::distribution::{ChiSquared, ContinuousCDF};

const P_GATE: f64 = 0.99;

/// A joint belief over (x, y, θ, f₁, …, f_L) with a full covariance.
struct Belief {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    /// The pose-landmark and landmark-landmark blocks are zero, and the search is told so.
    independent: bool,
}

impl Correlations for Belief {
    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        let m = &self.mean;
        (
            Pose2::new(m[0], m[1], m[2]),
            self.cov.fixed_view::<3, 3>(0, 0).into_owned(),
        )
    }
    fn landmark_mean(&self, id: usize) -> Vector2<f64> {
        Vector2::new(self.mean[3 + 2 * id], self.mean[4 + 2 * id])
    }
    fn landmark_cov(&self, id: usize) -> Matrix2<f64> {
        self.between(id, id)
    }
    fn pose_landmark(&self, id: usize) -> Matrix3x2<f64> {
        self.cov.fixed_view::<3, 2>(0, 3 + 2 * id).into_owned()
    }
    fn between(&self, a: usize, b: usize) -> Matrix2<f64> {
        self.cov
            .fixed_view::<2, 2>(3 + 2 * a, 3 + 2 * b)
            .into_owned()
    }
    fn independent(&self) -> bool {
        self.independent
    }
}

fn gaussian(rng: &mut ChaCha8Rng, n: usize) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rng.sample(StandardNormal))
}

struct Problem {
    belief: Belief,
    sensor: RangeBearing,
    r: Matrix2<f64>,
    /// Per reading: (landmark, ν) of each candidate.
    candidates: Vec<Vec<(usize, Vector2<f64>)>>,
}

/// Landmarks in clusters 0.5-1.5 m apart, 4-10 m from the robot; the belief is the truth
/// plus a draw of its own covariance (a random SPD with pose-landmark correlation); each
/// reading sees one landmark and lists 1-3 candidates, its own among them or not. With
/// `independent` the covariance keeps only its pose block and each landmark's own.
fn problem(rng: &mut ChaCha8Rng, landmarks: usize, readings: usize, independent: bool) -> Problem {
    let sensor = RangeBearing::new(
        30.0,
        0.0,
        std::f64::consts::TAU,
        0.0,
        0.1,
        0.02,
        Pose2::default(),
    )
    .unwrap();
    let n = 3 + 2 * landmarks;
    let mut truth = DVector::zeros(n);
    truth[2] = rng.random_range(-3.0..3.0);
    let centre = Vector2::new(rng.random_range(4.0..8.0), rng.random_range(-3.0..3.0));
    for l in 0..landmarks {
        truth[3 + 2 * l] = centre[0] + rng.random_range(-1.5..1.5);
        truth[4 + 2 * l] = centre[1] + rng.random_range(-1.5..1.5);
    }
    let a = DMatrix::from_fn(n, n, |_, _| rng.sample::<f64, _>(StandardNormal));
    let mut cov = 0.02 * &a * a.transpose() + DMatrix::identity(n, n) * 1e-3;
    // A heading error of a few degrees: row and column of θ scaled (still SPD).
    cov.row_mut(2).scale_mut(0.3);
    cov.column_mut(2).scale_mut(0.3);
    if independent {
        let block = |i: usize| if i < 3 { 0 } else { 1 + (i - 3) / 2 };
        cov = DMatrix::from_fn(n, n, |i, j| {
            if block(i) == block(j) {
                cov[(i, j)]
            } else {
                0.0
            }
        });
    }
    let error = cov.clone().cholesky().unwrap().l() * gaussian(rng, n);
    let belief = Belief {
        mean: &truth + error,
        cov,
        independent,
    };
    let r = Matrix2::new(0.01, 0.0, 0.0, 0.0004);
    let x = Pose2::new(truth[0], truth[1], truth[2]);
    let candidates = (0..readings)
        .map(|_| {
            let seen = rng.random_range(0..landmarks);
            let f = Vector2::new(truth[3 + 2 * seen], truth[4 + 2 * seen]);
            let mut z = sensor.expected(&x, &f);
            z[0] += 0.1 * rng.sample::<f64, _>(StandardNormal);
            z[1] += 0.02 * rng.sample::<f64, _>(StandardNormal);
            let count = rng.random_range(1..=3.min(landmarks));
            let mut ids: Vec<usize> = (0..landmarks).collect();
            for i in 0..count {
                let j = rng.random_range(i..landmarks);
                ids.swap(i, j);
            }
            let (xb, _) = belief.pose();
            ids[..count]
                .iter()
                .map(|&id| {
                    let expected = sensor.expected(&xb, &belief.landmark_mean(id));
                    (id, RangeBearing::residual(&z, &expected))
                })
                .collect()
        })
        .collect();
    Problem {
        belief,
        sensor,
        r,
        candidates,
    }
}

/// The dense H (2k × n) of a hypothesis' pairings.
fn dense_jacobian(p: &Problem, pairs: &[Pairing]) -> DMatrix<f64> {
    let n = p.belief.mean.len();
    let (x, _) = p.belief.pose();
    let mut h = DMatrix::zeros(2 * pairs.len(), n);
    for (k, id) in pairs.iter().map(|q| q.landmark).enumerate() {
        let (h_x, h_f) = p.sensor.jacobians(&x, &p.belief.landmark_mean(id));
        h.view_mut((2 * k, 0), (2, 3)).copy_from(&h_x);
        h.view_mut((2 * k, 3 + 2 * id), (2, 2)).copy_from(&h_f);
    }
    h
}

fn dense_d2(p: &Problem, pairs: &[Pairing]) -> Option<f64> {
    let h = dense_jacobian(p, pairs);
    let mut s = &h * &p.belief.cov * h.transpose();
    let mut nu = DVector::zeros(2 * pairs.len());
    for (k, q) in pairs.iter().enumerate() {
        let mut rk = s.view_mut((2 * k, 2 * k), (2, 2));
        rk += p.r;
        nu.rows_mut(2 * k, 2).copy_from(&q.nu);
    }
    let chol = s.cholesky()?;
    Some(nu.dot(&chol.solve(&nu)))
}

fn gates(n: usize) -> Vec<f64> {
    (1..=n)
        .map(|k| ChiSquared::new(2.0 * k as f64).unwrap().inverse_cdf(P_GATE))
        .collect()
}

/// The individually compatible pairings of each reading with at least one, as the front
/// end hands them over.
fn pairings(p: &Problem) -> Vec<Vec<Pairing>> {
    let (x, p_xx) = p.belief.pose();
    let gate1 = gates(1)[0];
    p.candidates
        .iter()
        .map(|cs| {
            cs.iter()
                .filter_map(|&(id, nu)| {
                    let (h_x, h_f) = p.sensor.jacobians(&x, &p.belief.landmark_mean(id));
                    let p_xf = p.belief.pose_landmark(id);
                    let s = h_x * p_xx * h_x.transpose()
                        + h_x * p_xf * h_f.transpose()
                        + h_f * p_xf.transpose() * h_x.transpose()
                        + h_f * p.belief.between(id, id) * h_f.transpose()
                        + p.r;
                    (nu.dot(&(s.try_inverse()? * nu)) <= gate1).then(|| {
                        Pairing::new(id, nu, s, &p.belief, |x, f| p.sensor.jacobians(x, f))
                    })
                })
                .collect::<Vec<_>>()
        })
        .filter(|c| !c.is_empty())
        .collect()
}

/// Every hypothesis over `pairings`: (pairings, D²) of those jointly compatible with every
/// prefix (in the readings' order) jointly compatible too, as JCBB defines its search.
fn enumerate(
    p: &Problem,
    pairings: &[Vec<Pairing>],
    level: usize,
    chosen: &mut Vec<Pairing>,
    out: &mut Vec<(usize, f64)>,
) {
    if level == pairings.len() {
        let d2 = if chosen.is_empty() {
            0.0
        } else {
            dense_d2(p, chosen).unwrap()
        };
        out.push((chosen.len(), d2));
        return;
    }
    enumerate(p, pairings, level + 1, chosen, out);
    for c in &pairings[level] {
        if chosen.iter().all(|q| q.landmark != c.landmark) {
            chosen.push(*c);
            let k = chosen.len();
            if dense_d2(p, chosen).is_some_and(|d2| d2 <= gates(k)[k - 1]) {
                enumerate(p, pairings, level + 1, chosen, out);
            }
            chosen.pop();
        }
    }
}

#[test]
fn jcbb_finds_the_largest_jointly_compatible_hypothesis() {
    largest_jointly_compatible(7, false);
}

#[test]
fn jcbb_by_woodburys_identity_finds_the_largest_jointly_compatible_hypothesis() {
    largest_jointly_compatible(8, true);
}

fn largest_jointly_compatible(seed: u64, independent: bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut full, mut partial, mut incompatible_somewhere) = (0, 0, 0);
    for _ in 0..400 {
        let landmarks = rng.random_range(2..=5);
        let readings = rng.random_range(1..=5);
        let p = problem(&mut rng, landmarks, readings, independent);
        let ps = pairings(&p);
        let mut all = Vec::new();
        enumerate(&p, &ps, 0, &mut Vec::new(), &mut all);
        let most = all.iter().map(|(k, _)| *k).max().unwrap();
        let found = joint_compatibility(&ps, &p.belief, &gates(readings.max(1)), u64::MAX);
        assert!(!found.exhausted);
        let pairs: Vec<Pairing> = found
            .pairing
            .iter()
            .enumerate()
            .filter_map(|(m, c)| c.map(|k| ps[m][k]))
            .collect();
        assert_eq!(
            pairs.len(),
            most,
            "the most pairings of any jointly compatible hypothesis"
        );
        let d2 = if pairs.is_empty() {
            0.0
        } else {
            dense_d2(&p, &pairs).unwrap()
        };
        assert!(
            (found.d2 - d2).abs() <= 1e-8 * (1.0 + d2),
            "incremental D² {} vs dense {d2}",
            found.d2
        );
        if most == ps.len() {
            // Every reading paired: no unpaired branch can tie, so the search saw every
            // such hypothesis and must return the smallest D².
            let least = all
                .iter()
                .filter(|(k, _)| *k == most)
                .map(|(_, d2)| *d2)
                .fold(f64::INFINITY, f64::min);
            assert!((found.d2 - least).abs() <= 1e-8 * (1.0 + least));
            full += 1;
        } else {
            partial += 1;
        }
        incompatible_somewhere += usize::from(most < ps.len());
    }
    // The draw exercises both kinds of scan.
    assert!(full > 50 && partial > 20, "{full} full, {partial} partial");
    assert!(incompatible_somewhere > 20);
}

#[test]
fn the_node_budget_keeps_the_first_descent_and_is_reported() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut cut = 0;
    for _ in 0..100 {
        let p = problem(&mut rng, 5, 6, false);
        let ps = pairings(&p);
        let whole = joint_compatibility(&ps, &p.belief, &gates(6), u64::MAX);
        let one = joint_compatibility(&ps, &p.belief, &gates(6), 1);
        // The first descent is a leaf whatever the budget: one node per reading and the leaf.
        assert!(one.nodes <= ps.len() as u64 + 1);
        assert!(one.pairing.iter().flatten().count() <= whole.pairing.iter().flatten().count());
        if whole.nodes > one.nodes {
            assert!(one.exhausted);
            cut += 1;
        } else {
            assert_eq!(one, whole);
        }
    }
    assert!(cut > 10, "{cut} searches went past their first descent");
}

#[test]
fn both_scores_of_an_independent_belief_give_one_search() {
    // The Woodbury path and the Cholesky path on the same independent belief: the same
    // hypothesis and nodes, D² to round-off.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let mut p = problem(&mut rng, 6, 8, true);
        let woodbury = joint_compatibility(&pairings(&p), &p.belief, &gates(8), u64::MAX);
        p.belief.independent = false;
        let cholesky = joint_compatibility(&pairings(&p), &p.belief, &gates(8), u64::MAX);
        assert_eq!(woodbury.pairing, cholesky.pairing);
        assert_eq!(woodbury.nodes, cholesky.nodes);
        assert!((woodbury.d2 - cholesky.d2).abs() <= 1e-10 * (1.0 + cholesky.d2));
    }
}
