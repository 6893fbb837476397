//! The one ekonte binary: `ekonte serve | worker | motion … | pose …`.

use clap::{Parser, Subcommand};

mod motion_cmd;
mod pose_cmd;

#[derive(Parser)]
#[command(name = "ekonte", version, about = "Storyboards whose stick figures come alive")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Motion library tools: import, segment, export, in-between.
    #[command(subcommand)]
    Motion(motion_cmd::MotionCommand),
    /// Pose estimation from a sketch.
    #[command(subcommand)]
    Pose(pose_cmd::PoseCommand),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Motion(cmd) => motion_cmd::run(cmd),
        Command::Pose(cmd) => pose_cmd::run(cmd),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
