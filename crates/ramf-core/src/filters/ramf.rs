//! The Relative-Absolute Map Filter (Chung & Huang, §III-IV, Fig. 2; RAMF.md §1-6):
//! RAMF = AMF (a UGPF for the pose with ONE absolute map, `ugpf` + `amf`) + RMF (a Kalman
//! filter per landmark-pair distance, `rmf`) + their fusion by a UKF (`fusion`).
//!
//! One step: the UGPF predicts the pose; the scan is associated against the map (fused
//! with the relative map for the landmarks in view every `fusion_every` steps, and as a
//! whole when a loop closes); the UGPF corrects the pose with the associated readings; the
//! absolute map is updated from the corrected pose belief; every pair of readings of the
//! scan updates the relative map. The output map is the whole-map fusion. With the
//! sensor's Huber threshold a reading enters all of these with the R its association's
//! innovation gives ([`crate::models::RangeBearing::robust_noise`]).
//!
//! Two profiles: [`RamfOptions::paper`] is the method as printed, each open point at its
//! most literal reading; [`RamfOptions::repaired`] keeps the architecture and fixes the
//! faults RAMF.md §9 measured (weight collapse, an overconfident map).

use super::amf::{AbsoluteMap, MapUpdate, WindowConditional};
use super::fusion::{self, Fused, PairMeasurement, Rigidity};
use super::rmf::{Link, RelativeMap};
use super::scan_fusion::{self, ScanPoint};
use super::ugpf::{PoseUpdate, Prediction, Sighting, Ugpf, UgpfOptions};
use super::{Estimate, Estimator, EstimatorOptions, LandmarkEstimate, Paired, Setup, UpdateReport};
use crate::association::{Decision, Frontend};
use crate::error::{Error, Result};
use crate::gaussian::raise_to;
use crate::geometry::Pose2;
use crate::jcbb::Correlations;
use crate::models::{Control, Observation, RangeBearing};
use crate::unscented::UnscentedParameters;
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector2};
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Which scans feed which map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanSplit {
    /// Every scan feeds both maps (RAMF.md §4: the correlation this creates measured
    /// harmless, relative-map NEES ≈ 1).
    Shared,
    /// Even steps feed the absolute map, odd steps the relative map (the paper's
    /// suggestion against correlation; halves each map's information).
    Alternate,
}

/// When the relative map is fused into the absolute one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FusionSchedule {
    /// The landmarks in view every `fusion_every` steps (for association), the whole map
    /// when a loop closes and at the end.
    Loop,
    /// The whole map every `fusion_every` steps and at the end.
    Periodic,
    /// Once, at the end.
    End,
    /// Never: the output map is the absolute map.
    Never,
}

/// What the absolute map does with a fusion's result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feedback {
    /// Keep its own estimates (the paper): the fused map is the output and the
    /// association map.
    Retain,
    /// Take the fused estimates in place of its own, where the fused pair graph is rigid
    /// (the scans chained by the odometry always are).
    Replace,
}

/// What the whole-map fusions fuse with the absolute map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FusionModel {
    /// The relative map's per-pair distances by the UKF of eqs. 10-21 (the paper).
    Distances,
    /// Every scan kept whole, its pose marginalized, by Gauss-Newton in information form
    /// ([`super::scan_fusion`], RAMF.md §9's lever); the partial fusions of the landmarks
    /// in view keep to the distances.
    Scans,
    /// The scans chained by the odometry between them, so that the shape is rigid where
    /// the scans alone leave it flexible ([`super::scan_fusion::chained_fusion`], the RAMF
    /// issue's lever (a)); every scan of one reading or more is kept.
    ScansOdometry,
    /// `Scans` for the fusions during the run (the association map), `ScansOdometry` for
    /// the output map only: the chain's shape at the cost of one chained solve a run, the
    /// association unchanged.
    ScansOdometryOutput,
}

impl FusionModel {
    /// Whether the relative map keeps the odometry between its scans.
    fn chains(self) -> bool {
        matches!(self, Self::ScansOdometry | Self::ScansOdometryOutput)
    }
}

/// Which landmarks a fusion takes, and what its result is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Extent {
    /// The landmarks in view: a partial fusion, for this step's association.
    InView,
    /// The whole confirmed map, during the run (at a loop closure, or periodic).
    Whole,
    /// The whole confirmed map, for the output.
    Output,
}

