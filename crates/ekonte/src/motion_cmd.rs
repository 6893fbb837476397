//! `ekonte motion …`: the motion library from the command line.

use clap::Subcommand;

#[derive(Subcommand)]
pub enum MotionCommand {
    /// Split a BVH file's motion into segments by minimum description length.
    Segment {
        file: std::path::PathBuf,
        /// Print the contract's segments JSON.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: MotionCommand) -> anyhow::Result<()> {
    match cmd {
        MotionCommand::Segment { file, .. } => {
            anyhow::bail!("{}: segmentation is not built yet", file.display())
        }
    }
}
