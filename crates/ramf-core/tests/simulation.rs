//! The simulator against the paper's geometry (RAMF.md §7) and the noise it claims to add;
//! dead reckoning against the truth and against its own covariance (NEES χ² bounds).

use nalgebra::Vector2;
use ramf_core::filters::{build, run, EstimatorOptions, Setup};
use ramf_core::geometry::Pose2;
use ramf_core::models::{MotionModel, PaperStep, RangeBearing};
use ramf_core::sim::{paper_world, PaperSim, Path, World};
use std::f64::consts::PI;

#[test]
fn paper_world_has_the_papers_geometry() {
    let w = paper_world(PaperSim::Two);
    assert_eq!(w.landmarks.len(), 81);
    let s = w.simulate(1).unwrap();
    assert_eq!(s.steps(), 144);
    let radius = 5.0 / (2.0 * 2.5f64.to_radians().sin());
    assert!((radius - 57.31).abs() < 0.01);
    for (k, x) in s.true_poses.iter().enumerate() {
        assert!(
            (x.position().norm() - radius).abs() < 1e-9,
            "pose {k} off the circle"
        );
    }
    for pair in s.true_poses.windows(2) {
        assert!(((pair[1].position() - pair[0].position()).norm() - 5.0).abs() < 1e-9);
    }
    // 72 steps a lap: back at the start after each lap.
    assert!(s.true_poses[72].residual(&s.true_poses[0]).norm() < 1e-9);
    assert!(s.true_poses[144].residual(&s.true_poses[0]).norm() < 1e-9);
}

#[test]
fn scans_see_exactly_the_landmarks_in_range() {
    let s = paper_world(PaperSim::One).simulate(3).unwrap();
    let (res, sigma_r) = (1f64.to_radians(), 0.2);
    let mut normalized = Vec::new();
    for (x, scan) in s.true_poses[1..].iter().zip(&s.scans) {
        let expected: Vec<usize> = (0..81)
            .filter(|&i| {
                let d = (s.landmarks[i] - x.position()).norm();
                (2.0..=25.0).contains(&d)
            })
            .collect();
        let seen: Vec<usize> = scan.iter().map(|z| z.landmark.unwrap()).collect();
        assert_eq!(seen, expected);
        for z in scan {
            // Bearings lie on the 1° beam grid.
            let beams = z.bearing / res;
            assert!((beams - beams.round()).abs() < 1e-9);
            let truth = s.sensor.expected(x, &s.landmarks[z.landmark.unwrap()]);
            normalized.push((z.range - truth[0]) / sigma_r);
        }
    }
    // Range noise N(0, σ_r²): over n readings the sample mean has σ 1/√n and the sample
    // variance σ √(2/n); 5σ bounds.
    let n = normalized.len() as f64;
    let mean = normalized.iter().sum::<f64>() / n;
    let var = normalized.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    assert!(n > 500.0);
    assert!(mean.abs() < 5.0 / n.sqrt(), "mean {mean}");
    assert!((var - 1.0).abs() < 5.0 * (2.0 / n).sqrt(), "var {var}");
}

#[test]
fn odometry_noise_has_the_stated_sigmas() {
    // Sim I: σ_d = 0.5 m, σ_θ = 2°. 50 seeds × 144 steps = 7200 draws each: the sample
    // variance is within 5√(2/n) ≈ 8% of σ² with overwhelming probability.
    let w = paper_world(PaperSim::One);
    let (mut dd, mut da) = (Vec::new(), Vec::new());
    for seed in 0..50 {
        let s = w.simulate(seed).unwrap();
        for u in &s.controls {
            dd.push(u[0] - 5.0);
            da.push(u[1] - 5f64.to_radians());
        }
    }
    let n = dd.len() as f64;
    let var = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>() / n;
    assert!((var(&dd) / 0.25 - 1.0).abs() < 5.0 * (2.0 / n).sqrt());
    assert!((var(&da) / 2f64.to_radians().powi(2) - 1.0).abs() < 5.0 * (2.0 / n).sqrt());
}

#[test]
fn seeds_are_deterministic_and_streams_independent() {
    let w = paper_world(PaperSim::One);
    assert_eq!(w.simulate(5).unwrap(), w.simulate(5).unwrap());
    assert_ne!(
        w.simulate(5).unwrap().controls,
        w.simulate(6).unwrap().controls
    );
    // Sim I and Sim II share the true path; with one seed the sensor stream is the same.
    let s2 = paper_world(PaperSim::Two).simulate(5).unwrap();
    assert_eq!(w.simulate(5).unwrap().scans, s2.scans);
    // Noise-free: the odometry is the command.
    let s0 = paper_world(PaperSim::Noiseless).simulate(5).unwrap();
    assert!(s0
        .controls
        .iter()
        .all(|u| u[0] == 5.0 && u[1] == 5f64.to_radians()));
}

