//! The command line every Homeward process with a robot id shares (`homeward-agent`,
//! `homeward-sim robot`), and the one way such a process starts: flags → layered
//! configuration → checks → logging → runtime → Zenoh session → the daemon's own loop.

use std::future::Future;
use std::path::PathBuf;

use anyhow::Context as _;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::config::{ConfigError, Loader, Override, Validate};
use crate::logging::{self, LogFormat, LogSettings};
use crate::session::{self, ZenohSettings};
use crate::shutdown::{self, Shutdown};
use crate::Exit;

/// Flags that set configuration fields (each names its field). Flags win over the
/// `<PREFIX>*` environment variables, which win over the `--config` file.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CommonFlags {
    /// TOML configuration file (unknown fields are errors).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Fleet id (`fleet`).
    #[arg(long)]
    pub fleet: Option<String>,
    /// Robot id (`robot`).
    #[arg(long)]
    pub robot: Option<String>,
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
    /// Print the merged configuration, computed defaults filled in, as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}

impl CommonFlags {
    /// The flags as configuration overrides, in a fixed order, `extra` (a binary's own flags)
    /// before `--set`, which comes last.
    pub fn overrides(&self, extra: Vec<Override>) -> Result<Vec<Override>, ConfigError> {
        let mut o = Vec::new();
        if let Some(v) = &self.fleet {
            o.push(Override::flag("--fleet", "fleet", v.as_str()));
        }
        if let Some(v) = &self.robot {
            o.push(Override::flag("--robot", "robot", v.as_str()));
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
        o.extend(extra);
        for s in &self.set {
            o.push(Override::parse_assignment("--set", s)?);
        }
        Ok(o)
    }

    /// Defaults → file → environment (`env_prefix`) → flags, validated.
    pub fn load<C>(&self, env_prefix: &str, extra: Vec<Override>) -> Result<C, ConfigError>
    where
        C: Serialize + DeserializeOwned + Default + Validate,
    {
        Loader::new(env_prefix)
            .file(self.config.as_deref())
            .env(std::env::vars())
            .overrides(self.overrides(extra)?)
            .load()
    }
}

/// What [`run`] needs to know of a daemon's configuration.
pub trait DaemonConfig: Serialize {
    /// The Zenoh settings.
    fn zenoh(&self) -> &ZenohSettings;
    /// The log settings.
    fn log(&self) -> &LogSettings;
    /// The Zenoh settings the session opens with: [`DaemonConfig::zenoh`] with the daemon's
    /// access rules filled in.
    fn session_settings(&self) -> Result<ZenohSettings, ConfigError> {
        Ok(self.zenoh().clone())
    }
    /// The configuration as `--print-config` shows it (TOML, computed defaults filled in).
    fn printable(&self) -> Result<String, ConfigError> {
        toml::to_string_pretty(self).map_err(|e| ConfigError::Merged(e.to_string()))
    }
}

/// Starts a daemon `name` from its loaded configuration: Zenoh's own checks (exit 2 on a bad
/// setting), `--print-config`, logging, a multi-thread runtime, signals, the session, then
/// `daemon(cfg, session, shutdown)`. Returns the exit code.
pub fn run<C, F, Fut>(name: &str, loaded: Result<C, ConfigError>, print: bool, daemon: F) -> Exit
where
    C: DaemonConfig,
    F: FnOnce(C, zenoh::Session, Shutdown) -> Fut,
    Fut: Future<Output = anyhow::Result<()>>,
{
    let cfg = match loaded {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{name}: configuration error: {e}");
            return Exit::Config;
        }
    };
    // Loading validated the session settings (Zenoh's own checks, what this build cannot
    // enforce); building them again cannot fail for another reason.
    let settings = match cfg.session_settings() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: configuration error: {e}");
            return Exit::Config;
        }
    };
    if print {
        return match cfg.printable() {
            Ok(s) => {
                print!("{s}");
                Exit::Ok
            }
            Err(e) => {
                eprintln!("{name}: cannot print the configuration: {e}");
                Exit::Runtime
            }
        };
    }
    if let Err(e) = logging::init(cfg.log()) {
        eprintln!("{name}: configuration error: {e}");
        return Exit::Config;
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name(name)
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
        let session = session::open(&settings)
            .await
            .context("opening the zenoh session")?;
        daemon(cfg, session, shutdown).await
    });
    // Zenoh's background tasks must not hold the exit.
    runtime.shutdown_timeout(std::time::Duration::from_millis(200));
    match result {
        Ok(()) => Exit::Ok,
        Err(e) => {
            tracing::error!("runtime failure: {e:#}");
            eprintln!("{name}: runtime failure: {e:#}");
            Exit::Runtime
        }
    }
}
