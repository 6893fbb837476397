//! Pure motion math for ekonte: the canonical body, motion-capture files, retargeting, the
//! eigenspace, segmentation by minimum description length, the segment library, in-betweening and
//! variation. No I/O beyond parsing and writing file formats held in memory.

pub mod body;
pub mod builtin;
pub mod bvh;
pub mod clip;
pub mod eigenspace;
pub mod features;
pub mod library;
pub mod retarget;
pub mod segment;
pub mod testdata;

// In-betweening, export and variation (issue 5).
pub mod baselines;
pub mod export;
pub mod gltf;
pub mod ik;
pub mod inbetween;
pub mod timeline;
pub mod variation;

pub use body::{Joint, JointPositions, Part, Pose, Skeleton, JOINT_COUNT, PART_COUNT};
pub use clip::{Clip, Label};
