//! The server's API tests, one module each, in one test binary: linked once (each binary links
//! the whole server), and their tests run side by side, where eight binaries ran one after
//! another. The live channel's heartbeat test keeps a binary of its own (`tests/live_heartbeat.rs`):
//! it shortens the allowed silence for its whole process.

mod common;

mod api_flow;
mod authorization;
mod generate_api;
mod jobs_api;
mod live;
mod messages_api;
mod motion_api;
mod pose_api;
