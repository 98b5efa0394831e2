//! Scenarios and the simulator.
//!
//! A [`World`] is what a user configures: landmarks, a commanded path, a motion model with
//! its noise, a sensor. [`World::simulate`] turns it into a [`Scenario`], the data every
//! estimator runs on: the true path follows the commands exactly, the odometry the
//! estimators receive is the command plus the model's control noise, and after each step
//! the sensor scans from the true pose. Motion and sensor noise come from separate
//! [`Stream`]s of the seed.
//!
//! The paper's world (Chung & Huang §V; RAMF.md §7): 81 landmarks on a 20 m grid over
//! [-80, 80]², a circle of 5 m steps turning 5° (72 steps a lap, 2 laps), a laser with
//! 25 m range, 2 m minimum range, 1° beams, σ_r = 0.2 m, σ_b = 1°.

use crate::error::{positive, Error, Result};
use crate::geometry::{wrap_angle, Pose2};
use crate::models::{Control, MotionModel, Observation, PaperStep, RangeBearing};
use crate::random::{generator, Stream};
use crate::spatial::Grid;
use nalgebra::Vector2;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The commanded path of the robot.
#[derive(Debug, Clone, PartialEq)]
pub enum Path {
    /// Steps of `step_length` along a circle through `center` of `radius`, counter-clockwise,
    /// starting at its lowest point; the heading of the first step bisects the first turn so
    /// the visited points lie on the circle.
    Circle {
        center: Vector2<f64>,
        radius: f64,
        step_length: f64,
        laps: f64,
        dt: f64,
    },
    /// Steps of `step_length` towards each waypoint in turn (turns limited to `max_turn`
    /// per step), the list repeated `laps` times; starts at the first waypoint facing the second.
    Waypoints {
        points: Vec<Vector2<f64>>,
        step_length: f64,
        max_turn: f64,
        laps: usize,
        dt: f64,
    },
    /// The commands themselves, from a given start pose.
    Controls {
        initial_pose: Pose2,
        controls: Vec<Control>,
    },
}

/// Everything needed to simulate: landmarks, path, motion model (with its noise), sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub name: String,
    pub landmarks: Vec<Vector2<f64>>,
    pub path: Path,
    pub motion: MotionModel,
    pub sensor: RangeBearing,
    /// Overrides the number of steps the path would give (truncating or extending it).
    pub steps: Option<usize>,
    /// Whether the sensor also scans at x₀, before the first control. The paper's runs
    /// (z₁ … z_T, RAMF.md §7) do not: the first step's heading error is then never
    /// observed and fixes the map's frame (docs/results.md).
    pub scan_at_start: bool,
}

/// A simulated (or recorded) run: ground truth and what the estimators see.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    /// True landmark positions; an observation's `landmark` indexes this list.
    pub landmarks: Vec<Vector2<f64>>,
    /// True poses x₀ … x_T (x₀ is known to the estimators); only x₀ for recorded data
    /// without ground truth.
    pub true_poses: Vec<Pose2>,
    /// Measured controls u₁ … u_T; u_k moves x_{k-1} to x_k.
    pub controls: Vec<Control>,
    /// Scans z₁ … z_T; z_k is taken at x_k.
    pub scans: Vec<Vec<Observation>>,
    /// The scan z₀ taken at x₀ before the first control; empty where the start is not
    /// observed (the paper's runs).
    pub start_scan: Vec<Observation>,
    pub motion: MotionModel,
    pub sensor: RangeBearing,
}

impl Scenario {
    /// Number of steps T.
    pub fn steps(&self) -> usize {
        self.controls.len()
    }

    /// The known start pose x₀.
    pub fn initial_pose(&self) -> Pose2 {
        self.true_poses[0]
    }

