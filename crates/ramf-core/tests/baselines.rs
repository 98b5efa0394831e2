//! The baseline estimators against independent references: the textbook linear Kalman
//! filter, the χ² distribution of NEES, and the particle-independence FastSLAM requires.

use nalgebra::{DMatrix, DVector, Vector2};
use ramf_core::association::Method;
use ramf_core::filters::fastslam::{FastSlam, Proposal};
use ramf_core::filters::kalman::{ekf_update, unscented_update};
use ramf_core::filters::{build, run, Estimator, EstimatorOptions, Setup};
use ramf_core::models::{MotionModel, PaperStep, RangeBearing};
use ramf_core::random::{generator, Stream};
use ramf_core::sim::{paper_world, PaperSim, World};
use ramf_core::unscented::UnscentedParameters;
use ramf_core::Pose2;
use rand::Rng;
use statrs::distribution::{ChiSquared, ContinuousCDF};

fn random_spd(n: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = generator(seed, Stream::Estimator);
    let a = DMatrix::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5);
    &a * a.transpose() + DMatrix::identity(n, n) * 0.1
}

/// The textbook Kalman update with the full H (m × n): x + K(z - Hx), (I - KH) P.
fn linear_kalman(
    x: &DVector<f64>,
    p: &DMatrix<f64>,
    h: &DMatrix<f64>,
    z: &DVector<f64>,
    r: &DMatrix<f64>,
) -> (DVector<f64>, DMatrix<f64>) {
    let s = h * p * h.transpose() + r;
    let k = p * h.transpose() * s.try_inverse().unwrap();
    let n = x.len();
    (x + &k * (z - h * x), (DMatrix::identity(n, n) - &k * h) * p)
}

#[test]
fn ekf_and_ukf_updates_equal_the_linear_kalman_filter() {
    let n = 9;
    let cols = [0usize, 1, 2, 5, 6];
    let x = DVector::from_fn(n, |i, _| 0.3 * i as f64 - 1.0);
    let p = random_spd(n, 1);
    let h_block =
        DMatrix::from_row_slice(2, 5, &[1.0, 0.5, 0.0, -1.0, 0.2, 0.0, 2.0, 1.0, 0.3, -0.7]);
    let mut h_full = DMatrix::zeros(2, n);
    for (j, &c) in cols.iter().enumerate() {
        h_full.set_column(c, &h_block.column(j));
    }
    let z = DVector::from_vec(vec![0.7, -1.3]);
    let r = DMatrix::from_row_slice(2, 2, &[0.2, 0.05, 0.05, 0.1]);
    let (x_ref, p_ref) = linear_kalman(&x, &p, &h_full, &z, &r);

    let (mut x_e, mut p_e) = (x.clone(), p.clone());
    let nu = &z - &h_full * &x;
    ekf_update(&mut x_e, &mut p_e, &cols, &h_block, &nu, &r, &[]).unwrap();
    assert!((&x_e - &x_ref).amax() < 1e-12 && (&p_e - &p_ref).amax() < 1e-12);

    for alpha in [1e-3, 0.5, 1.0] {
        let params = UnscentedParameters::new(alpha, 2.0, 0.0).unwrap();
        let (mut x_u, mut p_u) = (x.clone(), p.clone());
        let h = |a: &DVector<f64>| &h_block * a;
        unscented_update(&params, &mut x_u, &mut p_u, &cols, &[], h, &z, &[], &r, &[]).unwrap();
        assert!(
            (&x_u - &x_ref).amax() < 1e-9,
            "alpha {alpha}: mean off by {}",
            (&x_u - &x_ref).amax()
        );
        assert!(
            (&p_u - &p_ref).amax() < 1e-9,
            "alpha {alpha}: cov off by {}",
            (&p_u - &p_ref).amax()
        );
    }
}

