//! `chango serve`: flags over the configuration file and environment, then
//! the service until stopped.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;

use crate::service::config::Settings;
use crate::service::domain::missions::Missions;
use crate::service::http::auth::Tokens;
use crate::service::http::server;
use crate::service::{telemetry, Application};

/// Flags of `chango serve` (each also settable in the file or by `CHANGO_*`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ServeArgs {
    /// Settings file (.toml or .json); also `CHANGO_CONFIG`.
    #[arg(long, env = "CHANGO_CONFIG")]
    pub config: Option<PathBuf>,
    /// Listen address, overriding the file and `CHANGO_LISTEN`.
    #[arg(long)]
    pub listen: Option<SocketAddr>,
    /// Database URL, overriding the file and `CHANGO_DATABASE_URL`.
    #[arg(long)]
    pub database_url: Option<String>,
    /// Design workers, overriding the file and `CHANGO_WORKERS`.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Bearer tokens file, overriding the file and `CHANGO_TOKENS_FILE`:
    /// one `ROLE TOKEN [LABEL]` a line, ROLE `designer` (may post: designs,
    /// assessments, selections, Monte Carlo sets, fits) or `reader` (may
    /// read), tokens of 16 characters or more; read again when it changes.
    /// Clients send `Authorization: Bearer TOKEN`. Without a tokens file
    /// the service has no auth and listens on loopback only.
    #[arg(long)]
    pub tokens_file: Option<PathBuf>,
    /// Check the settings and missions, print the settings in force, and exit.
    #[arg(long)]
    pub check: bool,
}

/// Settings from the file, the environment and the flags, then serve until
/// stopped (or, with `--check`, print the settings in force and exit).
pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    let mut settings = Settings::load(args.config.as_deref(), |k| std::env::var(k).ok())?;
    if let Some(l) = args.listen {
        settings.listen = l;
    }
    if let Some(u) = args.database_url {
        settings.database_url = u;
    }
    if let Some(w) = args.workers {
        settings.workers = w;
    }
    if let Some(t) = args.tokens_file {
        settings.tokens_file = Some(t);
    }
    settings.validate()?;
    telemetry::init(settings.log_format);
    if args.check {
        let missions = Missions::load(settings.mission_dir.as_deref())?;
        if let Some(p) = &settings.tokens_file {
            Tokens::from_file(p).map_err(|e| anyhow::anyhow!("tokens_file: {e}"))?;
        }
        println!(
            "{}",
            toml::to_string(&settings).unwrap_or_else(|_| format!("{settings:?}"))
        );
        server::check_open_file_limit(&settings)?;
        if let Some(limit) = server::open_file_limit() {
            println!(
                "# open-file limit: {limit} (max_connections + connection_reserve + {} must fit)",
                server::FDS_KEPT
            );
        }
        println!(
            "# missions: {}",
            missions
                .iter()
                .map(|m| m.data.id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        return Ok(());
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(settings.runtime_threads_in_force())
        .enable_all()
        .thread_name("chango-http")
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async move {
        Application::build(settings)
            .await?
            .run_until_stopped()
            .await
    })
}
