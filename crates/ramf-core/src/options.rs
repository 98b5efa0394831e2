//! Every option a user can set on an estimator, in one table each for [`EstimatorOptions`]
//! and [`RamfOptions`]: its key, its documentation and how it is read and written. The
//! bindings, the CLI and the docs take keys, defaults and texts from here; the checks of
//! the values live in the options types' `validate`, which every builder calls.

use crate::association::Method;
use crate::error::{Error, Result};
use crate::filters::amf::MapUpdate;
use crate::filters::ramf::{Feedback, FusionModel, FusionSchedule, RamfOptions, ScanSplit};
use crate::filters::ugpf::{PoseUpdate, Prediction};
use crate::filters::EstimatorOptions;
use crate::map::Existence;
use crate::unscented::UnscentedParameters;

/// An option's value as a user writes it (Python, TOML or the command line).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Int(i128),
    Float(f64),
    Text(String),
    /// (α, β, κ) of an unscented transform.
    Triple([f64; 3]),
    /// No value: an optional setting turned off.
    None,
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Bool(b) => write!(f, "{b}"),
            Value::Int(i) => write!(f, "{i}"),
            Value::Float(x) => write!(f, "{x}"),
            Value::Text(s) => write!(f, "'{s}'"),
            Value::Triple([a, b, c]) => write!(f, "({a}, {b}, {c})"),
            Value::None => write!(f, "None"),
        }
    }
}

fn wrong(key: &str, expected: &str, got: &Value) -> Error {
    Error::InvalidOption {
        key: key.into(),
        message: format!("expected {expected}, got {got}"),
    }
}

/// A type an option can hold.
pub trait OptionValue: Sized {
    fn read(key: &str, v: &Value) -> Result<Self>;
    fn value(&self) -> Value;
}

macro_rules! integer {
    ($($t:ty),*) => {$(
        impl OptionValue for $t {
            fn read(key: &str, v: &Value) -> Result<Self> {
                let what = concat!("an integer in the range of ", stringify!($t));
                match v {
                    Value::Int(i) => <$t>::try_from(*i).map_err(|_| wrong(key, what, v)),
                    _ => Err(wrong(key, what, v)),
                }
            }
            fn value(&self) -> Value {
                Value::Int(*self as i128)
            }
        }
    )*};
}
integer!(u32, u64, usize);

impl OptionValue for f64 {
    fn read(key: &str, v: &Value) -> Result<Self> {
        match v {
            Value::Float(x) => Ok(*x),
            Value::Int(i) => Ok(*i as f64),
            _ => Err(wrong(key, "a number", v)),
        }
    }
    fn value(&self) -> Value {
        Value::Float(*self)
    }
}

impl OptionValue for bool {
    fn read(key: &str, v: &Value) -> Result<Self> {
        match v {
            Value::Bool(b) => Ok(*b),
            _ => Err(wrong(key, "true or false", v)),
        }
    }
    fn value(&self) -> Value {
        Value::Bool(*self)
    }
}

impl<T: OptionValue> OptionValue for Option<T> {
    fn read(key: &str, v: &Value) -> Result<Self> {
        match v {
            Value::None => Ok(None),
            _ => T::read(key, v).map(Some),
        }
    }
    fn value(&self) -> Value {
        self.as_ref().map_or(Value::None, T::value)
    }
}

impl OptionValue for UnscentedParameters {
    fn read(key: &str, v: &Value) -> Result<Self> {
        match v {
            Value::Triple([alpha, beta, kappa]) => Ok(Self {
                alpha: *alpha,
                beta: *beta,
                kappa: *kappa,
            }),
            _ => Err(wrong(key, "(alpha, beta, kappa)", v)),
        }
    }
    fn value(&self) -> Value {
        Value::Triple([self.alpha, self.beta, self.kappa])
    }
}

