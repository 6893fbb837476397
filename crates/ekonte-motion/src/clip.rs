//! A motion clip on the canonical body: a skeleton, a frame rate and one [`Pose`] per frame, with
//! a label (what the motion is, and in which style) taken from the file name or metadata.

use crate::body::{JointPositions, Pose, Skeleton};
use serde::{Deserialize, Serialize};

/// What a clip shows: its content ("walk", "punch", …) and, where known, its style ("happy", …).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Label {
    pub content: String,
    pub style: Option<String>,
}

impl Label {
    pub fn new(content: impl Into<String>, style: Option<&str>) -> Self {
        Label {
            content: content.into(),
            style: style.map(str::to_string),
        }
    }

    /// The label a file name implies.
    ///
    /// Bandai Namco names (`dataset-1_walk_happy_001`) give content `walk` and style `happy`; the
    /// CMU trials in the shared data are named by their database description; ekonte's own built-in
    /// clips (`builtin_walk_brisk_03`) follow the Bandai pattern; anything else is labelled by its
    /// file stem.
    pub fn from_file_name(stem: &str) -> Label {
        let stem = stem
            .rsplit(['/', '\\'])
            .next()
            .unwrap_or(stem)
            .trim_end_matches(".bvh")
            .trim_end_matches(".BVH");
        for prefix in ["dataset-1_", "dataset-2_", "builtin_"] {
            if let Some(rest) = stem.strip_prefix(prefix) {
                let parts: Vec<&str> = rest.split('_').collect();
                if parts.len() >= 2 {
                    return Label::new(parts[0], Some(parts[1]));
                }
                return Label::new(rest, None);
            }
        }
        let cmu = match stem {
            "02_01" | "02_02" => Some("walk"),
            "02_03" => Some("run"),
            "02_04" => Some("jump-balance"),
            "02_05" => Some("punch-strike"),
            "02_06" => Some("bend-scoop-rise"),
            "02_07" | "02_08" | "02_09" => Some("swordplay"),
            "02_10" => Some("wash-self"),
            "05_06" => Some("dance"),
            _ => None,
        };
        match cmu {
            Some(c) => Label::new(c, None),
            None => Label::new(stem, None),
        }
    }
}

/// A motion on the canonical body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Clip {
    pub name: String,
    pub label: Label,
    pub fps: f64,
    pub skeleton: Skeleton,
    pub poses: Vec<Pose>,
}

impl Clip {
    pub fn frame_count(&self) -> usize {
        self.poses.len()
    }

    pub fn duration_s(&self) -> f64 {
        self.poses.len() as f64 / self.fps
    }

    /// Joint positions of every frame (forward kinematics).
    pub fn positions(&self) -> Vec<JointPositions> {
        self.poses
            .iter()
            .map(|p| self.skeleton.forward(p))
            .collect()
    }

    /// Frames `start..end` as a clip of their own (clamped to the clip).
    pub fn slice(&self, start: usize, end: usize) -> Clip {
        let end = end.min(self.poses.len());
        let start = start.min(end);
        Clip {
            name: format!("{}[{start}..{end}]", self.name),
            label: self.label.clone(),
            fps: self.fps,
            skeleton: self.skeleton.clone(),
            poses: self.poses[start..end].to_vec(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_from_file_names() {
        assert_eq!(
            Label::from_file_name("dataset-1_walk_happy_001"),
            Label::new("walk", Some("happy"))
        );
        assert_eq!(
            Label::from_file_name("/x/dataset-1_walk-back_not-confident_001.bvh"),
            Label::new("walk-back", Some("not-confident"))
        );
        assert_eq!(Label::from_file_name("02_03"), Label::new("run", None));
        assert_eq!(
            Label::from_file_name("my_take"),
            Label::new("my_take", None)
        );
    }
}
