//! `ekonte motion …`: the motion library from the command line.

use crate::db_library::DbLibrary;
use anyhow::Context;
use clap::Subcommand;
use ekonte_motion::eigenspace::KChoice;
use ekonte_motion::retarget::{self, clip_to_bvh};
use ekonte_motion::segment::{segment_clip, SegmentParams};
use ekonte_motion::{builtin, Clip};
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum MotionCommand {
    /// Import BVH files (or folders of them) into the library in the database: a project's, or
    /// with no --project the site-wide library every project sees. Nothing is stored unless every
    /// file imports.
    Import {
        #[arg(required = true)]
        files: Vec<PathBuf>,
        #[arg(
            long = "db",
            env = "EKONTE_DATABASE_URL",
            default_value = "sqlite://ekonte.db"
        )]
        database_url: String,
        /// The project whose library receives the clips.
        #[arg(long)]
        project: Option<String>,
    },
    /// Split a BVH file's motion into segments by minimum description length.
    Segment {
        file: PathBuf,
        /// Print the contract's segments JSON.
        #[arg(long)]
        json: bool,
        /// Eigenspace dimensions (the design uses 2).
        #[arg(long, default_value_t = 2)]
        dims: usize,
    },
    /// Retarget a BVH file to the canonical 15-joint body and write it (or a frame range) as BVH.
    Export {
        file: PathBuf,
        /// Where to write the canonical BVH.
        #[arg(long)]
        out: PathBuf,
        /// First frame to export (inclusive, 0-based).
        #[arg(long)]
        start: Option<usize>,
        /// Frame to stop before (exclusive).
        #[arg(long)]
        end: Option<usize>,
        /// Export the N-th MDL segment of the clip (as `segment` lists them) instead of a range.
        #[arg(long, conflicts_with_all = ["start", "end"])]
        segment: Option<usize>,
    },
    /// Fill the frames between key poses (the contract's keys JSON) with motion from a library,
    /// and print the in-between JSON or canonical BVH.
    Inbetween {
        keys: PathBuf,
        /// BVH files or folders to build the library from, or `builtin` (the default).
        #[arg(long, num_args = 1..)]
        library: Vec<PathBuf>,
        #[command(flatten)]
        db: DbLibrary,
        #[arg(long, value_enum, default_value_t = InbetweenFormat::Json)]
        format: InbetweenFormat,
    },
    /// Write the built-in motion library as BVH files, one per clip.
    Builtin {
        /// Folder to write into (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Seed of the variations.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// Output of `ekonte motion inbetween`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum InbetweenFormat {
    Json,
    Bvh,
}

pub fn run(cmd: MotionCommand) -> anyhow::Result<()> {
    match cmd {
        MotionCommand::Inbetween {
            keys,
            library,
            db,
            format,
        } => inbetween(&keys, &library, &db, format),
        MotionCommand::Import {
            files,
            database_url,
            project,
        } => crate::import_cmd::run(&files, &database_url, project.as_deref()),
        MotionCommand::Segment { file, json, dims } => segment(&file, json, dims),
        MotionCommand::Export {
            file,
            out,
            start,
            end,
            segment,
        } => export(&file, &out, start, end, segment),
        MotionCommand::Builtin { out, seed } => write_builtin(&out, seed),
    }
}

fn import(file: &Path) -> anyhow::Result<(Clip, retarget::RetargetReport)> {
    Ok(retarget::read_bvh_file(file)?)
}