/// Named choices: an enum option is written as one of its names.
macro_rules! choices {
    ($t:ty { $($name:literal => $variant:expr),+ $(,)? }) => {
        impl OptionValue for $t {
            fn read(key: &str, v: &Value) -> Result<Self> {
                const NAMES: &[&str] = &[$($name),+];
                match v {
                    $(Value::Text(s) if s == $name => Ok($variant),)+
                    _ => Err(Error::InvalidOption {
                        key: key.into(),
                        message: format!("{v} is not one of {}", NAMES.join(", ")),
                    }),
                }
            }
            fn value(&self) -> Value {
                $(if *self == $variant { return Value::Text($name.into()); })+
                unreachable!("every variant is named")
            }
        }
    };
}
choices!(Prediction {
    "retained" => Prediction::Retained,
    "redraw" => Prediction::Redraw,
    "unscented" => Prediction::Unscented,
});
choices!(MapUpdate {
    "independent" => MapUpdate::Independent,
    "floor" => MapUpdate::Floor,
    "intersection" => MapUpdate::Intersection,
    "correlated" => MapUpdate::Correlated,
});
choices!(PoseUpdate { "bayes" => PoseUpdate::Bayes, "intersection" => PoseUpdate::Intersection });
choices!(ScanSplit { "shared" => ScanSplit::Shared, "alternate" => ScanSplit::Alternate });
choices!(FusionSchedule {
    "loop" => FusionSchedule::Loop,
    "periodic" => FusionSchedule::Periodic,
    "end" => FusionSchedule::End,
    "never" => FusionSchedule::Never,
});
choices!(FusionModel {
    "distances" => FusionModel::Distances,
    "scans" => FusionModel::Scans,
    "scans_odometry" => FusionModel::ScansOdometry,
    "scans_odometry_output" => FusionModel::ScansOdometryOutput,
});
choices!(Method { "ml" => Method::Ml, "jcbb" => Method::Jcbb });
choices!(Existence { "counts" => Existence::Counts, "evidence" => Existence::Evidence });
choices!(Feedback { "retain" => Feedback::Retain, "replace" => Feedback::Replace });

/// One option of the options type `T`.
pub struct Field<T> {
    pub key: &'static str,
    /// What it does, its unit and what its default was chosen by (one paragraph).
    pub doc: &'static str,
    pub get: fn(&T) -> Value,
    pub set: fn(&mut T, &Value) -> Result<()>,
}

macro_rules! field {
    ($key:literal, $doc:literal, $($path:ident).+) => {
        Field {
            key: $key,
            doc: $doc,
            get: |o| OptionValue::value(&o.$($path).+),
            set: |o, v| {
                o.$($path).+ = OptionValue::read($key, v)?;
                Ok(())
            },
        }
    };
}