/// A low-noise version of the paper's world: the linearizations hold, so a consistent
/// filter's NEES follows χ²(3).
fn low_noise_world() -> World {
    let mut w = paper_world(PaperSim::One);
    w.motion = MotionModel::PaperStep(PaperStep::new(0.05, 0.25f64.to_radians()).unwrap());
    w.sensor = RangeBearing {
        sigma_range: 0.05,
        sigma_bearing: 0.25f64.to_radians(),
        beam_resolution: 0.0,
        ..w.sensor
    };
    w.steps = Some(72);
    w
}

fn nees(est: &Pose2, cov: &nalgebra::Matrix3<f64>, truth: &Pose2) -> f64 {
    let e = est.residual(truth);
    (e.transpose() * cov.try_inverse().unwrap() * e)[0]
}

#[test]
fn ekf_and_ukf_slam_are_consistent_at_low_noise() {
    // ANEES over N = 50 runs at each step lies in [χ²₀.₀₂₅(3N), χ²₀.₉₇₅(3N)] / N for a
    // consistent filter (Bar-Shalom et al. 2001, §5.4): its mean over the run must, and at
    // least 85% of the steps must (95% expected).
    let runs = 50;
    let chi = ChiSquared::new(3.0 * runs as f64).unwrap();
    let (lo, hi) = (
        chi.inverse_cdf(0.025) / runs as f64,
        chi.inverse_cdf(0.975) / runs as f64,
    );
    let world = low_noise_world();
    for name in ["ekf", "ukf"] {
        let mut anees = vec![0.0; 71];
        for seed in 0..runs {
            let s = world.simulate(seed).unwrap();
            let options = EstimatorOptions {
                association: ramf_core::association::AssociationOptions {
                    known_correspondences: true,
                    ..Default::default()
                },
                ..Default::default()
            };
            let mut f = build(name, &Setup::of(&s), &options).unwrap();
            let r = run(f.as_mut(), &s).unwrap();
            // Step 1's covariance has rank 2 (the step noise has 2 dof): start at step 2.
            for k in 2..=72 {
                anees[k - 2] += nees(&r.poses[k], &r.pose_covs[k], &s.true_poses[k]) / runs as f64;
            }
        }
        let steps = &anees[..71];
        let inside =
            steps.iter().filter(|a| (lo..=hi).contains(*a)).count() as f64 / steps.len() as f64;
        let mean = steps.iter().sum::<f64>() / steps.len() as f64;
        assert!(
            (lo..=hi).contains(&mean),
            "{name}: mean ANEES {mean} outside [{lo}, {hi}]"
        );
        assert!(
            inside >= 0.85,
            "{name}: only {inside} of steps inside [{lo}, {hi}]"
        );
    }
}

#[test]
fn a_known_id_gate_discards_a_mislabelled_reading_and_no_other() {
    // At this noise EKF/UKF-SLAM are consistent (the test above), so a correctly labelled
    // reading lies beyond χ²₂(1 − 10⁻⁶) once in 10⁶: over the run's few hundred readings
    // the gate rejects the one relabelled to a mapped landmark ≥ 10 m from the seen one,
    // and nothing else; without the gate that reading is fused and nothing is counted.
    let mut bad = low_noise_world().simulate(0).unwrap();
    let (k, m) = mislabel(&mut bad);
    for name in ["ekf", "ukf"] {
        for gate in [None, Some(1.0 - 1e-6)] {
            let association = ramf_core::association::AssociationOptions {
                known_correspondences: true,
                known_gate_probability: gate,
                ..Default::default()
            };
            let options = EstimatorOptions {
                association,
                ..Default::default()
            };
            let mut f = build(name, &Setup::of(&bad), &options).unwrap();
            let r = run(f.as_mut(), &bad).unwrap();
            let rejected = r
                .diagnostics
                .iter()
                .find(|(key, _)| *key == "known_rejected");
            match gate {
                None => assert!(rejected.is_none(), "{name}: counted without the gate"),
                Some(_) => assert_eq!(rejected.map(|x| x.1), Some(1.0), "{name}"),
            }
            let used = r.associations[k + 1][m].is_some(); // [0] is the start scan
            assert_eq!(used, gate.is_none(), "{name}: the mislabel used: {used}");
        }
    }
}

