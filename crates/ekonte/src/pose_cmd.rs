//! `ekonte pose …`: pose estimation from the command line.

use anyhow::Context;
use clap::Subcommand;
use ekonte_pose::estimate::READ_BODY_STEPS;
use ekonte_pose::{Estimator, EstimatorConfig, PosePrior, Sketch};
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum PoseCommand {
    /// Estimate the 3D pose of the stick figure in a sketch JSON file.
    Estimate {
        sketch: PathBuf,
        /// Print the contract's pose JSON.
        #[arg(long)]
        json: bool,
        /// BVH files or folders to build the prior library from, or `builtin` (the default).
        #[arg(long, num_args = 1..)]
        library: Vec<String>,
        /// Read the figure's body (its bones' lengths, its shoulders' and hips' widths) from the
        /// drawing as well as its pose, instead of reading it on the library's typical body:
        /// far closer for a figure drawn with other proportions, about 30 times slower.
        #[arg(long)]
        read_body: bool,
    },
}

pub fn run(cmd: PoseCommand) -> anyhow::Result<()> {
    match cmd {
        PoseCommand::Estimate {
            sketch,
            json,
            library,
            read_body,
        } => estimate(&sketch, json, &library, read_body),
    }
}

fn estimate(path: &Path, json: bool, library: &[String], read_body: bool) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the sketch", path.display()))?;
    // SketchError's JSON variant carries the line and column; prefix the file.
    let sketch =
        Sketch::from_json_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let prior = load_prior(library)?;
    let config = EstimatorConfig {
        body_steps: if read_body {
            READ_BODY_STEPS.to_vec()
        } else {
            Vec::new()
        },
        ..EstimatorConfig::default()
    };
    let estimator = Estimator::with_config(prior, config);
    let estimate = estimator
        .estimate(&sketch)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&estimate)?);
    } else {
        println!(
            "{}: pose estimated, reprojection error {:.1} px, {} alternative(s){}{}",
            path.display(),
            estimate.reprojection_error_px,
            estimate.alternatives.len(),
            if estimate.inferred.is_empty() {
                String::new()
            } else {
                format!(
                    ", inferred from the prior: {}",
                    estimate
                        .inferred
                        .iter()
                        .map(|p| p.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            },
            if estimate.low_confidence {
                " (low confidence)"
            } else {
                ""
            },
        );
    }
    Ok(())
}

/// The prior from `--library` arguments: BVH files and folders, or `builtin`.
fn load_prior(library: &[String]) -> anyhow::Result<PosePrior> {
    if library.is_empty() || library.iter().all(|l| l == "builtin") {
        return builtin_prior();
    }
    let mut clips = Vec::new();
    for arg in library {
        if arg == "builtin" {
            continue;
        }
        let p = Path::new(arg);
        let files = if p.is_dir() {
            ekonte_motion::library::bvh_files_under(p)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
        } else {
            vec![p.to_path_buf()]
        };
        if files.is_empty() {
            anyhow::bail!("{}: no .bvh files found", p.display());
        }
        for f in files {
            let (clip, _) = ekonte_motion::retarget::read_bvh_file(&f)?;
            clips.push(clip);
        }
    }
    PosePrior::from_clips(&clips, 2).context("building the pose prior from the library")
}

/// The built-in prior: ekonte's generated motion library.
fn builtin_prior() -> anyhow::Result<PosePrior> {
    PosePrior::builtin().context("building the built-in pose prior")
}