/// RAMF's settings beyond [`EstimatorOptions`]; their keys and user-facing documentation:
/// [`crate::options::RAMF_FIELDS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RamfOptions {
    pub prediction: Prediction,
    /// Redraw the particles from N(x̂, P) when N_eff falls below this fraction of N.
    pub redraw_below: Option<f64>,
    /// Eigenvalue floor of the pose covariance [m², rad²].
    pub covariance_floor: f64,
    /// UKF scaling of the importance density and the map updates (≤ 5 states).
    pub unscented: UnscentedParameters,
    pub map_update: MapUpdate,
    pub pose_update: PoseUpdate,
    /// After the pose update, raise P to at least the pose covariance of the sighted
    /// landmark whose best sighting was the most certain (the floor at re-entry).
    pub pose_floor: bool,
    /// The pose floor takes only the landmarks unseen for at least this many steps (re-entry);
    /// 0 takes every landmark sighted.
    pub pose_floor_gap: u64,
    pub scan_split: ScanSplit,
    pub fusion: FusionSchedule,
    pub fusion_model: FusionModel,
    /// Under the scan models, the newest scans kept per landmark (bounds memory and
    /// fusion cost on long runs; a reading's error shrinks like 1/√n, so past 50 scans
    /// a landmark's shape gains little).
    pub scans_per_landmark: usize,
    /// Steps between partial (or periodic) fusions.
    pub fusion_every: u64,
    /// A landmark unseen for this many steps and seen again closes a loop.
    pub loop_gap: u64,
    /// Under `MapUpdate::Correlated`, a landmark unseen for this many steps leaves the
    /// window; None keeps every landmark in it.
    pub window_steps: Option<u64>,
    pub feedback: Feedback,
    /// UKF scaling of the fusion (n = 2K states: α small keeps the points near the mean).
    pub fusion_unscented: UnscentedParameters,
    /// Leave out pairs whose innovation exceeds this many σ; None keeps every pair.
    pub fusion_gate_sigmas: Option<f64>,
}

impl RamfOptions {
    fn common(known_correspondences: bool) -> Self {
        Self {
            prediction: Prediction::Retained,
            redraw_below: None,
            covariance_floor: 1e-9,
            unscented: UnscentedParameters {
                alpha: 1.0,
                beta: 2.0,
                kappa: 0.0,
            },
            map_update: MapUpdate::Independent,
            pose_update: PoseUpdate::Bayes,
            pose_floor: false,
            pose_floor_gap: 0,
            scan_split: ScanSplit::Shared,
            fusion: FusionSchedule::Loop,
            fusion_model: FusionModel::Distances,
            scans_per_landmark: 50,
            fusion_every: 5,
            loop_gap: 20,
            window_steps: Some(20),
            feedback: Feedback::Retain,
            fusion_unscented: UnscentedParameters {
                alpha: 1e-3,
                beta: 2.0,
                kappa: 0.0,
            },
            // A 3σ gate measured harmful with known correspondences (RAMF.md §6).
            fusion_gate_sigmas: (!known_correspondences).then_some(3.0),
        }
    }

    /// The method as printed: retained particles with no redraw, independent landmark
    /// updates, shared scans, fusion with the map retained.
    pub fn paper(known_correspondences: bool) -> Self {
        Self::common(known_correspondences)
    }

    /// Checks the ranges of the numeric settings.
    pub fn validate(&self) -> Result<()> {
        use crate::error::Error;
        crate::error::at_least_one("fusion_every", self.fusion_every)?;
        crate::error::at_least_one("scans_per_landmark", self.scans_per_landmark as u64)?;
        if let Some(f) = self.redraw_below {
            if !(f > 0.0 && f <= 1.0) {
                return Err(Error::InvalidParameter {
                    name: "redraw_below",
                    value: f,
                    reason: "must be in (0, 1]",
                });
            }
        }
        if let Some(g) = self.fusion_gate_sigmas {
            crate::error::positive("fusion_gate_sigmas", g)?;
        }
        crate::error::positive("covariance_floor", self.covariance_floor)?;
        if self.map_update == MapUpdate::Correlated {
            // Both would overwrite a landmark or the pose without its cross-covariances.
            let clash = match (self.pose_update, self.feedback) {
                (PoseUpdate::Intersection, _) => Some("pose_update = \"intersection\""),
                (_, Feedback::Replace) => Some("feedback = \"replace\""),
                _ => None,
            };
            if let Some(clash) = clash {
                return Err(Error::InvalidOption {
                    key: "map_update".into(),
                    message: format!("\"correlated\" cannot be combined with {clash}"),
                });
            }
        }
        self.unscented.validate("unscented")?;
        let f = self.fusion_unscented;
        f.validate("fusion_unscented")?;
        if f.beta < f.alpha * f.alpha {
            return Err(Error::InvalidOption {
                key: "fusion_unscented".into(),
                message: format!("beta must be >= alpha² (got beta = {})", f.beta),
            });
        }
        Ok(())
    }

