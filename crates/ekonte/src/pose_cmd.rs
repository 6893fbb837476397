//! `ekonte pose …`: pose estimation from the command line.

use crate::db_library::DbLibrary;
use anyhow::Context;
use clap::Subcommand;
use ekonte_pose::estimate::READ_BODY_STEPS;
use ekonte_pose::{Estimator, EstimatorConfig, PosePrior, Sketch};
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum PoseCommand {
    /// Estimate the 3D pose of the stick figure in a sketch JSON file. Given several, the library
    /// is built once and each is read in turn: one line each, or with --json one JSON object a
    /// line, `{"sketch": PATH, "pose": POSE}` or `{"sketch": PATH, "error": MESSAGE}`.
    Estimate {
        #[arg(required = true)]
        sketches: Vec<PathBuf>,
        /// Print the contract's pose JSON.
        #[arg(long)]
        json: bool,
        /// BVH files or folders to build the prior library from, or `builtin` (the default).
        #[arg(long, num_args = 1..)]
        library: Vec<String>,
        #[command(flatten)]
        db: DbLibrary,
        /// Read the figure's body (its bones' lengths, its shoulders' and hips' widths) from the
        /// drawing as well as its pose, instead of reading it on the library's typical body:
        /// far closer for a figure drawn with other proportions, about 30 times slower.
        #[arg(long, conflicts_with = "body")]
        read_body: bool,
        /// Read the figure on this body: eight comma-separated factors on the typical body's
        /// measures, as `ekonte pose body` prints them.
        #[arg(long, value_delimiter = ',', num_args = 1)]
        body: Option<Vec<f64>>,
        /// The figure's height in metres (0.3–3), as a character's: the readings are scaled
        /// about the camera's centre to it (default: the body's own, 1.75 m on the built-in
        /// library).
        #[arg(long, value_name = "METRES")]
        height: Option<f64>,
    },
    /// Read one body from several drawings of a figure (a character's): the factors on the
    /// typical body's measures (torso, head, upper arm, forearm, thigh, shin, shoulder width,
    /// hip width) whose readings of all the drawings cost least.
    Body {
        #[arg(required = true)]
        sketches: Vec<PathBuf>,
        /// Print the measures and factors as JSON.
        #[arg(long)]
        json: bool,
        /// BVH files or folders to build the prior library from, or `builtin` (the default).
        #[arg(long, num_args = 1..)]
        library: Vec<String>,
        #[command(flatten)]
        db: DbLibrary,
    },
}

pub fn run(cmd: PoseCommand) -> anyhow::Result<()> {
    match cmd {
        PoseCommand::Estimate {
            sketches,
            json,
            library,
            db,
            read_body,
            body,
            height,
        } => estimate(
            &sketches,
            json,
            &(library, db),
            read_body,
            body.as_deref(),
            height,
        ),
        PoseCommand::Body {
            sketches,
            json,
            library,
            db,
        } => read_body(&sketches, json, &(library, db)),
    }
}

/// A sketch JSON file, its errors prefixed with the file (the JSON's carry the line and column).
fn read_sketch(path: &Path) -> anyhow::Result<Sketch> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the sketch", path.display()))?;
    Sketch::from_json_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// Where the prior comes from: `--library` paths (or the built-in library), or `--db`.
type Source = (Vec<String>, DbLibrary);

/// An estimator on the prior from `--library` or `--db` that reads bodies at the CLI's steps.
fn body_reader((library, db): &Source) -> anyhow::Result<Estimator> {
    let config = EstimatorConfig {
        body_steps: READ_BODY_STEPS.to_vec(),
        ..EstimatorConfig::default()
    };
    Ok(match db.kit()? {
        Some(kit) => kit.estimator.configured(config),
        None => Estimator::with_config(load_prior(library)?, config),
    })
}

fn estimate(
    paths: &[PathBuf],
    json: bool,
    library: &Source,
    read_body: bool,
    body: Option<&[f64]>,
    height: Option<f64>,
) -> anyhow::Result<()> {
    let height = height
        .map(ekonte_pose::prior::height_m)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--height {e}"))?;
    let body = body
        .map(ekonte_pose::prior::body_factors)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--body: {e}"))?;
    // One sketch is read before the library is built, so that a bad file says so at once.
    let single = match paths {
        [path] => Some(read_sketch(path)?),
        _ => None,
    };
    let reader = body_reader(library)?;
    let estimator = match body {
        Some(f) => reader.on_factors(&f),
        None if read_body => reader,
        None => reader.configured(EstimatorConfig::default()),
    };
    let read = |path: &Path, sketch: &Sketch| {
        estimator
            .estimate_at(sketch, height)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    };
    if let (Some(sketch), [path]) = (single, paths) {
        let estimate = read(path, &sketch)?;
        if json {
            println!("{}", serde_json::to_string_pretty(&estimate)?);
        } else {
            println!("{}", summary(path, &estimate));
        }
        return Ok(());
    }
    // Several: every one is read and reported, the failures too, and the command fails if any did.
    let mut failed = 0;
    for path in paths {
        match read_sketch(path).and_then(|sketch| read(path, &sketch)) {
            Ok(estimate) if json => println!(
                "{}",
                serde_json::json!({"sketch": path.display().to_string(), "pose": estimate})
            ),
            Ok(estimate) => println!("{}", summary(path, &estimate)),
            Err(e) => {
                failed += 1;
                eprintln!("error: {e:#}");
                if json {
                    let error = format!("{e:#}");
                    let sketch = path.display().to_string();
                    println!("{}", serde_json::json!({"sketch": sketch, "error": error}));
                }
            }
        }
    }
    if failed > 0 {
        anyhow::bail!("{failed} of {} sketches could not be read", paths.len());
    }
    Ok(())
}

/// What the command says of an estimate without --json.
fn summary(path: &Path, estimate: &ekonte_pose::Estimate) -> String {
    format!(
        "{}: pose estimated, reprojection error {:.1} px, {} alternative(s){}{}{}",
        path.display(),
        estimate.reprojection_error_px,
        estimate.alternatives.len(),
        match &estimate.body {
            Some(b) => format!(
                ", read on the build {}",
                ekonte_pose::prior::BODY_SHAPE
                    .iter()
                    .zip(b.0)
                    .map(|(m, f)| format!("{} {f:.2}", m.name()))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            None => String::new(),
        },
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
    )
}

fn read_body(paths: &[PathBuf], json: bool, library: &Source) -> anyhow::Result<()> {
    let sketches = paths
        .iter()
        .map(|p| read_sketch(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let factors = body_reader(library)?
        .read_body_of(&sketches)
        .map_err(|e| anyhow::anyhow!("{}: {e}", paths[0].display()))?;
    let measures: Vec<&str> = ekonte_pose::prior::BODY_SHAPE
        .iter()
        .map(|m| m.name())
        .collect();
    if json {
        let out = serde_json::json!({"measures": measures, "factors": factors});
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let pairs: Vec<String> = measures
            .iter()
            .zip(&factors)
            .map(|(m, f)| format!("{m} {f:.3}"))
            .collect();
        println!(
            "body read from {} drawing(s): {}\n--body {}",
            sketches.len(),
            pairs.join(", "),
            factors.map(|f| format!("{f}")).join(",")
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