    /// Checks the shapes and values an estimator relies on.
    pub fn validate(&self) -> Result<()> {
        let t = self.controls.len();
        if t == 0 {
            return Err(Error::InvalidScenario("no steps".into()));
        }
        if self.scans.len() != t {
            return Err(Error::InvalidScenario(format!(
                "{} controls but {} scans",
                t,
                self.scans.len()
            )));
        }
        if self.true_poses.len() != 1 && self.true_poses.len() != t + 1 {
            return Err(Error::InvalidScenario(format!(
                "{} controls need 1 (the start) or {} true poses, got {}",
                t,
                t + 1,
                self.true_poses.len()
            )));
        }
        if self
            .controls
            .iter()
            .any(|u| u.iter().any(|v| !v.is_finite()))
        {
            return Err(Error::NonFinite { what: "controls" });
        }
        // Finite controls can still overflow the pose (1e308 m): dead reckoning shows it.
        let mut x = self.initial_pose();
        if !x.is_finite() {
            return Err(Error::NonFinite {
                what: "initial pose",
            });
        }
        for (k, u) in self.controls.iter().enumerate() {
            x = self.motion.apply(&x, u);
            if !x.in_world() {
                return Err(Error::InvalidScenario(format!(
                    "control {} ({}, {}, {}) takes the odometry path out of the world \
                     (a coordinate past 1e9 m)",
                    k + 1,
                    u[0],
                    u[1],
                    u[2]
                )));
            }
        }
        let scans = std::iter::once(&self.start_scan).chain(&self.scans);
        for (k, scan) in scans.enumerate() {
            validate_scan(scan).map_err(|e| Error::InvalidScenario(format!("scan {k}: {e}")))?;
            for z in scan {
                // Ids index the true landmarks where their positions are known.
                if let (Some(id), false) = (z.landmark, self.landmarks.is_empty()) {
                    if id >= self.landmarks.len() {
                        return Err(Error::InvalidScenario(format!(
                            "scan {k}: landmark id {} but only {} landmarks",
                            id,
                            self.landmarks.len()
                        )));
                    }
                }
            }
        }
        Ok(())
    }
}

/// Checks one scan: every range finite and > 0 (at zero range the bearing is undefined),
/// every bearing finite, no landmark id twice (one landmark gives one reading a scan).
pub fn validate_scan(scan: &[Observation]) -> Result<()> {
    for (m, z) in scan.iter().enumerate() {
        if !(z.range.is_finite() && z.bearing.is_finite()) || z.range <= 0.0 {
            return Err(Error::InvalidScenario(format!(
                "observation {m}: ({}, {}) is not a finite range > 0 and a finite bearing",
                z.range, z.bearing
            )));
        }
        if let Some(id) = z.landmark {
            if scan[..m].iter().any(|o| o.landmark == Some(id)) {
                return Err(Error::InvalidScenario(format!(
                    "observation {m}: landmark id {id} appears twice in one scan"
                )));
            }
        }
    }
    Ok(())
}

/// The three simulations of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PaperSim {
    /// Fig. 7: no motion noise.
    Noiseless,
    /// Sim I (Fig. 8): σ_d = 0.5 m, σ_θ = 2°.
    One,
    /// Sim II (Fig. 9): σ_d = 1 m, σ_θ = 10°.
    Two,
}

impl PaperSim {
    /// The scenario name used on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Noiseless => "paper-noiseless",
            Self::One => "paper-sim1",
            Self::Two => "paper-sim2",
        }
    }
}

/// The paper's world (RAMF.md §7) with a 360° field of view.
pub fn paper_world(sim: PaperSim) -> World {
    let (sigma_distance, sigma_turn_deg): (f64, f64) = match sim {
        PaperSim::Noiseless => (0.0, 0.0),
        PaperSim::One => (0.5, 2.0),
        PaperSim::Two => (1.0, 10.0),
    };
    let step_length = 5.0;
    let turn = 5f64.to_radians();
    let landmarks = (-4..=4)
        .flat_map(|i| (-4..=4).map(move |j| Vector2::new(20.0 * i as f64, 20.0 * j as f64)))
        .collect();
    World {
        name: sim.name().into(),
        landmarks,
        path: Path::Circle {
            center: Vector2::zeros(),
            radius: step_length / (2.0 * (0.5 * turn).sin()),
            step_length,
            laps: 2.0,
            dt: 1.0,
        },
        motion: MotionModel::PaperStep(PaperStep {
            sigma_distance,
            sigma_turn: sigma_turn_deg.to_radians(),
        }),
        sensor: RangeBearing {
            max_range: 25.0,
            min_range: 2.0,
            field_of_view: std::f64::consts::TAU,
            beam_resolution: 1f64.to_radians(),
            sigma_range: 0.2,
            sigma_bearing: 1f64.to_radians(),
            offset: Pose2::default(),
            detection_probability: 1.0,
            clutter_rate: 0.0,
            huber_threshold: None,
            landmark_radius: 0.0,
        },
        steps: None,
        scan_at_start: false,
    }
}

/// The next command of a waypoint follower at `x`, and whether the waypoint is reached.
fn steer_towards(
    motion: &MotionModel,
    x: &Pose2,
    target: &Vector2<f64>,
    step_length: f64,
    max_turn: f64,
    dt: f64,
) -> (Control, bool) {
    let to_target = target - x.position();
    let distance = to_target.norm().min(step_length);
    // Move first, then turn towards the target as seen from the new position.
    let (s, c) = x.theta.sin_cos();
    let after = x.position() + distance * Vector2::new(c, s);
    let rest = target - after;
    let reached = to_target.norm() <= step_length;
    let turn = if rest.norm() > 1e-9 {
        wrap_angle(rest[1].atan2(rest[0]) - x.theta).clamp(-max_turn, max_turn)
    } else {
        0.0
    };
    (motion.command(distance, turn, dt), reached)
}