    /// The repaired default (measured in docs/ramf.md): whole-map fusions with the scans
    /// kept whole. The other repairs lost on the evaluation grid and are options: the
    /// ESS-triggered redraw (`redraw_below`), the landmark floor (`MapUpdate::Floor`), the
    /// fused map fed back (`Feedback::Replace`) and the pose floor (`pose_floor`; set, it
    /// acts at re-entries: landmarks unseen for `loop_gap` steps).
    pub fn repaired(known_correspondences: bool) -> Self {
        let common = Self::common(known_correspondences);
        Self {
            pose_floor_gap: common.loop_gap,
            fusion_model: FusionModel::Scans,
            ..common
        }
    }
}

/// The scan's readings paired with landmarks, in the scan's order, each with its noise.
fn sighted(scan: &[Observation], decisions: &[Decision], noise: &[Matrix2<f64>]) -> Vec<Paired> {
    scan.iter()
        .zip(decisions.iter().zip(noise))
        .filter_map(|(obs, (d, noise))| match d {
            Decision::Landmark(id) => Some(Paired {
                landmark: *id,
                z: obs.z(),
                noise: *noise,
            }),
            _ => None,
        })
        .collect()
}

/// Landmark estimates (mean, covariance) by id.
type LandmarkMap = BTreeMap<usize, (Vector2<f64>, Matrix2<f64>)>;

/// The UGPF's Gaussian belief and the (fused) absolute map as JCBB reads them: one pose
/// covariance shared by every reading, each landmark with its own, correlated with the pose
/// only under `MapUpdate::Correlated` (else the absolute map is kept independent of the
/// pose, RAMF.md §4).
struct MapCorrelations<'a> {
    ramf: &'a Ramf,
    overlay: &'a LandmarkMap,
    pose: (Pose2, Matrix3<f64>),
}

impl Correlations for MapCorrelations<'_> {
    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        self.pose
    }
    fn landmark_mean(&self, id: usize) -> Vector2<f64> {
        self.ramf.estimate_of(self.overlay, id).0
    }
    fn landmark_cov(&self, id: usize) -> Matrix2<f64> {
        self.ramf.estimate_of(self.overlay, id).1
    }
    fn pose_landmark(&self, id: usize) -> Matrix3x2<f64> {
        self.ramf.amf.landmarks[&id].pose_cross
    }
    fn between(&self, a: usize, b: usize) -> Matrix2<f64> {
        self.ramf.amf.between(a, b)
    }
    fn independent(&self) -> bool {
        self.ramf.ramf.map_update != MapUpdate::Correlated
    }
}

/// What a fusion of some landmarks gave.
struct Fusion {
    /// The fused estimates of those landmarks.
    map: LandmarkMap,
    /// Pairs (distance model) or scan readings (scan model) its gate left out.
    gated: usize,
    /// Under `Feedback::Replace`, whether the pair graph was rigid (only then do the
    /// distances fix the shape); false otherwise.
    rigid: bool,
}

/// RAMF: UGPF + absolute map + relative map + fusion.
pub struct Ramf {
    name: &'static str,
    setup: Setup,
    options: EstimatorOptions,
    ramf: RamfOptions,
    noise: Matrix2<f64>,
    frontend: Frontend,
    ugpf: Ugpf,
    amf: AbsoluteMap,
    rmf: RelativeMap,
    landmark_of_truth: HashMap<usize, usize>,
    step: u64,
    /// Fusions run (partial and whole).
    pub fusions: usize,
    /// Pairs (or scan readings) left out by the fusion gate, over all fusions.
    pub gated: usize,
    /// The last scan saw again a landmark unseen for `loop_gap` steps.
    loop_closed: bool,
    /// Loop closures detected.
    pub loop_closures: usize,
    /// The step of the last one.
    last_loop_closure: Option<u64>,
    /// Times the pose floor raised the pose covariance.
    pub pose_floor_events: usize,
    /// Whole-map scan fusions that fell back to the distances (numerically flexible).
    scan_fusion_fallbacks: AtomicUsize,
}

