//! Where the shared real motion capture lives, for tests and benchmarks.
//!
//! The capture at `<workspace root>/../shared/data/motion` (or `$EKONTE_MOTION_DATA`) must never be
//! copied into the repository. Tests call [`motion_dir`]; when the folder is absent they print a skip
//! message naming it and return, except under `CI=true`, where a missing folder is a failure.

use std::path::{Path, PathBuf};

/// The folder that should hold the shared capture, whether or not it exists.
pub fn expected_motion_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("EKONTE_MOTION_DATA") {
        return PathBuf::from(dir);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/motion")
}

/// The shared motion-capture folder, or `None` (after printing a skip message) when it is absent.
///
/// # Panics
/// When the folder is absent and the environment variable `CI` is `true`: under CI the data must be
/// there, and a silent skip would hide that.
pub fn motion_dir() -> Option<PathBuf> {
    let dir = expected_motion_dir();
    if dir.is_dir() {
        return Some(dir);
    }
    let ci = std::env::var("CI").map(|v| v == "true").unwrap_or(false);
    if ci {
        panic!(
            "the motion-capture folder {} is missing (CI=true, so this is a failure, not a skip)",
            dir.display()
        );
    }
    eprintln!(
        "skipping: the motion-capture folder {} is absent (set EKONTE_MOTION_DATA to point elsewhere)",
        dir.display()
    );
    None
}

/// Every `.bvh` file under `dir` (recursively), sorted by path so runs are repeatable.
pub fn list_bvh(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("bvh")) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// All BVH files of the shared capture, or `None` when the folder is absent (see [`motion_dir`]).
pub fn all_bvh_files() -> Option<Vec<PathBuf>> {
    motion_dir().map(|d| list_bvh(&d))
}

/// The Bandai Namco dataset-1 BVH files (`bandai-namco-1/`), sorted.
pub fn bandai_bvh_files() -> Option<Vec<PathBuf>> {
    motion_dir().map(|d| list_bvh(&d.join("bandai-namco-1")))
}

/// The CMU BVH files (`cmu/`), sorted.
pub fn cmu_bvh_files() -> Option<Vec<PathBuf>> {
    motion_dir().map(|d| list_bvh(&d.join("cmu")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_shared_files_when_present() {
        let Some(dir) = motion_dir() else { return };
        let all = list_bvh(&dir);
        assert!(!all.is_empty(), "no BVH files under {}", dir.display());
        let bandai = bandai_bvh_files().unwrap_or_default();
        let cmu = cmu_bvh_files().unwrap_or_default();
        assert_eq!(bandai.len() + cmu.len(), all.len());
        assert!(all.windows(2).all(|w| w[0] < w[1]));
    }
}