/// The options every estimator takes ([`EstimatorOptions`]).
pub const ESTIMATOR_FIELDS: &[Field<EstimatorOptions>] = &[
    field!(
        "seed",
        "Seeds the estimator's own random draws (particle filters), independent of the \
         scenario's noise.",
        seed
    ),
    field!(
        "particles",
        "Particle count of the particle filters (FastSLAM, RAMF's UGPF); ignored by the \
         others. The default is the paper's.",
        particles
    ),
    field!(
        "known_correspondences",
        "Give the estimator the observations' true landmark ids instead of letting it \
         associate them.",
        association.known_correspondences
    ),
    field!(
        "known_gate_probability",
        "(known_correspondences) Check the given ids: a reading whose innovation against \
         its labelled landmark lies beyond this chi-square gate (2 dof) is discarded as a \
         mislabel, counted in the diagnostics as known_rejected. None (the default): \
         every labelled reading is used. On MR.CLAM dataset 7 (misread barcodes, robot 5) \
         0.999999 helps EKF/UKF-SLAM and RAMF, whose S holds the pose uncertainty; it \
         breaks FastSLAM, whose particles' S does not (docs/datasets.md).",
        association.known_gate_probability
    ),
    field!(
        "association",
        "How readings are matched to landmarks without known ids: 'ml' (individual \
         compatibility, the most likely gated pairs first, each landmark once a scan) or \
         'jcbb' (joint compatibility branch and bound over the whole scan with the \
         filter's pose-landmark correlations, Neira & Tardos 2001). Default per \
         estimator: 'jcbb' for ekf, ukf and fastslam2, 'ml' for the others (chosen on the \
         association suite, paper Sim I/II and the real recordings, docs/results.md).",
        association.method
    ),
    field!(
        "jcbb_max_nodes",
        "Search nodes JCBB may visit per scan (per particle for FastSLAM); past it the \
         best hypothesis found so far is taken (at least the greedy first descent), \
         counted in the diagnostics as jcbb_budget_exhausted. A scan of more than 100 \
         readings with candidates is associated by 'ml' instead (jcbb_fallbacks).",
        association.jcbb_max_nodes
    ),
    field!(
        "constellation",
        "(association = 'ml' or 'jcbb') When a scan has at least two readings discarded \
         between the gates and more discarded than paired (the predicted pose far off, \
         e.g. after a 3-sigma turn), match its readings to the map as a rigid \
         constellation: the largest set of pairings inside the new-landmark gate whose \
         pairwise distances agree with the landmarks' (chi-square at gate_probability), \
         at least three and more than the decisions paired, whose rigid fit explains the \
         readings (chi-square at gate_probability) and lies inside the prior's \
         new-landmark gate, replaces the decisions if no other set of its size qualifies \
         (Bailey's combined constraint data association, 2002). In FastSLAM a particle \
         runs it only when particles holding at least half the weight carry the trigger \
         too (a prediction far off for most of the cloud is shared; one particle's alone \
         is its map's fault), and its fit must lie inside the gate of the particles' \
         mixture (a particle's own prior is a point's, or one step's). Counted as \
         constellation_matches (FastSLAM: over its particles). On by default for ekf, ukf, fastslam2 and ramf, off for the others \
         (chosen by a count of broken runs over the association suite and paper Sim I/II, \
         docs/results.md).",
        association.constellation
    ),
    field!(
        "gate_probability",
        "Probability mass of the chi-square gate (2 dof) inside which a landmark may take \
         an observation (0.99 rejects one true match in a hundred).",
        association.gate_probability
    ),
    field!(
        "new_landmark_probability",
        "An observation starts a new landmark only if every landmark lies beyond this gate \
         (>= gate_probability); between the gates it is discarded as ambiguous: without \
         the band, the true matches outside the gate each start a duplicate landmark. \
         Equal to gate_probability: no band.",
        association.new_landmark_probability
    ),
    field!(
        "landmark_existence",
        "When a landmark enters the output map and when it goes: 'counts' (after \
         confirm_after sightings; a tentative one missed drop_after times in view goes, a \
         confirmed one stays) or 'evidence' (a log-odds existence filter weighted by the \
         sensor's detection_probability and clutter_rate and the gate: in the map at \
         P(exists) >= 0.99, removed at <= 0.01, confirmed or not; ramf-core map.rs). \
         'evidence' for UKF-SLAM, 'counts' for the others (docs/results.md, 'Landmark \
         existence'); known correspondences keep every landmark.",
        tracks.existence
    ),
    field!(
        "existence_concentration",
        "(landmark_existence = 'evidence') kappa > 0: each landmark's detection rate is \
         unknown, Beta(kappa P_a, kappa (1 - P_a)) about the sensor's, and its log-odds the \
         marginal likelihood of its sightings and misses against clutter's, so a landmark \
         the sensor rarely reports loses little by each miss once its record shows it; \
         None: every landmark's rate is the sensor's (ramf-core map.rs). 2 for \
         UKF-SLAM, None for the others.",
        tracks.concentration
    ),
    field!(
        "confirm_after",
        "(landmark_existence = 'counts') Sightings after which a landmark enters the \
         output map (from 2, one spurious reading never does).",
        tracks.confirm_after
    ),
    field!(
        "drop_after",
        "(landmark_existence = 'counts') Scans in which a tentative landmark was in view \
         but unseen before it is removed.",
        tracks.drop_after
    ),
    field!(
        "resample_threshold",
        "FastSLAM 1.0/2.0 resample when the effective sample size falls below this \
         fraction of the particles: 0.5 (Doucet et al. 2000's usual choice) for FastSLAM \
         2.0, 0.75 for FastSLAM 1.0 (docs/results.md, 'FastSLAM's resampling threshold'); \
         1 resamples at every update. RAMF's UGPF refits a Gaussian instead (its redraw: \
         the ramf option redraw_below).",
        resample_threshold
    ),
    field!(
        "unscented",
        "(alpha, beta, kappa) of UKF-SLAM's unscented transforms, each over at most six \
         states; alpha = 1, kappa = 0 puts the sigma points at +-sqrt(n) sigma.",
        unscented
    ),
    field!(
        "bearing_quantization",
        "Add the beam quantization variance res^2/12 to the bearing variance (RAMF.md §7).",
        bearing_quantization
    ),
    field!(
        "joint_max_landmarks",
        "EKF/UKF-SLAM refuse a landmark beyond this many: their step costs O(K^2) (about \
         1 s a step and 800 MB of covariance past 5,000).",
        joint_max_landmarks
    ),
    field!(
        "joint_max_scan_readings",
        "EKF/UKF-SLAM refuse a scan of more readings: each reading costs O(K^2) on the \
         joint covariance, so a scan of m new landmarks costs O(m^3) (2,000 took over \
         100 s).",
        joint_max_scan_readings
    ),
];