impl Ramf {
    /// RAMF with the given profile (`name` is what the command line calls it).
    pub fn new(
        name: &'static str,
        setup: Setup,
        options: EstimatorOptions,
        ramf: RamfOptions,
    ) -> Result<Self> {
        let options = options.for_filter(&setup.sensor)?;
        ramf.validate()?;
        let ugpf = Ugpf::new(
            UgpfOptions {
                particles: options.particles,
                prediction: ramf.prediction,
                redraw_below: ramf.redraw_below,
                covariance_floor: ramf.covariance_floor,
                unscented: ramf.unscented,
                pose_update: ramf.pose_update,
            },
            options.seed,
            setup.initial_pose,
        );
        let noise = setup.sensor.noise_covariance(options.bearing_quantization);
        Ok(Self {
            name,
            noise,
            frontend: Frontend::new(options.association, setup.sensor, noise),
            amf: AbsoluteMap::new(
                setup.sensor.max_range.max(1.0),
                ramf.map_update,
                ramf.window_steps,
                setup.initial_pose,
            ),
            rmf: match ramf.fusion_model {
                FusionModel::Distances => RelativeMap::new(0),
                FusionModel::Scans => RelativeMap::new(ramf.scans_per_landmark),
                FusionModel::ScansOdometry | FusionModel::ScansOdometryOutput => {
                    RelativeMap::chained(ramf.scans_per_landmark)
                }
            },
            landmark_of_truth: HashMap::new(),
            ugpf,
            setup,
            options,
            ramf,
            step: 0,
            fusions: 0,
            gated: 0,
            loop_closed: false,
            loop_closures: 0,
            last_loop_closure: None,
            pose_floor_events: 0,
            scan_fusion_fallbacks: AtomicUsize::new(0),
        })
    }

    /// The relative map (for tests and diagnostics).
    pub fn relative_map(&self) -> &RelativeMap {
        &self.rmf
    }

    /// The absolute map before fusion.
    pub fn absolute_map(&self) -> &AbsoluteMap {
        &self.amf
    }

    fn confirmed(&self) -> Vec<usize> {
        let known = self.options.association.known_correspondences;
        self.amf
            .landmarks
            .iter()
            .filter(|(_, l)| l.track.confirmed(&self.options.tracks, known))
            .map(|(id, _)| *id)
            .collect()
    }

    /// The fusion problem over the landmarks `ids` (sorted): their means, covariances and
    /// the relative map's pairs among them.
    fn problem(
        &self,
        ids: &[usize],
    ) -> (Vec<Vector2<f64>>, Vec<Matrix2<f64>>, Vec<PairMeasurement>) {
        let index: HashMap<usize, usize> = ids.iter().enumerate().map(|(k, id)| (*id, k)).collect();
        let pairs = self
            .rmf
            .among(ids)
            .into_iter()
            .map(|((i, j), d)| PairMeasurement {
                a: index[&i],
                b: index[&j],
                distance: d.mean,
                var: d.var,
            })
            .collect();
        let means = ids.iter().map(|id| self.amf.landmarks[id].mean).collect();
        let covs = ids.iter().map(|id| self.amf.landmarks[id].cov).collect();
        (means, covs, pairs)
    }

