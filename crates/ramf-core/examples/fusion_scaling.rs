//! Fusion cost against map size (a benchmark, not a test):
//!
//!     cargo run --release -p ramf-core --example fusion_scaling [LARGEST_SIDE]
//!
//! Square grids of K landmarks 20 m apart, each with σ = 0.5 m, and a measured distance for
//! every pair closer than 50 m (the pairs a 25 m sensor sees together). Prints the median
//! wall time of the sparse distance fusion, of the scan fusion (`ramf`'s whole-map default:
//! one scan from the centre of every grid cell, seeing the landmarks within 35 m, 12 a
//! scan) and, where it is affordable, of the dense reference (eqs. 10-21 as written), and
//! the process's peak resident memory so far.

use nalgebra::{Matrix2, Vector2};
use ramf_core::filters::fusion::{fuse, fuse_dense, PairMeasurement};
use ramf_core::filters::scan_fusion::{shape_fusion, ScanPoint};
use ramf_core::unscented::UnscentedParameters;
use std::time::Instant;

fn problem(side: usize) -> (Vec<Vector2<f64>>, Vec<Matrix2<f64>>, Vec<PairMeasurement>) {
    let means: Vec<Vector2<f64>> = (0..side * side)
        .map(|i| {
            Vector2::new(
                20.0 * (i % side) as f64 + 0.3 * ((i * 7) % 5) as f64,
                20.0 * (i / side) as f64,
            )
        })
        .collect();
    let covs = vec![Matrix2::identity() * 0.25; means.len()];
    let mut pairs = Vec::new();
    for a in 0..means.len() {
        for b in a + 1..means.len() {
            let d = (means[a] - means[b]).norm();
            if d < 50.0 {
                pairs.push(PairMeasurement {
                    a,
                    b,
                    distance: d + 0.1,
                    var: 0.01,
                });
            }
        }
    }
    (means, covs, pairs)
}

/// One scan from the centre of every grid cell, heading varying, of the landmarks within
/// 35 m, in the sensor frame with a few centimetres of deterministic error.
fn scans(side: usize, means: &[Vector2<f64>]) -> Vec<Vec<ScanPoint>> {
    let mut scans = Vec::new();
    for cell in 0..side * side {
        let centre = Vector2::new(
            20.0 * (cell % side) as f64 + 10.0,
            20.0 * (cell / side) as f64 + 10.0,
        );
        let (sn, cs) = (0.1 * cell as f64).sin_cos();
        let scan: Vec<ScanPoint> = means
            .iter()
            .enumerate()
            .filter(|(_, f)| (*f - centre).norm() < 35.0)
            .map(|(landmark, f)| {
                let d = f - centre;
                let error = 0.03 * ((landmark * 13 + cell * 7) % 7) as f64 - 0.09;
                ScanPoint {
                    landmark,
                    point: Vector2::new(cs * d.x + sn * d.y + error, -sn * d.x + cs * d.y),
                    cov: Matrix2::identity() * 0.01,
                }
            })
            .collect();
        if scan.len() >= 2 {
            scans.push(scan);
        }
    }
    scans
}

fn median_seconds(repeats: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[repeats / 2]
}

fn main() {
    let params = UnscentedParameters {
        alpha: 1e-3,
        beta: 2.0,
        kappa: 0.0,
    };
    // The largest grid side (argument; default 100, K = 10,000).
    let max_side: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("the largest grid side, an integer"))
        .unwrap_or(100);
    println!(
        "{:>8} {:>8} {:>12} {:>12} {:>12} {:>14}",
        "K", "pairs", "sparse ms", "scans ms", "dense ms", "peak RSS MB"
    );
    for side in [9, 15, 20, 32, 45, 71, 100, 141]
        .into_iter()
        .filter(|&s| s <= max_side)
    {
        let (means, covs, pairs) = problem(side);
        let repeats = match side {
            0..=20 => 7,
            21..=71 => 3,
            _ => 1,
        };
        let sparse = median_seconds(repeats, || {
            fuse(&params, &means, &covs, &pairs, None).unwrap();
        });
        let scans = scans(side, &means);
        let by_scans = median_seconds(repeats, || {
            shape_fusion(&means, &covs, &scans, None).unwrap();
        });
        let dense = if side <= 15 {
            let t = median_seconds(repeats, || {
                fuse_dense(&params, &means, &covs, &pairs, None).unwrap();
            });
            format!("{:12.1}", t * 1e3)
        } else {
            format!("{:>12}", "-")
        };
        println!(
            "{:>8} {:>8} {:12.1} {:12.1} {dense} {:14.0}",
            side * side,
            pairs.len(),
            sparse * 1e3,
            by_scans * 1e3,
            peak_rss_mb()
        );
    }
}

/// The process's peak resident set (VmHWM), MB; NaN where /proc is not there.
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}