#[test]
fn fastslam_particles_own_their_maps_after_resampling() {
    let s = paper_world(PaperSim::One).simulate(2).unwrap();
    let options = EstimatorOptions {
        particles: 20,
        resample_threshold: 1.0,
        ..Default::default()
    };
    let mut f = FastSlam::new(Proposal::Motion, Setup::of(&s), options).unwrap();
    for (u, scan) in s.controls.iter().zip(&s.scans).take(10) {
        f.predict(u).unwrap();
        f.update(scan).unwrap();
    }
    assert!(f.resamplings > 0);
    // Resampling duplicated some particles: their maps are equal, and shared in memory.
    let before: Vec<Vec<Vector2<f64>>> = f
        .particles()
        .iter()
        .map(|p| p.landmarks.values().map(|l| l.mean).collect())
        .collect();
    let twin = (1..20).find(|&i| before[i] == before[0]);
    let id = *f.particles()[0].landmarks.keys().next().unwrap();
    f.particles_mut()[0].landmarks.get_mut(&id).unwrap().mean += Vector2::new(100.0, 0.0);
    for (i, p) in f.particles().iter().enumerate().skip(1) {
        let now: Vec<Vector2<f64>> = p.landmarks.values().map(|l| l.mean).collect();
        assert_eq!(now, before[i], "particle {i} changed with particle 0");
    }
    assert_ne!(f.particles()[0].landmarks[&id].mean, before[0][0]);
    assert!(twin.is_some(), "expected a resampled twin of particle 0");
}

fn run_bits(name: &str, s: &ramf_core::sim::Scenario, seed: u64) -> Vec<u64> {
    let options = EstimatorOptions {
        seed,
        particles: 50,
        ..Default::default()
    };
    let mut f = build(name, &Setup::of(s), &options).unwrap();
    let r = run(f.as_mut(), s).unwrap();
    r.poses
        .iter()
        .flat_map(|p| [p.x, p.y, p.theta])
        .chain(
            r.last
                .landmarks
                .iter()
                .flat_map(|l| [l.mean[0], l.mean[1], l.cov[(0, 0)]]),
        )
        .map(f64::to_bits)
        .collect()
}

#[test]
fn same_seed_gives_bit_identical_runs_on_one_or_two_threads() {
    let s = paper_world(PaperSim::Two).simulate(4).unwrap();
    for name in ["ekf", "ukf", "fastslam1", "fastslam2"] {
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| run_bits(name, &s, 9));
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap()
            .install(|| run_bits(name, &s, 9));
        assert_eq!(one, two, "{name}: 1 vs 2 threads");
        assert_eq!(one, run_bits(name, &s, 9), "{name}: run to run");
        if name.starts_with("fastslam") {
            assert_ne!(one, run_bits(name, &s, 10), "{name}: the seed must matter");
        }
    }
}

#[test]
fn joint_filters_refuse_maps_past_their_limit() {
    // The paper's world has 81 landmarks; with a limit of 10 EKF/UKF-SLAM stop with the
    // reason at the 11th instead of growing a covariance they cannot afford, and the error
    // names the step: the first whose scans have shown 11 landmarks.
    let scenario = paper_world(PaperSim::One).simulate(1).unwrap();
    let options = EstimatorOptions {
        joint_max_landmarks: 10,
        ..EstimatorOptions::default()
    };
    let mut seen = std::collections::HashSet::new();
    let eleventh = 1 + scenario
        .scans
        .iter()
        .position(|scan| {
            seen.extend(scan.iter().filter_map(|o| o.landmark));
            seen.len() > 10
        })
        .unwrap();
    for name in ["ekf", "ukf"] {
        let mut estimator = build(name, &Setup::of(&scenario), &options).unwrap();
        let err = run(estimator.as_mut(), &scenario).unwrap_err();
        assert!(
            matches!(err.cause(), ramf_core::Error::TooLarge(m) if m.contains("reached 10 landmarks")),
            "{name}: {err}"
        );
        assert!(
            matches!(err, ramf_core::Error::AtStep { step, .. } if step == eleventh),
            "{name}: {err} (the 11th landmark is first seen at step {eleventh})"
        );
    }
    let mut fastslam = build("fastslam1", &Setup::of(&scenario), &options).unwrap();
    assert!(run(fastslam.as_mut(), &scenario).is_ok());
}