    /// A scan fusion's result, None where its information matrix is not definite —
    /// generically rigid but numerically near-flexible (collinear landmarks, wrong
    /// associations); the distances fuse then, and the fallback is counted.
    fn definite(&self, fused: Result<Fused>) -> Result<Option<Fused>> {
        match fused {
            Ok(fused) => Ok(Some(fused)),
            Err(Error::NotPositiveDefinite { .. }) => {
                self.scan_fusion_fallbacks.fetch_add(1, Ordering::Relaxed);
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// The kept scans' readings of the landmarks `ids`, each landmark by its place in `ids`
    /// (a scan may be left with none).
    fn scans_among(&self, ids: &[usize]) -> Vec<Vec<ScanPoint>> {
        let index: HashMap<usize, usize> = ids.iter().enumerate().map(|(k, id)| (*id, k)).collect();
        self.rmf
            .scans
            .iter()
            .map(|scan| {
                scan.iter()
                    .filter_map(|p| {
                        index
                            .get(&p.landmark)
                            .map(|&k| ScanPoint { landmark: k, ..*p })
                    })
                    .collect()
            })
            .collect()
    }

    /// Fuses the landmarks `ids` (sorted; their `extent`), None without pairs (unless
    /// chained: the odometry relates scans of one reading).
    /// The scan model needs the rigidity too (the scans are the pair graph's cliques): a
    /// flexible graph leaves shape the scans do not fix, and the distances fuse it then.
    fn fuse(&self, ids: &[usize], extent: Extent) -> Result<Option<Fusion>> {
        let (means, covs, pairs) = self.problem(ids);
        let model = self.ramf.fusion_model;
        let chained = match extent {
            Extent::InView => false,
            Extent::Whole => model == FusionModel::ScansOdometry,
            Extent::Output => model.chains(),
        };
        if pairs.is_empty() && !chained {
            return Ok(None);
        }
        let scans_model = extent != Extent::InView
            && matches!(model, FusionModel::Scans | FusionModel::ScansOdometryOutput);
        // The gate in σ: a reading's Mahalanobis distance (2 dof).
        let gate = self.ramf.fusion_gate_sigmas.map(|g| g * g);
        let by_chain = if chained {
            let chain = self.rmf.chain.as_ref().expect("a chained relative map");
            let scans = self.scans_among(ids);
            self.definite(scan_fusion::chained_fusion(
                &means,
                &covs,
                &scans,
                &chain.links,
                &chain.starts,
                gate,
            ))?
        } else {
            None
        };
        let (by_scans, graph_rigid) = match by_chain {
            // Chained, the shape is rigid whatever the pair graph: no pebble game.
            Some(fused) => (Some(fused), true),
            None => {
                // The pebble game only where its answer is used: the scan model and the
                // feedback.
                let graph_rigid = (scans_model || self.ramf.feedback == Feedback::Replace)
                    && fusion::rigidity(means.len(), &pairs).rigid();
                let by_scans = if scans_model && graph_rigid {
                    let mut scans = self.scans_among(ids);
                    scans.retain(|scan| scan.len() >= 2);
                    self.definite(scan_fusion::shape_fusion(&means, &covs, &scans, gate))?
                } else {
                    None
                };
                (by_scans, graph_rigid)
            }
        };
        let fused = match by_scans {
            Some(fused) => fused,
            None if pairs.is_empty() => return Ok(None),
            None => fusion::fuse(
                &self.ramf.fusion_unscented,
                &means,
                &covs,
                &pairs,
                self.ramf.fusion_gate_sigmas,
            )?,
        };
        let rigid = self.ramf.feedback == Feedback::Replace && graph_rigid;
        let map = ids
            .iter()
            .zip(fused.means.into_iter().zip(fused.covs))
            .map(|(id, mc)| (*id, mc))
            .collect();
        Ok(Some(Fusion {
            map,
            gated: fused.gated,
            rigid,
        }))
    }

    /// The rigidity of the whole confirmed map's pair graph.
    pub fn rigidity(&self) -> Rigidity {
        let (means, _, pairs) = self.problem(&self.confirmed());
        fusion::rigidity(means.len(), &pairs)
    }

    /// The confirmed landmarks predicted in view from the current pose mean, sorted.
    fn in_view(&self) -> Vec<usize> {
        let (x, _) = self.ugpf.belief();
        let sensor = &self.setup.sensor;
        let known = self.options.association.known_correspondences;
        let mut ids: Vec<usize> = self
            .amf
            .near(&x.position(), sensor.max_range)
            .into_iter()
            .filter(|id| {
                let l = &self.amf.landmarks[id];
                l.track.confirmed(&self.options.tracks, known)
                    && sensor.in_view(&sensor.expected(&x, &l.mean))
            })
            .collect();
        ids.sort_unstable();
        ids
    }

    /// Runs the fusion the schedule asks for at this step, if any, and writes it back into
    /// the absolute map under `Feedback::Replace` where the pair graph is rigid. Returns
    /// the fused estimates (empty without a fusion): this step's association map is the
    /// absolute map overlaid with them.
    fn run_scheduled_fusion(&mut self) -> Result<LandmarkMap> {
        let due = self.step % self.ramf.fusion_every == 0;
        let ids: Option<(Vec<usize>, Extent)> = match self.ramf.fusion {
            FusionSchedule::Loop if self.loop_closed => Some((self.confirmed(), Extent::Whole)),
            FusionSchedule::Loop if due => Some((self.in_view(), Extent::InView)),
            FusionSchedule::Periodic if due => Some((self.confirmed(), Extent::Whole)),
            _ => None,
        };
        self.loop_closed = false;
        let mut overlay = BTreeMap::new();
        if let Some((ids, extent)) = ids.filter(|(ids, _)| ids.len() >= 2) {
            if let Some(fusion) = self.fuse(&ids, extent)? {
                self.fusions += 1;
                self.gated += fusion.gated;
                // A flexible pair graph leaves some shape unconstrained: keep the map then.
                if self.ramf.feedback == Feedback::Replace && fusion.rigid {
                    for (id, (m, c)) in &fusion.map {
                        self.amf.set(*id, *m, *c);
                    }
                }
                overlay = fusion.map;
            }
        }
        Ok(overlay)
    }

    fn estimate_of(&self, overlay: &LandmarkMap, id: usize) -> (Vector2<f64>, Matrix2<f64>) {
        overlay.get(&id).copied().unwrap_or_else(|| {
            let l = &self.amf.landmarks[&id];
            (l.mean, l.cov)
        })
    }

    fn correlated(&self) -> bool {
        self.ramf.map_update == MapUpdate::Correlated
    }

    /// Step 1: the scan's decisions against the map of this step, and the noise each
    /// reading enters with (the sensor's R, robust to its tails from the same innovation).
    /// The search runs on the absolute map before the scheduled fusion (which may move it),
    /// the scores on the fused estimates, from the predicted pose belief.
    fn associate(&mut self, scan: &[Observation]) -> Result<(Vec<Decision>, Vec<Matrix2<f64>>)> {
        let (x, p_x) = self.ugpf.belief();
        let near = self
            .frontend
            .search(scan, &x, &p_x, self.amf.max_trace, |c, r| {
                self.amf.near(c, r)
            });
        let overlay = self.run_scheduled_fusion()?;
        let sensor = self.setup.sensor;
        let correlations = MapCorrelations {
            ramf: self,
            overlay: &overlay,
            pose: (x, p_x),
        };
        let innovation = |id: usize, z: &Vector2<f64>| {
            let (f, p_f) = self.estimate_of(&overlay, id);
            let (h_x, h_f) = sensor.jacobians(&x, &f);
            let cross = h_x * self.amf.landmarks[&id].pose_cross * h_f.transpose();
            let s = h_x * p_x * h_x.transpose()
                + h_f * p_f * h_f.transpose()
                + cross
                + cross.transpose()
                + self.noise;
            (RangeBearing::residual(z, &sensor.expected(&x, &f)), s)
        };
        let decisions = self.frontend.decide(
            scan,
            &self.landmark_of_truth,
            &near,
            &correlations,
            |id, z| Ok(innovation(id, z)),
        )?;
        let noise = scan
            .iter()
            .zip(&decisions)
            .map(|(obs, d)| match d {
                Decision::Landmark(id) if sensor.huber_threshold.is_some() => {
                    let (nu, s) = innovation(*id, &obs.z());
                    sensor.robust_noise(&self.noise, &nu, &s)
                }
                _ => self.noise,
            })
            .collect();
        Ok((decisions, noise))
    }

    /// Step 2: the UGPF's update with the associated readings, then (if set) the pose floor
    /// from the best-placed landmark seen. Under `MapUpdate::Correlated` the readings are
    /// weighed jointly with the window's conditional on the prior pose, returned for the map
    /// update.
    fn correct_pose(&mut self, sighted: &[Paired]) -> Result<Option<WindowConditional>> {
        let given = if self.correlated() {
            let ids: Vec<usize> = sighted.iter().map(|p| p.landmark).collect();
            self.amf.refresh_window(self.step, &ids);
            let given = self.amf.conditional()?;
            let joint = given.sightings(sighted)?;
            self.ugpf.update_joint(&self.setup.sensor, &joint)?;
            Some(given)
        } else {
            let sightings: Vec<Sighting> = sighted
                .iter()
                .map(|p| {
                    let l = &self.amf.landmarks[&p.landmark];
                    Sighting {
                        z: p.z,
                        landmark: l.mean,
                        landmark_cov: l.cov,
                        noise: p.noise,
                    }
                })
                .collect();
            self.ugpf.update(&self.setup.sensor, &sightings)?;
            None
        };
        if !self.ramf.pose_floor {
            return Ok(given);
        }
        // `last_seen` is still the sighting before this scan's (the map updates after).
        let gap = self.ramf.pose_floor_gap;
        let floor = sighted
            .iter()
            .map(|p| &self.amf.landmarks[&p.landmark])
            .filter(|l| l.last_seen + gap <= self.step)
            .map(|l| l.pose_floor)
            .min_by(|a, b| a.trace().total_cmp(&b.trace()));
        if let Some(floor) = floor {
            let (x, p) = self.ugpf.belief();
            let raised = raise_to(&p, &floor);
            if raised != p {
                self.pose_floor_events += 1;
                self.ugpf.set_belief(x, raised)?;
            }
        }
        Ok(given)
    }

    /// Step 3: the absolute map from the corrected pose belief — updates (under
    /// `MapUpdate::Correlated` the window's, `given` its conditional), new landmarks, loop
    /// detection. Returns each reading's landmark.
    fn update_absolute_map(
        &mut self,
        scan: &[Observation],
        decisions: &[Decision],
        noise: &[Matrix2<f64>],
        sighted: &[Paired],
        given: Option<&WindowConditional>,
    ) -> Result<Vec<Option<usize>>> {
        let sensor = self.setup.sensor;
        let (x, p_x) = self.ugpf.belief();
        if let Some(given) = given {
            for p in sighted {
                self.detect_loop_closure(p.landmark);
            }
            self.amf.update_window(
                &self.ramf.unscented,
                &sensor,
                given,
                &x,
                &p_x,
                sighted,
                self.step,
            )?;
        }
        let mut associations = vec![None; scan.len()];
        for (m, (obs, d)) in scan.iter().zip(decisions).enumerate() {
            let z = obs.z();
            associations[m] = match d {
                Decision::Landmark(id) => {
                    if given.is_none() {
                        self.detect_loop_closure(*id);
                        self.amf.update(
                            &self.ramf.unscented,
                            &sensor,
                            &x,
                            &p_x,
                            *id,
                            &z,
                            &noise[m],
                            self.step,
                        )?;
                    }
                    if let Some(l) = self.amf.landmarks.get_mut(id) {
                        l.track.seen(&self.options.tracks);
                    }
                    Some(*id)
                }
                Decision::New => {
                    let id = self.amf.initialize(
                        &self.ramf.unscented,
                        &sensor,
                        &x,
                        &p_x,
                        &z,
                        &self.noise,
                        self.step,
                    )?;
                    self.frontend.started(&mut self.landmark_of_truth, obs, id);
                    Some(id)
                }
                Decision::Discard => None,
            };
        }
        Ok(associations)
    }

    /// One control's odometry between the sensor's poses: o⁻¹ ⊕ f(0, u) ⊕ o (o the
    /// mounting offset; every motion model here is SE(2)-equivariant), its covariance
    /// J Q Jᵀ with Q = J_u M J_uᵀ at the identity.
    fn sensor_step(&self, control: &Control) -> Link {
        let identity = Pose2::new(0.0, 0.0, 0.0);
        let motion = &self.setup.motion;
        let (_, j_u) = motion.jacobians(&identity, control);
        let step = Link::step(
            motion.apply(&identity, control),
            &motion.process_noise(&j_u),
        );
        let o = self.setup.sensor.offset;
        let to_sensor = |pose: Pose2| Link {
            delta: pose,
            cov: Matrix3::zeros(),
        };
        to_sensor(o.inverse()).then(&step).then(&to_sensor(o))
    }

    /// A loop closes when a landmark unseen for `loop_gap` steps is seen again; one closure
    /// is fused, then `loop_gap` steps pass before the next (a revisit re-finds old
    /// landmarks at every step).
    fn detect_loop_closure(&mut self, id: usize) {
        if self.amf.landmarks[&id].last_seen + self.ramf.loop_gap < self.step
            && self
                .last_loop_closure
                .is_none_or(|s| s + self.ramf.loop_gap < self.step)
        {
            self.loop_closed = true;
            self.loop_closures += 1;
            self.last_loop_closure = Some(self.step);
        }
    }

    /// Step 5: landmarks in view that were not seen record a miss, and go from both maps
    /// when the track policy says so.
    fn drop_unseen(&mut self, associations: &[Option<usize>]) {
        let (x, p_x) = self.ugpf.belief();
        let policy = self.options.tracks;
        let near = match self.frontend.known_correspondences() {
            true => Vec::new(),
            false => self.amf.near(&x.position(), self.setup.sensor.max_range),
        };
        let landmarks = near.into_iter().map(|id| {
            let l = &self.amf.landmarks[&id];
            (id, l.mean, l.cov, l.track)
        });
        let seen = |id: usize| associations.contains(&Some(id));
        for (id, in_view) in self
            .frontend
            .unseen_in_view(&policy, &x, &p_x, landmarks, seen)
        {
            let l = self
                .amf
                .landmarks
                .get_mut(&id)
                .expect("indexed landmark exists");
            if l.track.missed(&policy, false, in_view) {
                self.amf.remove(id);
                self.rmf.remove(id);
            }
        }
    }
}

impl Estimator for Ramf {
    fn name(&self) -> &'static str {
        self.name
    }

    fn predict(&mut self, control: &Control) -> Result<()> {
        if self.correlated() {
            self.amf.predict(&self.setup.motion, control);
        }
        if self.rmf.chain.is_some() {
            self.rmf.advance(&self.sensor_step(control));
        }
        self.ugpf.predict(&self.setup.motion, control)
    }

    /// The five steps of the module doc: association (with the scheduled fusion), the
    /// UGPF's pose update, the absolute map, the relative map, the tracks.
    fn update(&mut self, scan: &[Observation]) -> Result<UpdateReport> {
        self.step += 1;
        let (decisions, noise) = self.associate(scan)?;
        let (feeds_absolute, feeds_relative) = match self.ramf.scan_split {
            ScanSplit::Shared => (true, true),
            ScanSplit::Alternate => (self.step % 2 == 0, self.step % 2 == 1),
        };
        let associations = if feeds_absolute {
            let sighted = sighted(scan, &decisions, &noise);
            let given = self.correct_pose(&sighted)?;
            self.update_absolute_map(scan, &decisions, &noise, &sighted, given.as_ref())?
        } else {
            let landmark = |d: &Decision| match d {
                Decision::Landmark(id) => Some(*id),
                _ => None,
            };
            decisions.iter().map(landmark).collect()
        };
        if feeds_relative {
            let readings: Vec<Paired> = scan
                .iter()
                .zip(associations.iter().zip(&noise))
                .filter_map(|(obs, (a, noise))| {
                    a.map(|landmark| Paired {
                        landmark,
                        z: obs.z(),
                        noise: *noise,
                    })
                })
                .collect();
            let sensor = self.ugpf.belief().0.compose(&self.setup.sensor.offset);
            self.rmf.observe(&readings, &sensor);
        }
        self.drop_unseen(&associations);
        Ok(UpdateReport { associations })
    }

    fn pose(&self) -> (Pose2, Matrix3<f64>) {
        self.ugpf.belief()
    }

    fn estimate(&self) -> Estimate {
        let (pose, pose_cov) = self.ugpf.belief();
        let ids = self.confirmed();
        let fused = if self.ramf.fusion == FusionSchedule::Never || ids.len() < 2 {
            None
        } else {
            // A fusion that fails numerically leaves the absolute map as the output.
            self.fuse(&ids, Extent::Output)
                .ok()
                .flatten()
                .map(|f| f.map)
        };
        let overlay = fused.unwrap_or_default();
        Estimate {
            pose,
            pose_cov,
            landmarks: ids
                .iter()
                .map(|&id| {
                    let (mean, cov) = self.estimate_of(&overlay, id);
                    LandmarkEstimate { id, mean, cov }
                })
                .collect(),
        }
    }

    fn diagnostics(&self) -> Vec<(&'static str, f64)> {
        let rigidity = self.rigidity();
        vec![
            ("fusions", self.fusions as f64),
            ("loop_closures", self.loop_closures as f64),
            ("fusion_pairs_gated", self.gated as f64),
            ("relative_pairs", self.rmf.pairs.len() as f64),
            ("relative_scans", self.rmf.scans.len() as f64),
            (
                "scan_fusion_fallbacks",
                self.scan_fusion_fallbacks.load(Ordering::Relaxed) as f64,
            ),
            ("rigidity_rank", rigidity.rank as f64),
            ("rigidity_needed", rigidity.needed as f64),
            (
                "pose_eigenvalue_floor_events",
                self.ugpf.floor_events as f64,
            ),
            ("pose_floor_events", self.pose_floor_events as f64),
            ("particle_redraws", self.ugpf.redraws as f64),
            ("weight_resets", self.ugpf.weight_resets as f64),
            ("covariance_repairs", self.amf.covariance_repairs as f64),
        ]
        .into_iter()
        .chain(self.frontend.diagnostics())
        .collect()
    }
}