/// The most steps a simulated run may have: a step holds its true pose, control and scan
/// (about 100 bytes and 24 more a reading), so 10⁷ steps take a gigabyte or more before
/// any estimator runs, and an estimator's own outputs as much again.
pub const MAX_STEPS: usize = 10_000_000;

/// Refuses `steps` (NaN included) past [`MAX_STEPS`], naming what gave them.
fn check_steps(what: &str, steps: f64) -> Result<()> {
    if steps.is_nan() || steps > MAX_STEPS as f64 {
        return Err(Error::TooLarge(format!(
            "{what}: {steps:.3e} steps; at most {MAX_STEPS} (about 1 GB of scenario): shorten \
             the path or lengthen its steps, or split the run"
        )));
    }
    Ok(())
}

/// A circle's turn per chord of `step_length` and its number of chords:
/// 2 asin(step / 2r) and round(laps 2π / turn).
fn circle_steps(radius: f64, step_length: f64, laps: f64) -> (f64, f64) {
    let turn = 2.0 * (0.5 * step_length / radius).asin();
    (turn, (laps * std::f64::consts::TAU / turn).round())
}

impl Path {
    /// Checks the path's numbers, and that it gives at most [`MAX_STEPS`] steps, before
    /// anything is allocated.
    pub fn validate(&self) -> Result<()> {
        match self {
            Path::Circle {
                center,
                radius,
                step_length,
                laps,
                dt,
            } => {
                if !(center[0].is_finite() && center[1].is_finite()) {
                    return Err(Error::NonFinite {
                        what: "path center",
                    });
                }
                positive("path radius", *radius)?;
                positive("path step_length", *step_length)?;
                positive("path laps", *laps)?;
                positive("path dt", *dt)?;
                if *step_length > 2.0 * radius {
                    return Err(Error::InvalidParameter {
                        name: "path step_length",
                        value: *step_length,
                        reason: "must be at most the circle's diameter",
                    });
                }
                check_steps("path laps", circle_steps(*radius, *step_length, *laps).1)
            }
            Path::Waypoints {
                points,
                step_length,
                max_turn,
                laps,
                dt,
            } => {
                positive("path step_length", *step_length)?;
                positive("path max_turn", *max_turn)?;
                positive("path dt", *dt)?;
                if points.len() < 2 || *laps == 0 {
                    return Err(Error::InvalidScenario(
                        "a waypoint path needs at least 2 points and 1 lap".into(),
                    ));
                }
                if points
                    .iter()
                    .any(|p| !(p[0].is_finite() && p[1].is_finite()))
                {
                    return Err(Error::NonFinite {
                        what: "path points",
                    });
                }
                let lap: f64 = points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
                let closing = (points[0] - points[points.len() - 1]).norm();
                let length = lap + (*laps as f64 - 1.0) * (lap + closing);
                // Each target costs a step at least; the path's length in steps bounds the rest.
                let steps = length / step_length + (*laps as f64) * points.len() as f64;
                check_steps("path (points, laps, step_length)", steps)
            }
            Path::Controls {
                initial_pose,
                controls,
            } => {
                if !initial_pose.to_vector().iter().all(|v| v.is_finite()) {
                    return Err(Error::NonFinite {
                        what: "path initial_pose",
                    });
                }
                check_steps("path controls", controls.len() as f64)
            }
        }
    }