/// RAMF's own settings ([`RamfOptions`]); each profile sets its defaults.
pub const RAMF_FIELDS: &[Field<RamfOptions>] = &[
    field!(
        "prediction",
        "Where the UGPF's prediction particles come from: 'retained' (the weighted set), \
         'redraw' (a fresh draw of N(x, P) every step, Kotecha & Djuric's GPF) or \
         'unscented' (none: the predicted moments by the unscented transform of N(x, P) \
         and the control noise; the update still draws its particles).",
        prediction
    ),
    field!(
        "redraw_below",
        "Redraw the particles from N(x, P) when N_eff falls below this fraction of N; \
         None never does.",
        redraw_below
    ),
    field!(
        "covariance_floor",
        "Smallest eigenvalue any pose covariance may have [m^2, rad^2].",
        covariance_floor
    ),
    field!(
        "unscented",
        "(alpha, beta, kappa) of the UGPF's importance density and the map updates (<= 5 \
         states).",
        unscented
    ),
    field!(
        "map_update",
        "'independent' (each landmark from the pose belief alone, the paper), 'floor' \
         (a landmark's covariance kept above the pose share of its best sighting) or \
         'intersection' (split covariance intersection: consistent whatever the \
         pose-landmark correlation) or 'correlated' (the landmarks of the window_steps \
         window share one joint Gaussian with the pose, EKF-SLAM's covariance over them, \
         carried through motion and pose updates; the others stay independent; not with \
         pose_update = 'intersection' or feedback = 'replace').",
        map_update
    ),
    field!(
        "window_steps",
        "Under map_update = 'correlated', a landmark unseen for this many steps leaves \
         the window (its correlations dropped); None keeps every landmark in it (a \
         scan's update then costs O(K^2) in the map's K landmarks).",
        window_steps
    ),
    field!(
        "pose_update",
        "How the UGPF weighs a sighted landmark: 'bayes' (independent of the pose, the \
         paper) or 'intersection' (split covariance intersection, sighting by sighting).",
        pose_update
    ),
    field!(
        "pose_floor",
        "After the pose update, raise P to at least the pose covariance of the sighted \
         landmark whose best sighting was the most certain.",
        pose_floor
    ),
    field!(
        "pose_floor_gap",
        "The pose floor takes only the landmarks unseen for at least this many steps (a \
         re-entry); 0 takes every landmark sighted. At 180 degrees the landmarks in view \
         are mostly new, and with 0 their floors raise P step after step (docs/ramf.md).",
        pose_floor_gap
    ),
    field!(
        "scan_split",
        "'shared' (every scan feeds both maps) or 'alternate' (even steps the absolute map, \
         odd steps the relative map).",
        scan_split
    ),
    field!(
        "fusion",
        "When the relative map is fused: 'loop' (the landmarks in view every fusion_every \
         steps, the whole map when a loop closes), 'periodic', 'end' or 'never'.",
        fusion
    ),
    field!(
        "fusion_model",
        "What whole-map fusions fuse: 'distances' (the pairs' distances by eqs. 10-21), \
         'scans' (each scan kept whole, its pose marginalized, by Gauss-Newton) or \
         'scans_odometry' (the scans chained by the odometry between them, so the shape is \
         rigid at 180° too; landmarks and scan poses by Gauss-Newton) or \
         'scans_odometry_output' ('scans' during the run, the chain for the output map \
         only: the association is unchanged, one chained solve a run).",
        fusion_model
    ),
    field!(
        "scans_per_landmark",
        "Under fusion_model = 'scans', 'scans_odometry' or 'scans_odometry_output', the \
         newest scans kept per landmark (bounds memory and fusion cost on long runs).",
        scans_per_landmark
    ),
    field!(
        "fusion_every",
        "Steps between partial (or periodic) fusions.",
        fusion_every
    ),
    field!(
        "loop_gap",
        "A landmark unseen for this many steps and seen again closes a loop.",
        loop_gap
    ),
    field!(
        "feedback",
        "'retain' (the absolute map keeps its own estimates, the paper) or 'replace' (it \
         takes the fused ones where the pair graph is rigid; the scans chained by the \
         odometry always are).",
        feedback
    ),
    field!(
        "fusion_unscented",
        "(alpha, beta, kappa) of the fusion UKF over 2K states (alpha small keeps the \
         points near the mean).",
        fusion_unscented
    ),
    field!(
        "fusion_gate_sigmas",
        "Leave out pairs (or scan readings) whose innovation exceeds this many sigma; None \
         keeps every one.",
        fusion_gate_sigmas
    ),
];

