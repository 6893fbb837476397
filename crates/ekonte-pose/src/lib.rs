//! Pure pose estimation for ekonte: a sketch's strokes become line segments, and an extended
//! Kalman filter fits the canonical ten-part body to them from hypotheses drawn from the library.
