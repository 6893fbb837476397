//! Pure pose estimation for ekonte: a sketch's strokes become line segments, and an extended
//! Kalman filter fits the canonical ten-part body to them from hypotheses drawn from the library.
//!
//! The server calls [`Estimator::estimate`] with a validated [`Sketch`]; the answer serialises as
//! the contract's pose JSON (ARCHITECTURE.md). An [`Estimator`] is built once from a [`PosePrior`]
//! (the motion library's poses) and is `Send + Sync`.

pub mod camera;
pub mod estimate;
pub mod facing;
pub mod filter;
pub mod metrics;
pub mod parse;
pub mod polish;
pub mod prior;
pub mod render;
pub mod segments;
pub mod sketch;
pub mod synthetic;

pub use camera::Camera;
pub use estimate::{
    common_scale, flip_limb, nearest_reading, Alternative, Estimate, Estimator, EstimatorConfig,
};
pub use prior::{PosePrior, PriorError};
pub use segments::{Drawing, HeadCircle, LineSegment};
pub use sketch::{Sketch, SketchError, SketchJson, Stroke};

#[cfg(test)]
mod tests {
    #[test]
    fn estimator_is_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<super::Estimator>();
    }
}
