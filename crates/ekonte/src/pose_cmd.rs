//! `ekonte pose …`: pose estimation from the command line.

use clap::Subcommand;

#[derive(Subcommand)]
pub enum PoseCommand {
    /// Estimate the 3D pose of the stick figure in a sketch JSON file.
    Estimate {
        sketch: std::path::PathBuf,
        /// Print the contract's pose JSON.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: PoseCommand) -> anyhow::Result<()> {
    match cmd {
        PoseCommand::Estimate { sketch, .. } => {
            anyhow::bail!("{}: pose estimation is not built yet", sketch.display())
        }
    }
}