    /// The start pose and the commanded controls.
    pub fn commands(&self, motion: &MotionModel) -> Result<(Pose2, Vec<Control>)> {
        self.validate()?;
        match self {
            Path::Circle {
                center,
                radius,
                step_length,
                laps,
                dt,
            } => {
                let (turn, steps) = circle_steps(*radius, *step_length, *laps);
                let steps = steps as usize; // validated: at most MAX_STEPS
                let start = Pose2::new(center[0], center[1] - radius, 0.5 * turn);
                Ok((start, vec![motion.command(*step_length, turn, *dt); steps]))
            }
            Path::Waypoints {
                points,
                step_length,
                max_turn,
                laps,
                dt,
            } => {
                let d = points[1] - points[0];
                let start = Pose2::new(points[0][0], points[0][1], d[1].atan2(d[0]));
                let targets: Vec<_> = (0..*laps)
                    .flat_map(|lap| points.iter().skip(if lap == 0 { 1 } else { 0 }))
                    .collect();
                let length: f64 = targets
                    .windows(2)
                    .map(|w| (w[1] - w[0]).norm())
                    .sum::<f64>()
                    + d.norm();
                // A follower that cannot reach its waypoint must still stop.
                let limit = (10 * (length / step_length).ceil() as usize + 10 * targets.len())
                    .min(MAX_STEPS);
                let mut x = start;
                let mut controls = Vec::new();
                let mut next = 0;
                while next < targets.len() && controls.len() < limit {
                    let (u, reached) =
                        steer_towards(motion, &x, targets[next], *step_length, *max_turn, *dt);
                    x = motion.apply(&x, &u);
                    controls.push(u);
                    if reached {
                        next += 1;
                    }
                }
                Ok((start, controls))
            }
            Path::Controls {
                initial_pose,
                controls,
            } => Ok((*initial_pose, controls.clone())),
        }
    }
}

impl World {
    /// Simulates the world with the given seed.
    pub fn simulate(&self, seed: u64) -> Result<Scenario> {
        let (start, mut commands) = self.path.commands(&self.motion)?;
        if let Some(steps) = self.steps {
            if steps == 0 {
                return Err(Error::InvalidScenario("steps must be at least 1".into()));
            }
            check_steps("steps", steps as f64)?;
            if commands.is_empty() {
                return Err(Error::InvalidScenario("the path gives no commands".into()));
            }
            // Repeat the path's commands cyclically (a circle goes round again).
            commands = commands.iter().cycle().take(steps).copied().collect();
        }
        if commands.is_empty() {
            return Err(Error::InvalidScenario("the path gives no steps".into()));
        }
        let mut motion_rng = generator(seed, Stream::Motion);
        let mut sensor_rng = generator(seed, Stream::Sensor);
        let mut clutter_rng = generator(seed, Stream::Clutter);
        let sigmas = self.motion.control_sigmas();
        let mut true_poses = Vec::with_capacity(commands.len() + 1);
        let mut controls = Vec::with_capacity(commands.len());
        let mut scans = Vec::with_capacity(commands.len());
        // Candidates from a grid index (sorted ids, so the sensor noise is drawn in the same
        // order as over the whole list): scans cost O(landmarks in reach), not O(K).
        let mut index = Grid::new(self.sensor.max_range.max(1.0));
        for (id, f) in self.landmarks.iter().enumerate() {
            index.insert(id, f);
        }
        let reach = self.sensor.max_range + self.sensor.offset.position().norm();
        let scan_at = |x: &Pose2, noise: &mut ChaCha8Rng, clutter: &mut ChaCha8Rng| {
            let near = index.near(&x.position(), reach);
            let hidden = match self.sensor.landmark_radius > 0.0 {
                true => self.sensor.hidden(
                    &near
                        .iter()
                        .map(|&id| self.sensor.expected(x, &self.landmarks[id]))
                        .collect::<Vec<_>>(),
                ),
                false => vec![false; near.len()],
            };
            let mut scan: Vec<Observation> = near
                .into_iter()
                .zip(hidden)
                .filter(|&(_, hidden)| !hidden)
                .filter_map(|(id, _)| {
                    self.sensor
                        .observe(x, &self.landmarks[id], noise)
                        .map(|z| Observation {
                            range: z[0],
                            bearing: z[1],
                            landmark: Some(id),
                        })
                })
                .collect();
            scan.extend(
                self.sensor
                    .clutter(clutter)
                    .into_iter()
                    .map(|z| Observation {
                        range: z[0],
                        bearing: z[1],
                        landmark: None,
                    }),
            );
            scan
        };
        let mut x = start;
        true_poses.push(x);
        // Its own streams: the scans after it are the same with and without it.
        let start_scan = if self.scan_at_start {
            let mut noise = generator(seed, Stream::StartScan);
            scan_at(&x, &mut noise, &mut generator(seed, Stream::StartClutter))
        } else {
            Vec::new()
        };
        for u in &commands {
            x = self.motion.apply(&x, u);
            true_poses.push(x);
            let noise = sigmas.map(|s| s * motion_rng.sample::<f64, _>(StandardNormal));
            controls.push(u + noise);
            scans.push(scan_at(&x, &mut sensor_rng, &mut clutter_rng));
        }
        Ok(Scenario {
            name: self.name.clone(),
            landmarks: self.landmarks.clone(),
            true_poses,
            controls,
            scans,
            start_scan,
            motion: self.motion,
            sensor: self.sensor,
        })
    }
}