#[test]
fn joint_filters_refuse_scans_past_their_limit() {
    // 2,000 new readings in one scan cost EKF-SLAM over 100 s (O(m³)): refused at once,
    // naming the option; a particle filter takes the same scan.
    use ramf_core::models::Observation;
    let scenario = paper_world(PaperSim::One).simulate(1).unwrap();
    let scan: Vec<Observation> = (0..2000)
        .map(|m| Observation {
            range: 3.0 + 0.01 * m as f64,
            bearing: -3.0 + 0.003 * m as f64,
            landmark: None,
        })
        .collect();
    for name in ["ekf", "ukf"] {
        let mut estimator =
            build(name, &Setup::of(&scenario), &EstimatorOptions::default()).unwrap();
        let start = std::time::Instant::now();
        let err = estimator.update(&scan).unwrap_err();
        assert!(
            start.elapsed().as_secs_f64() < 1.0,
            "{name}: refused only after the work"
        );
        assert!(
            err.to_string().contains("joint_max_scan_readings"),
            "{name}: {err}"
        );
    }
    let options = EstimatorOptions {
        particles: 10,
        ..EstimatorOptions::default()
    };
    let mut fastslam = build("fastslam1", &Setup::of(&scenario), &options).unwrap();
    assert!(fastslam.update(&scan).is_ok());
}

#[test]
fn the_huber_update_bounds_a_gross_readings_pull_on_the_joint_state() {
    // With S' = S·d/k the update moves the state by δ = P Hᵀ S'⁻¹ ν, and
    // δᵀ P⁻¹ δ = (k/d)² νᵀ S⁻¹ H P Hᵀ S⁻¹ ν ≤ (k/d)² d² = k² (H P Hᵀ ⪯ S): a reading pulls
    // the prior at most k of its standard deviations, however far off it is (UKF-SLAM's
    // sample H P Hᵀ is also ⪯ S here). The mislabelled reading, alone in its scan, is that
    // reading; without the threshold it pulls far beyond k.
    use ramf_core::filters::{ekf::ekf_slam, ukf::ukf_slam};
    let k = ramf_core::models::HUBER_THRESHOLD_2D;
    let mut s = low_noise_world().simulate(0).unwrap();
    let (step, m) = mislabel(&mut s);
    s.scans[step] = vec![s.scans[step][m]];
    let options = EstimatorOptions {
        association: ramf_core::association::AssociationOptions {
            known_correspondences: true,
            ..Default::default()
        },
        ..Default::default()
    };
    for threshold in [None, Some(k)] {
        let mut s = s.clone();
        s.sensor = s.sensor.with_huber_threshold(threshold).unwrap();
        let setup = Setup::of(&s);
        let pulls = [
            (
                "ekf",
                pull(ekf_slam(setup, options.clone()).unwrap(), &s, step),
            ),
            (
                "ukf",
                pull(ukf_slam(setup, options.clone()).unwrap(), &s, step),
            ),
        ];
        for (name, pull) in pulls {
            match threshold {
                Some(k) => assert!(pull <= k * k * (1.0 + 1e-6), "{name}: δᵀP⁻¹δ = {pull}"),
                None => assert!(pull > 100.0 * k * k, "{name}: δᵀP⁻¹δ = {pull} ungated"),
            }
        }
    }
}

