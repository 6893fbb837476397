//! `ekonte motion import FILE… [--db URL] [--project ID]`: BVH files into the database's motion
//! library, with a progress bar for long imports. Every file is parsed and retargeted before
//! anything is stored; the library is then rebuilt and segmented.

use anyhow::Context;
use ekonte_store::motion::LibraryCache;
use ekonte_store::Store;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Files named on the command line, with folders expanded to the BVH files under them.
fn expand(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            out.extend(ekonte_motion::library::bvh_files_under(p)?);
        } else if p.exists() {
            out.push(p.clone());
        } else {
            anyhow::bail!("{}: no such file or folder", p.display());
        }
    }
    if out.is_empty() {
        anyhow::bail!(
            "no BVH files found in {}",
            paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(out)
}

pub fn run(paths: &[PathBuf], database_url: &str, project: Option<&str>) -> anyhow::Result<()> {
    let files = expand(paths)?;
    let bar = ProgressBar::new(files.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:40}] {pos}/{len} {wide_msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix("importing");
    let mut clips = Vec::new();
    let mut frames = 0usize;
    for f in &files {
        bar.set_message(f.display().to_string());
        let (clip, report) = ekonte_motion::retarget::read_bvh_file(f)?;
        frames += clip.poses.len();
        bar.println(format!(
            "{}: {} frames at {} fps, {:?} names, mapping residual {:.2} cm",
            f.display(),
            clip.poses.len(),
            clip.fps,
            report.family,
            report.residual_mean_m * 100.0
        ));
        clips.push((source_name(f), clip));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let runtime = tokio::runtime::Runtime::new().context("cannot start the async runtime")?;
    runtime.block_on(async move {
        let store = Store::connect(database_url).await.with_context(|| {
            format!(
                "cannot open the database {}",
                ekonte_store::redact(database_url)
            )
        })?;
        let key = match project {
            Some(p) => {
                if !store.project_exists(p).await? {
                    anyhow::bail!("project {p} not found");
                }
                p.to_string()
            }
            None => ekonte_store::motion::BUILTIN.to_string(),
        };
        let job = format!("cli-{}", ekonte_store::new_id());
        let stored = store.replace_import(project, &job, &clips).await?;
        eprintln!("segmenting the library…");
        let libraries = LibraryCache::default();
        let kit = libraries.get(&store, &key).await?;
        println!(
            "imported {} clips ({frames} frames); the library now has {} clips and {} segments",
            stored.len(),
            kit.library.clips.len(),
            kit.library.segments.len()
        );
        Ok(())
    })
}

fn source_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}