#[test]
fn waypoint_paths_visit_every_waypoint() {
    let points = vec![
        Vector2::new(0.0, 0.0),
        Vector2::new(30.0, 0.0),
        Vector2::new(30.0, 30.0),
        Vector2::new(0.0, 30.0),
    ];
    let w = World {
        name: "square".into(),
        landmarks: vec![Vector2::new(15.0, 15.0)],
        path: Path::Waypoints {
            points: points.clone(),
            step_length: 1.0,
            max_turn: 0.5,
            laps: 2,
            dt: 1.0,
        },
        motion: MotionModel::PaperStep(PaperStep::new(0.0, 0.0).unwrap()),
        sensor: RangeBearing::new(50.0, 0.0, 2.0 * PI, 0.0, 0.1, 0.01, Pose2::default()).unwrap(),
        steps: None,
        scan_at_start: false,
    };
    let s = w.simulate(0).unwrap();
    for p in &points {
        let closest = s
            .true_poses
            .iter()
            .map(|x| (x.position() - p).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(closest <= 1.0 + 1e-9, "waypoint {p} missed by {closest}");
    }
    // 2 laps of a 120 m square at 1 m a step (minus the start) take about 210-250 steps.
    assert!((200..260).contains(&s.steps()), "{} steps", s.steps());
}

#[test]
fn bad_worlds_are_refused() {
    let mut w = paper_world(PaperSim::One);
    w.steps = Some(0);
    assert!(w.simulate(0).is_err());
    w.steps = None;
    w.path = Path::Circle {
        center: Vector2::zeros(),
        radius: 1.0,
        step_length: 5.0,
        laps: 1.0,
        dt: 1.0,
    };
    assert!(w.simulate(0).is_err());
    assert!(PaperStep::new(-1.0, 0.0).is_err());
    assert!(RangeBearing::new(10.0, 20.0, PI, 0.0, 0.1, 0.1, Pose2::default()).is_err());
}

#[test]
fn dead_reckoning_is_exact_without_noise() {
    let s = paper_world(PaperSim::Noiseless).simulate(1).unwrap();
    let mut dr = build("dr", &Setup::of(&s), &EstimatorOptions::default()).unwrap();
    let r = run(dr.as_mut(), &s).unwrap();
    assert_eq!(r.poses.len(), 145);
    for (est, truth) in r.poses.iter().zip(&s.true_poses) {
        assert!(est.residual(truth).norm() < 1e-9);
    }
    assert!(r.pose_covs.iter().all(|p| p.amax() == 0.0));
    assert!(build("nope", &Setup::of(&s), &EstimatorOptions::default()).is_err());
}

#[test]
fn dead_reckoning_covariance_is_consistent() {
    // Low noise (σ_d = 0.1 m, σ_θ = 0.5°) so the linearization holds: the final-pose NEES
    // averaged over N = 300 seeds is χ²(3N)/N, whose 99.9% band is [2.66, 3.36].
    let mut w = paper_world(PaperSim::One);
    w.motion = MotionModel::PaperStep(PaperStep::new(0.1, 0.5f64.to_radians()).unwrap());
    let n = 300;
    let mut total = 0.0;
    for seed in 0..n {
        let s = w.simulate(seed).unwrap();
        let mut dr = build("dr", &Setup::of(&s), &EstimatorOptions::default()).unwrap();
        let r = run(dr.as_mut(), &s).unwrap();
        let e = r.poses[144].residual(&s.true_poses[144]);
        total += (e.transpose() * r.pose_covs[144].try_inverse().unwrap() * e)[0];
    }
    let mean = total / n as f64;
    assert!((2.66..=3.36).contains(&mean), "mean NEES {mean}");
}

#[test]
fn missed_detections_and_clutter_follow_their_rates() {
    // P_D = 0.7: of n landmarks in view, Binomial(n, 0.7) are read; λ = 3: Poisson(3) false
    // readings a scan, without ids, in view, their range density ∝ r (uniform in area), so
    // half of them fall inside r_½ = √((r₀² + r₁²) / 2). Bounds: 4σ of each count.
    let base = paper_world(PaperSim::One);
    let mut w = base.clone();
    w.sensor = w.sensor.with_detection(0.7, 3.0).unwrap();
    w.steps = Some(2000);
    let mut full = base.clone();
    full.steps = Some(2000);
    let (s, all) = (w.simulate(5).unwrap(), full.simulate(5).unwrap());
    let in_view: usize = all.scans.iter().map(|scan| scan.len()).sum();
    let detected: usize = s
        .scans
        .iter()
        .flatten()
        .filter(|z| z.landmark.is_some())
        .count();
    let n = in_view as f64;
    let sd = (n * 0.7 * 0.3).sqrt();
    assert!(
        (detected as f64 - 0.7 * n).abs() < 4.0 * sd,
        "{detected} of {in_view}"
    );
    let clutter: Vec<_> = s
        .scans
        .iter()
        .flatten()
        .filter(|z| z.landmark.is_none())
        .collect();
    let scans = s.scans.len() as f64;
    let mean = clutter.len() as f64 / scans;
    assert!(
        (mean - 3.0).abs() < 4.0 * (3.0 / scans).sqrt(),
        "clutter {mean} a scan"
    );
    let sensor = s.sensor;
    assert!(clutter.iter().all(|z| sensor.in_view(&z.z())));
    let half = ((sensor.min_range.powi(2) + sensor.max_range.powi(2)) / 2.0).sqrt();
    let inner = clutter.iter().filter(|z| z.range <= half).count() as f64;
    let m = clutter.len() as f64;
    assert!(
        (inner - 0.5 * m).abs() < 4.0 * (0.25 * m).sqrt(),
        "{inner} of {m} inside"
    );
}

#[test]
fn a_perfect_detector_leaves_the_simulation_as_it_was() {
    let w = paper_world(PaperSim::Two);
    let mut same = w.clone();
    same.sensor = same.sensor.with_detection(1.0, 0.0).unwrap();
    assert_eq!(w.simulate(9).unwrap(), same.simulate(9).unwrap());
    for (p, c) in [
        (0.0, 0.0),
        (1.5, 0.0),
        (f64::NAN, 0.0),
        (0.5, -1.0),
        (0.5, 1e5),
    ] {
        assert!(
            w.sensor.with_detection(p, c).is_err(),
            "P_D {p}, clutter {c}"
        );
    }
}

#[test]
fn the_start_scan_is_taken_at_x0_only_when_asked() {
    let paper = paper_world(PaperSim::Two);
    let plain = paper.simulate(4).unwrap();
    assert!(plain.start_scan.is_empty());
    let observed = World {
        scan_at_start: true,
        ..paper
    }
    .simulate(4)
    .unwrap();
    // x₀ sees exactly the landmarks in range; the rest (its own streams) is the run
    // without the start scan, bit for bit.
    let x0 = observed.true_poses[0];
    let expected: Vec<usize> = (0..81)
        .filter(|&i| (2.0..=25.0).contains(&(observed.landmarks[i] - x0.position()).norm()))
        .collect();
    let seen: Vec<usize> = observed
        .start_scan
        .iter()
        .map(|z| z.landmark.unwrap())
        .collect();
    assert!(!seen.is_empty());
    assert_eq!(seen, expected);
    for z in &observed.start_scan {
        let truth = observed
            .sensor
            .expected(&x0, &observed.landmarks[z.landmark.unwrap()]);
        assert!(
            (z.range - truth[0]).abs() < 5.0 * 0.2,
            "range {} vs {}",
            z.range,
            truth[0]
        );
    }
    assert_eq!(observed.true_poses, plain.true_poses);
    assert_eq!(observed.controls, plain.controls);
    assert_eq!(observed.scans, plain.scans);
}

#[test]
fn a_run_reports_the_start_scan_as_its_first_associations() {
    let world = World {
        scan_at_start: true,
        ..paper_world(PaperSim::One)
    };
    let s = world.simulate(2).unwrap();
    let options = EstimatorOptions {
        association: ramf_core::association::AssociationOptions {
            known_correspondences: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut ekf = build("ekf", &Setup::of(&s), &options).unwrap();
    let r = run(ekf.as_mut(), &s).unwrap();
    assert_eq!(r.associations.len(), s.steps() + 1);
    assert_eq!(r.associations[0].len(), s.start_scan.len());
    assert!(r.associations[0].iter().all(Option::is_some));
    // x₀ is known: the start scan maps its landmarks without moving the pose.
    assert!(r.poses[0].residual(&s.true_poses[0]).norm() < 1e-12);
    assert!(r.pose_covs[0].amax() < 1e-12);
}
