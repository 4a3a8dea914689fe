//! The command line: clap flags, turned into configuration overrides (the last layer), and the
//! process entry point with its exit codes.

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use homeward_transport::config::{Loader, Override};
use homeward_transport::logging::LogFormat;
use homeward_transport::{logging, session, shutdown, Exit};

use crate::config::{AgentConfig, ENV_PREFIX};

/// Flags of `homeward-agent`. Each sets a configuration field (see the README's reference);
/// flags win over `HOMEWARD_*` environment variables, which win over the `--config` file.
#[derive(Debug, Parser)]
#[command(
    name = "homeward-agent",
    version,
    about = "Homeward per-robot daemon: energy-sufficiency safety filter and arrival-time gossip over Zenoh"
)]
pub struct Cli {
    /// TOML configuration file (unknown fields are errors).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Fleet id (`fleet`).
    #[arg(long)]
    pub fleet: Option<String>,
    /// Robot id (`robot`).
    #[arg(long)]
    pub robot: Option<String>,
    /// Run the embedded simulated robot (`sim.enabled = true`).
    #[arg(long)]
    pub sim: bool,
    /// Fleet-clock speed-up (`clock.speedup`).
    #[arg(long, value_name = "FACTOR")]
    pub speedup: Option<f64>,
    /// Fleet-clock epoch, Unix seconds (`clock.epoch`).
    #[arg(long, value_name = "UNIX_S")]
    pub epoch: Option<f64>,
    /// Zenoh endpoint to listen on, repeatable (`zenoh.listen`, replaces the list).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh endpoint to connect to, repeatable (`zenoh.connect`, replaces the list).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh JSON5 configuration file (`zenoh.config_file`).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh override `KEY:VALUE`, VALUE in JSON5, repeatable (`zenoh.overrides`, replaces the list).
    #[arg(long, value_name = "KEY:VALUE")]
    pub zenoh_cfg: Vec<String>,
    /// Log format: `text` or `json` (`log.format`).
    #[arg(long, value_name = "FORMAT")]
    pub log_format: Option<LogFormat>,
    /// Set any field: `--set gossip.rate_hz=10`, repeatable (TOML value or plain string).
    #[arg(long, value_name = "PATH=VALUE")]
    pub set: Vec<String>,
    /// Print the merged configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}

impl Cli {
    /// The flags as configuration overrides, in a fixed order (`--set` last).
    pub fn overrides(&self) -> Result<Vec<Override>, homeward_transport::ConfigError> {
        let mut o = Vec::new();
        if let Some(v) = &self.fleet {
            o.push(Override::flag("--fleet", "fleet", v.as_str()));
        }
        if let Some(v) = &self.robot {
            o.push(Override::flag("--robot", "robot", v.as_str()));
        }
        if self.sim {
            o.push(Override::flag("--sim", "sim.enabled", true));
        }
        if let Some(v) = self.speedup {
            o.push(Override::flag("--speedup", "clock.speedup", v));
        }
        if let Some(v) = self.epoch {
            o.push(Override::flag("--epoch", "clock.epoch", v));
        }
        let list = |v: &[String]| toml::Value::Array(v.iter().map(|s| s.as_str().into()).collect());
        if !self.listen.is_empty() {
            o.push(Override::flag(
                "--listen",
                "zenoh.listen",
                list(&self.listen),
            ));
        }
        if !self.connect.is_empty() {
            o.push(Override::flag(
                "--connect",
                "zenoh.connect",
                list(&self.connect),
            ));
        }
        if let Some(p) = &self.zenoh_config {
            o.push(Override::flag(
                "--zenoh-config",
                "zenoh.config_file",
                p.display().to_string(),
            ));
        }
        if !self.zenoh_cfg.is_empty() {
            o.push(Override::flag(
                "--zenoh-cfg",
                "zenoh.overrides",
                list(&self.zenoh_cfg),
            ));
        }
        if let Some(f) = self.log_format {
            let s = match f {
                LogFormat::Text => "text",
                LogFormat::Json => "json",
            };
            o.push(Override::flag("--log-format", "log.format", s));
        }
        for s in &self.set {
            o.push(Override::parse_assignment("--set", s)?);
        }
        Ok(o)
    }

    /// The merged, validated configuration.
    pub fn load(&self) -> Result<AgentConfig, homeward_transport::ConfigError> {
        let cfg: AgentConfig = Loader::new(ENV_PREFIX)
            .file(self.config.as_deref())
            .env(std::env::vars())
            .overrides(self.overrides()?)
            .load()?;
        Ok(cfg)
    }
}

/// The process: parse, load, log, run; returns the exit code.
pub fn main() -> Exit {
    let cli = Cli::parse();
    let cfg = match cli.load() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("homeward-agent: configuration error: {e}");
            return Exit::Config;
        }
    };
    // Zenoh's own checks of the session settings (file, KEY:VALUE) are configuration errors too.
    if let Err(e) = cfg.zenoh.to_config() {
        eprintln!("homeward-agent: configuration error: {e}");
        return Exit::Config;
    }
    if cli.print_config {
        match toml::to_string_pretty(&cfg) {
            Ok(s) => {
                print!("{s}");
                return Exit::Ok;
            }
            Err(e) => {
                eprintln!("homeward-agent: cannot print the configuration: {e}");
                return Exit::Runtime;
            }
        }
    }
    if let Err(e) = logging::init(&cfg.log) {
        eprintln!("homeward-agent: configuration error: {e}");
        return Exit::Config;
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("homeward-agent")
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            tracing::error!(error = %e, "cannot start the tokio runtime");
            return Exit::Runtime;
        }
    };
    let result: anyhow::Result<()> = runtime.block_on(async move {
        let shutdown = shutdown::install()?;
        let session = session::open(&cfg.zenoh)
            .await
            .context("opening the zenoh session")?;
        crate::daemon::run(cfg, session, shutdown).await
    });
    // Zenoh's background tasks must not hold the exit.
    runtime.shutdown_timeout(std::time::Duration::from_millis(200));
    match result {
        Ok(()) => Exit::Ok,
        Err(e) => {
            tracing::error!("runtime failure: {e:#}");
            eprintln!("homeward-agent: runtime failure: {e:#}");
            Exit::Runtime
        }
    }
}
