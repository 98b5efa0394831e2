//! Fusion cost against map size (a benchmark, not a test):
//!
//!     cargo run --release -p ramf-core --example fusion_scaling [LARGEST_SIDE]
//!
//! Square grids of K landmarks 20 m apart, each with σ = 0.5 m, and a measured distance for
//! every pair closer than 50 m (the pairs a 25 m sensor sees together). Prints the median
//! wall time of the sparse fusion and, where it is affordable, of the dense reference, and
//! the sparse fusion's envelope (stored entries of P_zz's factor).

use nalgebra::{Matrix2, Vector2};
use ramf_core::filters::fusion::{fuse_dense, fuse_with, PairMeasurement, Solver};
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
    // The largest grid side (argument; default 45, K = 2025): the envelope solver's cost
    // grows like K² on a square grid, so K = 10,000 (side 100) takes minutes and ~15 GB.
    let max_side: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("the largest grid side, an integer"))
        .unwrap_or(45);
    println!(
        "{:>8} {:>8} {:>12} {:>12} {:>12}",
        "K", "pairs", "envelope ms", "woodbury ms", "dense ms"
    );
    for side in [9, 15, 20, 32, 45, 71, 100]
        .into_iter()
        .filter(|&s| s <= max_side)
    {
        let (means, covs, pairs) = problem(side);
        let repeats = match side {
            0..=20 => 7,
            21..=45 => 3,
            _ => 1,
        };
        let time = |solver: Solver| {
            let t = median_seconds(repeats, || {
                fuse_with(solver, &params, &means, &covs, &pairs, None).unwrap();
            });
            format!("{:12.1}", t * 1e3)
        };
        let skipped = || format!("{:>12}", "-");
        let envelope = time(Solver::Envelope);
        let woodbury = if side <= 20 {
            time(Solver::Woodbury)
        } else {
            skipped()
        };
        let dense = if side <= 15 {
            let t = median_seconds(repeats, || {
                fuse_dense(&params, &means, &covs, &pairs, None).unwrap();
            });
            format!("{:12.1}", t * 1e3)
        } else {
            skipped()
        };
        println!(
            "{:>8} {:>8} {envelope} {woodbury} {dense}",
            side * side,
            pairs.len()
        );
    }
}
