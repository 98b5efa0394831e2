//! Every option reaches every estimator through the core's one table and one validation:
//! an invalid value of each kind is an `Err` naming its key from `build` and from the
//! keyword path the bindings use, never a panic; the defaults build every estimator.

use ramf_core::filters::{self, EstimatorOptions, Setup, ESTIMATORS};
use ramf_core::options::{estimator_options, values, Value, ESTIMATOR_FIELDS, RAMF_FIELDS};
use ramf_core::sim::{paper_world, PaperSim};
use ramf_core::Error;

fn setup() -> Setup {
    Setup::of(&paper_world(PaperSim::One).simulate(1).unwrap())
}

/// (key, an invalid value) for every estimator option with a range, and for every RAMF
/// setting: out of range, of the wrong kind, and out of the integer type's range.
fn invalid_estimator_values() -> Vec<(&'static str, Value)> {
    vec![
        ("particles", Value::Int(0)),
        ("particles", Value::Int(-1)),
        ("particles", Value::Text("many".into())),
        ("seed", Value::Int(-1)),
        ("seed", Value::Int(1 << 70)),
        ("gate_probability", Value::Float(1.5)),
        ("gate_probability", Value::Float(f64::NAN)),
        ("new_landmark_probability", Value::Float(0.5)),
        ("confirm_after", Value::Int(0)),
        ("drop_after", Value::Int(0)),
        ("resample_threshold", Value::Float(0.0)),
        ("unscented", Value::Triple([0.0, 2.0, 0.0])),
        ("unscented", Value::Float(1.0)),
        ("bearing_quantization", Value::Int(1)),
        ("known_correspondences", Value::Text("yes".into())),
        ("joint_max_landmarks", Value::Int(0)),
        ("joint_max_scan_readings", Value::Int(0)),
        ("association", Value::Text("nn".into())),
        ("association", Value::Bool(true)),
        ("jcbb_max_nodes", Value::Int(0)),
        ("jcbb_max_nodes", Value::Float(1e3)),
    ]
}

fn invalid_ramf_values() -> Vec<(&'static str, Value)> {
    vec![
        ("fusion_every", Value::Int(0)),
        ("scans_per_landmark", Value::Int(0)),
        ("redraw_below", Value::Float(1.5)),
        ("covariance_floor", Value::Float(-1.0)),
        ("fusion_gate_sigmas", Value::Float(0.0)),
        ("fusion_unscented", Value::Triple([1.0, 0.5, 0.0])),
        ("unscented", Value::Triple([f64::INFINITY, 2.0, 0.0])),
        ("fusion", Value::Text("sometimes".into())),
        ("fusion_model", Value::Text("pairs".into())),
        ("prediction", Value::Int(3)),
        ("loop_gap", Value::Float(2.5)),
    ]
}

fn names_key(e: &Error, key: &str) -> bool {
    e.to_string().contains(key)
}

#[test]
fn invalid_options_are_errors_for_every_estimator() {
    let setup = setup();
    for name in ESTIMATORS {
        for (key, v) in invalid_estimator_values() {
            let values = [(key.to_string(), v.clone())];
            let result = std::panic::catch_unwind(|| estimator_options(name, &values, None));
            let err = result
                .unwrap_or_else(|_| panic!("{name} {key}={v}: panicked"))
                .err()
                .unwrap_or_else(|| panic!("{name} {key}={v}: accepted"));
            assert!(names_key(&err, key), "{name} {key}={v}: {err}");
        }
    }
    for name in ["ramf", "ramf-paper"] {
        for (key, v) in invalid_ramf_values() {
            let values = [(key.to_string(), v.clone())];
            let result = std::panic::catch_unwind(|| estimator_options(name, &[], Some(&values)));
            let err = result
                .unwrap_or_else(|_| panic!("{name} {key}={v}: panicked"))
                .err()
                .unwrap_or_else(|| panic!("{name} {key}={v}: accepted"));
            assert!(names_key(&err, key), "{name} {key}={v}: {err}");
            // The same profile handed to `build` directly, bypassing the keyword path.
            let mut profile = filters::ramf_profile(name, false).unwrap();
            if ramf_core::options::set(&mut profile, RAMF_FIELDS, "", key, &v).is_ok() {
                let options = EstimatorOptions {
                    ramf: Some(profile),
                    ..EstimatorOptions::default()
                };
                let built = std::panic::catch_unwind(|| filters::build(name, &setup, &options));
                let built = built.unwrap_or_else(|_| panic!("build {name} {key}={v}: panicked"));
                assert!(built.is_err(), "build {name} {key}={v}: accepted");
            }
        }
    }
}

#[test]
fn unknown_keys_and_misplaced_ramf_settings_are_refused() {
    let colour = [("colour".to_string(), Value::Int(1))];
    let err = estimator_options("ukf", &colour, None).unwrap_err();
    assert!(matches!(err, Error::UnknownOption { .. }), "{err}");
    let err = estimator_options("ramf", &[], Some(&colour)).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("ramf_options: unknown key 'colour'"),
        "{err}"
    );
    let fusion = [("fusion".to_string(), Value::Text("never".into()))];
    let err = estimator_options("ukf", &[], Some(&fusion)).unwrap_err();
    assert!(err.to_string().contains("only for ramf"), "{err}");
    let err = estimator_options("nosuch", &[], None).unwrap_err();
    assert!(matches!(err, Error::UnknownEstimator(..)), "{err}");
}

#[test]
fn defaults_read_back_and_build_every_estimator() {
    let setup = setup();
    let defaults = values(&EstimatorOptions::default(), ESTIMATOR_FIELDS);
    let given: Vec<(String, Value)> = defaults
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect();
    for name in ESTIMATORS {
        let options = estimator_options(name, &given, None).unwrap();
        assert_eq!(options, EstimatorOptions::default(), "{name}");
        filters::build(name, &setup, &options).unwrap();
        if let Some(profile) = filters::ramf_profile(name, false) {
            let back: Vec<(String, Value)> = values(&profile, RAMF_FIELDS)
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect();
            let options = estimator_options(name, &[], Some(&back)).unwrap();
            assert_eq!(options.ramf, Some(profile), "{name}");
        }
    }
}
