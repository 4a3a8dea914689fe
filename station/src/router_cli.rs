//! `homeward-station router`: a Zenoh router on the same pinned Zenoh as the fleet, for fleets
//! too large for a peer mesh (robots and stations connect to it as clients). With `[zenoh.tls]`
//! and `[access]` it is where the access rules are enforced for every client.

use std::process::ExitCode;

use clap::Args;
use homeward_common::access::{rules_for, AccessSettings};
use homeward_transport::config::{ConfigError, Validate};
use homeward_transport::flags::{CommonFlags, DaemonConfig};
use homeward_transport::logging::LogSettings;
use homeward_transport::{ZenohMode, ZenohSettings};
use serde::{Deserialize, Serialize};

use crate::service::config::ENV_PREFIX;

/// Arguments of `homeward-station router` (the shared daemon flags; `--robot`, `--speedup`
/// and `--epoch` do not apply).
#[derive(Debug, Clone, Args)]
pub struct RouterArgs {
    #[command(flatten)]
    pub common: CommonFlags,
}

/// Configuration of the router: defaults → TOML file → environment → flags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RouterConfig {
    /// Fleet id (the access rules name its keys). Default `"default"`.
    pub fleet: String,
    /// Zenoh (`[zenoh]`); the mode is always `router`. Listen on the fleet interface.
    pub zenoh: ZenohSettings,
    /// The fleet's members by role (`[access]`), enforced here for every client.
    pub access: Option<AccessSettings>,
    /// Logging (`[log]`).
    pub log: LogSettings,
}

impl Default for RouterConfig {
    fn default() -> Self {
        Self {
            fleet: "default".into(),
            zenoh: ZenohSettings {
                mode: ZenohMode::Router,
                ..ZenohSettings::default()
            },
            access: None,
            log: LogSettings::default(),
        }
    }
}

impl Validate for RouterConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if self.zenoh.mode != ZenohMode::Router {
            return Err(ConfigError::invalid(
                "zenoh.mode",
                "a router runs in mode `router`",
            ));
        }
        self.session_settings()?.validate("zenoh")
    }
}

impl DaemonConfig for RouterConfig {
    fn zenoh(&self) -> &ZenohSettings {
        &self.zenoh
    }
    fn log(&self) -> &LogSettings {
        &self.log
    }
    fn session_settings(&self) -> Result<ZenohSettings, ConfigError> {
        self.zenoh
            .with_access_control(rules_for(self.access.as_ref(), &self.fleet))
    }
}

/// Runs the router until SIGINT/SIGTERM.
pub fn run(args: &RouterArgs) -> ExitCode {
    let loaded = args.common.load::<RouterConfig>(ENV_PREFIX, Vec::new());
    let exit = homeward_transport::flags::run(
        "homeward-station router",
        loaded,
        args.common.print_config,
        |_cfg, session, mut shutdown| async move {
            tracing::info!(zid = %session.zid(), "router up");
            shutdown.recv().await;
            tracing::info!("router shutting down");
            let _ = session.close().await;
            Ok(())
        },
    );
    ExitCode::from(exit as u8)
}
