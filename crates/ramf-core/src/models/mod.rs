//! Motion models x' = f(x, u) and the range-bearing sensor z = h(x, f).

pub mod motion;
pub mod range_bearing;

pub use motion::{Ackermann, Control, MotionModel, Odometry, PaperStep, Unicycle};
pub use range_bearing::{Observation, RangeBearing, HUBER_THRESHOLD_2D};