/// Sets `key` of `options` from the table `fields`; `scope` prefixes the key in errors.
pub fn set<T>(
    options: &mut T,
    fields: &[Field<T>],
    scope: &'static str,
    key: &str,
    v: &Value,
) -> Result<()> {
    match fields.iter().find(|f| f.key == key) {
        Some(f) => (f.set)(options, v).map_err(|e| match e {
            Error::InvalidOption { key, message } => Error::InvalidOption {
                key: format!("{scope}{key}"),
                message,
            },
            e => e,
        }),
        None => Err(Error::UnknownOption {
            scope,
            key: key.into(),
            known: fields.iter().map(|f| f.key).collect::<Vec<_>>().join(", "),
        }),
    }
}

/// The values of every field of `options`, in table order.
pub fn values<T>(options: &T, fields: &[Field<T>]) -> Vec<(&'static str, Value)> {
    fields.iter().map(|f| (f.key, (f.get)(options))).collect()
}

/// The options of estimator `name` from keyword values on top of the defaults, and RAMF's
/// settings (`ramf`, only for the RAMF profiles) on top of the profile's; validated.
pub fn estimator_options(
    name: &str,
    values: &[(String, Value)],
    ramf: Option<&[(String, Value)]>,
) -> Result<EstimatorOptions> {
    let estimators = crate::filters::ESTIMATORS;
    if !estimators.contains(&name) {
        return Err(Error::UnknownEstimator(name.into(), estimators.join(", ")));
    }
    let mut options = EstimatorOptions::of(name);
    for (key, v) in values {
        set(&mut options, ESTIMATOR_FIELDS, "", key, v)?;
    }
    if let Some(overrides) = ramf {
        let known = options.association.known_correspondences;
        let mut profile =
            crate::filters::ramf_profile(name, known).ok_or_else(|| Error::InvalidOption {
                key: "ramf_options".into(),
                message: format!("only for ramf and ramf-paper, not {name}"),
            })?;
        for (key, v) in overrides {
            set(&mut profile, RAMF_FIELDS, "ramf_options: ", key, v)?;
        }
        options.ramf = Some(profile);
    }
    options.validate()?;
    Ok(options)
}
