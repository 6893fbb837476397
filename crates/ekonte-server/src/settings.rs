//! `ekonte serve` settings: each one a flag and an environment variable, with defaults that run on
//! a laptop.

use std::net::SocketAddr;

#[derive(Clone, Debug, clap::Args)]
pub struct ServeSettings {
    /// Database URL: `sqlite://FILE` (created on first start) or `postgres://user:pass@host/db`.
    #[arg(
        long = "db",
        env = "EKONTE_DATABASE_URL",
        default_value = "sqlite://ekonte.db"
    )]
    pub database_url: String,
    /// Address to listen on.
    #[arg(long, env = "EKONTE_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// SMTP server for mail, e.g. `smtp://localhost:2525` or `smtps://user:pass@host`; without it
    /// mail stays in the outbox.
    #[arg(long, env = "EKONTE_SMTP_URL")]
    pub smtp: Option<String>,
    /// The address people reach the server at, for links in mail. `https://…` also marks
    /// cookies Secure.
    #[arg(
        long,
        env = "EKONTE_PUBLIC_URL",
        default_value = "http://127.0.0.1:8080"
    )]
    pub public_url: String,
    /// Folder of the built web client to serve at `/`.
    #[arg(long, env = "EKONTE_WEB_DIR", default_value = "web/dist")]
    pub web_dir: std::path::PathBuf,
}

impl ServeSettings {
    /// Settings for tests and embedding: a database URL, an ephemeral port, no mail.
    pub fn for_database(database_url: &str) -> Self {
        ServeSettings {
            database_url: database_url.to_string(),
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            smtp: None,
            public_url: "http://127.0.0.1".into(),
            web_dir: "web/dist".into(),
        }
    }

    pub fn secure_cookies(&self) -> bool {
        self.public_url.starts_with("https://")
    }
}