fn segment(file: &Path, json: bool, dims: usize) -> anyhow::Result<()> {
    if dims == 0 {
        anyhow::bail!("--dims must be at least 1");
    }
    let (clip, report) = import(file)?;
    let (es, seg) = segment_clip(&clip, KChoice::Fixed(dims), &SegmentParams::default())
        .with_context(|| format!("{}: eigenspace", file.display()))?;
    if json {
        println!("{}", serde_json::to_string(&seg.to_contract())?);
        return Ok(());
    }
    println!("{}: {report}", file.display());
    println!(
        "{} frames at {} fps, {} eigen-dimensions (contribution ratio {:.1} %), {} segments",
        seg.frames,
        seg.fps,
        seg.dims,
        es.contribution_ratio() * 100.0,
        seg.segments.len()
    );
    println!(
        "{:>4}  {:>7}  {:>7}  {:>8}  {:>8}  {:>7}",
        "#", "start", "end", "start s", "end s", "bits"
    );
    for (i, s) in seg.segments.iter().enumerate() {
        println!(
            "{:>4}  {:>7}  {:>7}  {:>8.2}  {:>8.2}  {:>7.0}",
            i,
            s.start,
            s.end,
            s.start as f64 / seg.fps,
            s.end as f64 / seg.fps,
            s.bits
        );
    }
    Ok(())
}

fn export(
    file: &Path,
    out: &Path,
    start: Option<usize>,
    end: Option<usize>,
    segment: Option<usize>,
) -> anyhow::Result<()> {
    let (clip, _) = import(file)?;
    let n = clip.poses.len();
    let (s, e) = match segment {
        Some(i) => {
            let (_, seg) = segment_clip(&clip, KChoice::default(), &SegmentParams::default())
                .with_context(|| format!("{}: eigenspace", file.display()))?;
            let count = seg.segments.len();
            let s = seg.segments.get(i).with_context(|| {
                format!(
                    "{}: segment {i} does not exist ({count} segments)",
                    file.display()
                )
            })?;
            (s.start, s.end)
        }
        None => (start.unwrap_or(0), end.unwrap_or(n)),
    };
    if s >= e || e > n {
        anyhow::bail!(
            "{}: frame range {s}..{e} is not within the clip's {n} frames",
            file.display()
        );
    }
    let part = clip.slice(s, e);
    std::fs::write(out, clip_to_bvh(&part).to_bvh_string())
        .with_context(|| format!("{}: cannot write", out.display()))?;
    eprintln!(
        "{}: wrote frames {s}..{e} of {} on the canonical skeleton",
        out.display(),
        file.display()
    );
    Ok(())
}

fn write_builtin(dir: &Path, seed: u64) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let clips = builtin::clips(seed);
    let mut seconds = 0.0;
    for clip in &clips {
        let path = dir.join(format!("{}.bvh", clip.name));
        std::fs::write(&path, clip_to_bvh(clip).to_bvh_string())
            .with_context(|| format!("{}: cannot write", path.display()))?;
        seconds += clip.duration_s();
    }
    eprintln!(
        "{}: wrote {} built-in clips, {seconds:.0} s at {} fps",
        dir.display(),
        clips.len(),
        builtin::FPS
    );
    Ok(())
}

fn inbetween(
    keys: &Path,
    library: &[PathBuf],
    db: &DbLibrary,
    format: InbetweenFormat,
) -> anyhow::Result<()> {
    use ekonte_motion::inbetween::{inbetween_json, OutputFormat};
    use ekonte_motion::library::Library;
    let text = std::fs::read_to_string(keys)
        .with_context(|| format!("{}: cannot read", keys.display()))?;
    let builtin = library.is_empty() || (library.len() == 1 && library[0] == Path::new("builtin"));
    let kit = db.kit()?;
    let owned;
    let lib = match &kit {
        Some(kit) => &kit.library,
        None if builtin => {
            owned = Library::builtin(1)?;
            &owned
        }
        None => {
            owned = Library::from_paths(library, KChoice::default(), &SegmentParams::default())?;
            &owned
        }
    };
    let format = match format {
        InbetweenFormat::Json => OutputFormat::Json,
        InbetweenFormat::Bvh => OutputFormat::Bvh,
    };
    let out = inbetween_json(&text, lib, format)
        .map_err(|e| anyhow::anyhow!("{}: {e}", keys.display()))?;
    println!("{out}");
    Ok(())
}
