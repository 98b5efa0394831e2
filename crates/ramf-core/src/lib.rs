//! # ramf-core
//!
//! Planar landmark SLAM: the Relative-Absolute Map Filter of Chung & Huang and the filters
//! it is compared with, on a common estimator interface. Pure Rust: no bindings, no file I/O.
//!
//! Conventions: SI units and radians; poses (x, y, θ) with θ wrapped to (-π, π];
//! observations (range, bearing); every covariance named as such (σ where a σ is meant).

pub mod association;
pub mod constellation;
pub mod error;
pub mod filters;
pub mod gaussian;
pub mod geometry;
pub mod jcbb;
pub mod linalg;
pub mod map;
pub mod models;
pub mod options;
pub mod random;
pub mod sim;
pub mod sparse;
pub mod spatial;
pub mod unscented;

pub use error::{Error, Result};
pub use geometry::Pose2;