/// δᵀ P⁻¹ δ of the joint state's update with scan `step` of `s` (P the prior).
fn pull<L: ramf_core::filters::joint::Linearization>(
    mut f: ramf_core::filters::joint::JointSlam<L>,
    s: &ramf_core::sim::Scenario,
    step: usize,
) -> f64 {
    if !s.start_scan.is_empty() {
        f.update(&s.start_scan).unwrap();
    }
    for (u, scan) in s.controls.iter().zip(&s.scans).take(step) {
        f.predict(u).unwrap();
        f.update(scan).unwrap();
    }
    f.predict(&s.controls[step]).unwrap();
    let (before, p) = (f.state().mean.clone(), f.state().cov.clone());
    f.update(&s.scans[step]).unwrap();
    let delta = f.state().mean.rows(0, before.len()) - &before;
    (delta.transpose() * p.cholesky().unwrap().solve(&delta))[0]
}

#[test]
fn every_filter_loses_less_to_a_gross_reading_with_the_huber_update() {
    // One reading a run relabelled to a landmark ≥ 10 m away (50 runs of the low-noise
    // world, ids known): the Huber update must cut the pose error the mislabel causes, by
    // more than three standard errors of the paired difference, in every filter but
    // FastSLAM 1.0, and be no worse by three there. FastSLAM 1.0's weights already reject
    // most of it (the mislabel costs it 0.27 m RMS against 10-94 m for the others; the
    // update gains 0.19 ± 0.08 m of that).
    let runs = 50;
    let world = low_noise_world();
    let options = EstimatorOptions {
        association: ramf_core::association::AssociationOptions {
            known_correspondences: true,
            ..Default::default()
        },
        ..Default::default()
    };
    for name in ["ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper"] {
        let differences: Vec<f64> = (0..runs)
            .map(|seed| {
                let mut s = world.simulate(seed).unwrap();
                mislabel(&mut s);
                let rms = |threshold| {
                    let mut s = s.clone();
                    s.sensor = s.sensor.with_huber_threshold(threshold).unwrap();
                    let mut f = build(name, &Setup::of(&s), &options).unwrap();
                    let r = run(f.as_mut(), &s).unwrap();
                    let e = r.poses.iter().zip(&s.true_poses);
                    let e = e.map(|(p, t)| (p.position() - t.position()).norm_squared());
                    (e.sum::<f64>() / r.poses.len() as f64).sqrt()
                };
                rms(None) - rms(Some(ramf_core::models::HUBER_THRESHOLD_2D))
            })
            .collect();
        let mean = differences.iter().sum::<f64>() / runs as f64;
        let var = differences.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (runs - 1) as f64;
        let se = (var / runs as f64).sqrt();
        let least = if name == "fastslam1" {
            -3.0 * se
        } else {
            3.0 * se
        };
        eprintln!("{name}: the update gains {mean:.3} m ± {se:.3} (s.e.)");
        assert!(
            mean > least,
            "{name}: the update gains {mean} m ± {se} (s.e.)"
        );
    }
}

/// Relabels the first reading from step 36 on whose landmark was seen before to a landmark
/// seen before and at least 10 m from it; returns (step, reading).
fn mislabel(s: &mut ramf_core::sim::Scenario) -> (usize, usize) {
    let seen_before = |k: usize| -> Vec<usize> {
        s.scans[..k]
            .iter()
            .flatten()
            .filter_map(|o| o.landmark)
            .collect()
    };
    let (k, m, wrong) = (36..s.steps())
        .find_map(|k| {
            let before = seen_before(k);
            s.scans[k].iter().enumerate().find_map(|(m, o)| {
                let seen = o.landmark?;
                let far = |&b: &usize| (s.landmarks[b] - s.landmarks[seen]).norm() >= 10.0;
                before
                    .contains(&seen)
                    .then(|| before.iter().copied().find(far))?
                    .map(|b| (k, m, b))
            })
        })
        .unwrap();
    s.scans[k][m].landmark = Some(wrong);
    (k, m)
}

