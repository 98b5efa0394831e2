//! The integration tests, one binary: each module was its own test binary, and each binary
//! linked (and, in the release build CI tests, thin-LTO-optimized) the whole of faer again.

mod baselines;
mod constellation;
mod core_math;
mod jacobians;
mod jcbb;
mod options;
mod properties;
mod ramf;
mod scan_fusion;
mod simulation;

/// A file in tests/ that is not a module above would never compile (`autotests = false`).
#[test]
fn every_test_file_is_a_module_of_this_binary() {
    let declared = include_str!("main.rs");
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests");
    for entry in std::fs::read_dir(dir).expect("the tests folder") {
        let path = entry.expect("a directory entry").path();
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default();
        if path.extension().is_some_and(|e| e == "rs") && stem != "main" {
            let line = format!("mod {stem};");
            assert!(declared.contains(&line), "tests/main.rs lacks `{line}`");
        }
    }
}
