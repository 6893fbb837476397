//! The one ekonte binary: `ekonte serve | worker | motion … | pose …`.

use clap::{Parser, Subcommand};

mod db_library;
mod import_cmd;
mod motion_cmd;
mod pose_cmd;
mod serve_cmd;

#[derive(Parser)]
#[command(
    name = "ekonte",
    version,
    about = "Storyboards whose stick figures come alive"
)]
struct Cli {
    /// Log format: `text` or `json`.
    #[arg(long, env = "EKONTE_LOG_FORMAT", default_value = "text", global = true)]
    log_format: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the API and the web client, with a job pool inside.
    Serve(serve_cmd::ServeArgs),
    /// Run jobs only, against the same database as the servers.
    Worker(serve_cmd::WorkerArgs),
    /// Motion library tools: import, segment, export, in-between.
    #[command(subcommand)]
    Motion(motion_cmd::MotionCommand),
    /// Pose estimation from a sketch.
    #[command(subcommand)]
    Pose(pose_cmd::PoseCommand),
}

fn init_logging(format: &str) {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_env("EKONTE_LOG").unwrap_or_else(|_| EnvFilter::new("info,sqlx=warn"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    if format == "json" {
        builder.json().init();
    } else {
        builder.init();
    }
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Serve(args) => {
            init_logging(&cli.log_format);
            serve_cmd::serve(args)
        }
        Command::Worker(args) => {
            init_logging(&cli.log_format);
            serve_cmd::worker(args)
        }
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