#[test]
fn ukf_slam_says_when_it_lost_its_heading() {
    // α = 1, κ = 0: an update's sigma points sit at ±√5 σ_θ, which wrap around the circle
    // once σ_θ > π/√5 ≈ 80.5°. A covariance failure then is the lost heading, said so; below
    // that, or for another error, the error passes unchanged.
    use ramf_core::filters::joint::{JointState, Linearization};
    use ramf_core::filters::ukf::Unscented;
    use ramf_core::Error;
    let ukf = Unscented::new(EstimatorOptions::default().unscented);
    let failed = || Error::NotPositiveDefinite {
        what: "sigma point covariance",
    };
    let mut state = JointState::new(&Pose2::default());
    for (sigma_deg, lost) in [(80.0_f64, false), (81.0, true)] {
        state.cov[(2, 2)] = sigma_deg.to_radians().powi(2);
        let said = ukf.explain(&state, failed());
        assert_eq!(
            matches!(said, Error::Diverged(_)),
            lost,
            "σ_θ {sigma_deg}°: {said}"
        );
        let other = ukf.explain(&state, Error::NonFinite { what: "x" });
        assert_eq!(other, Error::NonFinite { what: "x" });
    }
}

/// A FastSLAM run's diagnostic `key` (0 where it is not counted, e.g. the matches without
/// the option).
fn diagnostic(f: &FastSlam, key: &str) -> f64 {
    f.diagnostics()
        .into_iter()
        .find(|(k, _)| *k == key)
        .map_or(0.0, |(_, v)| v)
}

/// With the constellation match on, each particle still associates once a scan: the
/// quorum decides on the decisions the particles update with (it once ran the association
/// twice, and JCBB's counters in summary.json counted every scan twice).
#[test]
fn fastslam_associates_each_particle_once_a_scan_with_the_match_on() {
    let s = paper_world(PaperSim::Two).simulate(1).unwrap();
    for proposal in [Proposal::Motion, Proposal::Measurement] {
        let mut options = EstimatorOptions::of("fastslam2");
        options.particles = 20;
        options.association.method = Method::Jcbb;
        options.association.constellation = true;
        let mut f = FastSlam::new(proposal, Setup::of(&s), options).unwrap();
        for (u, scan) in s.controls.iter().zip(&s.scans) {
            f.predict(u).unwrap();
            f.update(scan).unwrap();
        }
        let scans = (20 * s.scans.len()) as f64;
        assert_eq!(diagnostic(&f, "jcbb_scans"), scans, "{proposal:?}");
        if proposal == Proposal::Measurement {
            assert!(
                diagnostic(&f, "constellation_matches") > 0.0,
                "the match never ran"
            );
        }
    }
}

/// The constellation match in FastSLAM's particles (docs/results.md, "The match in the
/// particle filters: a quorum"): a particle whose scan says its prediction is far off
/// runs the match only if particles holding half the weight or more say so too, and the
/// fit must lie inside the filter's belief (the particles' mixture). One particle thrown
/// 30° off its heading alone is not matched — the per-particle match ran it — while the
/// whole cloud thrown off is, back inside its own spread (Sim II's 10° a step).
#[test]
fn fastslam2_matches_a_lone_particle_only_when_the_cloud_agrees() {
    let s = paper_world(PaperSim::Two).simulate(1).unwrap();
    let (k, turn, particles) = (10, 30f64.to_radians(), 20);
    let matches_at_k = |turned: usize| {
        let mut options = EstimatorOptions::of("fastslam2");
        options.particles = particles;
        options.association.constellation = true;
        let mut f = FastSlam::new(Proposal::Measurement, Setup::of(&s), options).unwrap();
        for (u, scan) in s.controls.iter().zip(&s.scans).take(k) {
            f.predict(u).unwrap();
            f.update(scan).unwrap();
        }
        f.predict(&s.controls[k]).unwrap();
        let before = diagnostic(&f, "constellation_matches");
        for p in f.particles_mut().iter_mut().take(turned) {
            p.pose.theta += turn;
        }
        f.update(&s.scans[k]).unwrap();
        diagnostic(&f, "constellation_matches") - before
    };
    assert_eq!(matches_at_k(1), 0.0, "a lone particle was matched");
    let matched = matches_at_k(particles);
    assert!(
        matched > particles as f64 / 2.0,
        "{matched} of the {particles} particles thrown off were matched"
    );
}
