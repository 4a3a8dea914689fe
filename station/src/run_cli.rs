//! `homeward-station run`: flags → layered configuration → the service ([`crate::service`]).
//!
//! Exit codes ([`homeward_transport::Exit`]): 0 after a graceful shutdown (SIGINT/SIGTERM),
//! 1 for a runtime failure (Zenoh session, log file), 2 for an invalid configuration or
//! command line (nothing was started), 130 when a second signal interrupts the shutdown.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use homeward_transport::logging::{self, LogFormat};
use homeward_transport::{shutdown, Exit, Loader, Override, ZenohMode};

use crate::service::{self, config::StationConfig, config::ENV_PREFIX};

/// Arguments of `homeward-station run`. Every flag overrides the TOML file and the
/// `HOMEWARD_*` environment; unset flags leave them alone.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// TOML configuration file (fields as in the README's configuration reference).
    #[arg(long, short = 'c', value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Fleet id (config `fleet`).
    #[arg(long)]
    pub fleet: Option<String>,
    /// Station id (config `station`).
    #[arg(long)]
    pub station: Option<String>,
    /// Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7450 (repeatable; replaces `zenoh.listen`).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable; replaces `zenoh.connect`).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh mode: peer or client (config `zenoh.mode`).
    #[arg(long, value_parser = parse_mode)]
    pub mode: Option<ZenohMode>,
    /// Station centre `X,Y`, m (config `position`, default 0,0).
    #[arg(long, value_name = "X,Y", value_parser = parse_point, allow_hyphen_values = true)]
    pub position: Option<[f64; 2]>,
    /// Charging radius δ, m (config `radius`, default 0.3).
    #[arg(long, allow_negative_numbers = true)]
    pub radius: Option<f64>,
    /// Charging time T_ch, s (config `t_ch`, default 25).
    #[arg(long = "t-ch", allow_negative_numbers = true)]
    pub t_ch: Option<f64>,
    /// Desired separation of arrivals δ_t, s (config `delta_t`, default 165).
    #[arg(long = "delta-t", allow_negative_numbers = true)]
    pub delta_t: Option<f64>,
    /// Width of the queueing ring around the region, m (config `queue_ring`, default 0.3).
    #[arg(long = "queue-ring", allow_negative_numbers = true)]
    pub queue_ring: Option<f64>,
    /// Silence after which a robot is not counted (and departs as lost), fleet s (default 10).
    #[arg(long = "stale-after", allow_negative_numbers = true)]
    pub stale_after: Option<f64>,
    /// A robot id of the fleet (repeatable; replaces `members`): other ids are refused.
    #[arg(long = "member", value_name = "ROBOT")]
    pub members: Vec<String>,
    /// How far ahead an estimate may be stamped, fleet s (config `max_future_s`, default one
    /// wall second).
    #[arg(long = "max-future", allow_negative_numbers = true)]
    pub max_future: Option<f64>,
    /// The agents' gossip rate, wall Hz (config `gossip_rate_hz`, default 5).
    #[arg(long = "gossip-rate", allow_negative_numbers = true)]
    pub gossip_rate: Option<f64>,
    /// No lost departure this long after a start, fleet s (config `reconnect_window_s`,
    /// default speedup × (lease + 2 gossip periods)).
    #[arg(long = "reconnect-window", allow_negative_numbers = true)]
    pub reconnect_window: Option<f64>,
    /// Status publication rate, Hz (config `status_rate_hz`, default 1).
    #[arg(long = "status-rate", allow_negative_numbers = true)]
    pub status_rate: Option<f64>,
    /// Durable event log file (default `<state-dir>/homeward-station-<station>.log`).
    #[arg(long = "log-path", value_name = "FILE")]
    pub log_path: Option<PathBuf>,
    /// Directory of the default event log file (default the working directory).
    #[arg(long = "state-dir", value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Serve the operators' dashboard on IP:PORT, e.g. 127.0.0.1:8080 (config
    /// `dashboard.listen`; beyond loopback it needs `dashboard.token`).
    #[arg(long = "http", value_name = "IP:PORT")]
    pub http: Option<String>,
    /// Record every estimate, status and event to this MCAP file (config `dashboard.record`).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Fleet clock speed-up (config `clock.speedup`, default 1).
    #[arg(long, allow_negative_numbers = true)]
    pub speedup: Option<f64>,
    /// Fleet clock epoch, Unix s (config `clock.epoch`, default 0).
    #[arg(long, allow_negative_numbers = true)]
    pub epoch: Option<f64>,
    /// Log format: text or json (config `log.format`).
    #[arg(long = "log-format")]
    pub log_format: Option<LogFormat>,
    /// Zenoh configuration override KEY:VALUE, VALUE in JSON5 (repeatable, appends).
    #[arg(long = "zenoh-cfg", value_name = "KEY:VALUE")]
    pub zenoh_cfg: Vec<String>,
    /// Any configuration field: path.to.field=value (TOML value; repeatable, applied last).
    #[arg(long, value_name = "FIELD=VALUE")]
    pub set: Vec<String>,
}

fn parse_mode(s: &str) -> Result<ZenohMode, String> {
    match s {
        "peer" => Ok(ZenohMode::Peer),
        "client" => Ok(ZenohMode::Client),
        _ => Err(format!("`{s}`: expected `peer` or `client`")),
    }
}

fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let parse = |c: &str| {
        c.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{s}`: expected X,Y in metres, e.g. 1.5,-2"))
    };
    match s.split_once(',') {
        Some((x, y)) => Ok([parse(x)?, parse(y)?]),
        None => Err(format!("`{s}`: expected X,Y in metres, e.g. 1.5,-2")),
    }
}

fn strings(v: &[String]) -> toml::Value {
    toml::Value::Array(v.iter().cloned().map(toml::Value::String).collect())
}

impl RunArgs {
    /// The flag layer of the configuration.
    pub fn overrides(&self) -> Result<Vec<Override>, homeward_transport::ConfigError> {
        let mut o = Vec::new();
        if let Some(v) = &self.fleet {
            o.push(Override::flag("--fleet", "fleet", v.as_str()));
        }
        if let Some(v) = &self.station {
            o.push(Override::flag("--station", "station", v.as_str()));
        }
        let lists = [
            ("--listen", "zenoh.listen", &self.listen),
            ("--connect", "zenoh.connect", &self.connect),
            ("--member", "members", &self.members),
            ("--zenoh-cfg", "zenoh.overrides", &self.zenoh_cfg),
        ];
        for (flag, field, v) in lists {
            if !v.is_empty() {
                o.push(Override::flag(flag, field, strings(v)));
            }
        }
        if let Some(m) = self.mode {
            let m = match m {
                ZenohMode::Peer => "peer",
                ZenohMode::Client => "client",
                ZenohMode::Router => "router",
            };
            o.push(Override::flag("--mode", "zenoh.mode", m));
        }
        let floats = [
            ("--radius", "radius", self.radius),
            ("--t-ch", "t_ch", self.t_ch),
            ("--delta-t", "delta_t", self.delta_t),
            ("--queue-ring", "queue_ring", self.queue_ring),
            ("--stale-after", "stale_after", self.stale_after),
            ("--status-rate", "status_rate_hz", self.status_rate),
            ("--max-future", "max_future_s", self.max_future),
            ("--gossip-rate", "gossip_rate_hz", self.gossip_rate),
            (
                "--reconnect-window",
                "reconnect_window_s",
                self.reconnect_window,
            ),
            ("--speedup", "clock.speedup", self.speedup),
            ("--epoch", "clock.epoch", self.epoch),
        ];
        for (flag, field, v) in floats {
            if let Some(v) = v {
                o.push(Override::flag(flag, field, v));
            }
        }
        if let Some([x, y]) = self.position {
            let point = toml::Value::Array(vec![x.into(), y.into()]);
            o.push(Override::flag("--position", "position", point));
        }
        let paths = [
            ("--log-path", "log_path", &self.log_path),
            ("--record", "dashboard.record", &self.record),
            ("--state-dir", "state_dir", &self.state_dir),
        ];
        for (flag, field, p) in paths {
            if let Some(p) = p {
                o.push(Override::flag(flag, field, p.display().to_string()));
            }
        }
        if let Some(a) = &self.http {
            o.push(Override::flag("--http", "dashboard.listen", a.as_str()));
        }
        if let Some(f) = self.log_format {
            let f = match f {
                LogFormat::Text => "text",
                LogFormat::Json => "json",
            };
            o.push(Override::flag("--log-format", "log.format", f));
        }
        for s in &self.set {
            o.push(Override::parse_assignment("--set", s)?);
        }
        Ok(o)
    }

    /// Merges defaults, the file, the environment and the flags.
    pub fn load(
        &self,
        env: impl IntoIterator<Item = (String, String)>,
    ) -> Result<StationConfig, homeward_transport::ConfigError> {
        Loader::new(ENV_PREFIX)
            .file(self.config.as_deref())
            .env(env)
            .overrides(self.overrides()?)
            .load()
    }
}

/// Runs the service; returns the process exit code.
pub fn run(args: &RunArgs) -> ExitCode {
    let cfg = match args.load(std::env::vars()) {
        Ok(cfg) => cfg,
        Err(e) => {
            eprintln!("homeward-station run: invalid configuration: {e}");
            return Exit::Config.into();
        }
    };
    if let Err(e) = logging::init(&cfg.log) {
        eprintln!("homeward-station run: {e}");
        return Exit::Config.into();
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            tracing::error!("cannot start the async runtime: {e}");
            return Exit::Runtime.into();
        }
    };
    let result = runtime.block_on(async {
        let shutdown = shutdown::install()?;
        service::run(cfg, shutdown).await
    });
    match result {
        Ok(()) => {
            tracing::info!("station stopped");
            Exit::Ok.into()
        }
        Err(e) => {
            tracing::error!("station failed: {e:#}");
            eprintln!("homeward-station run: {e:#}");
            Exit::Runtime.into()
        }
    }
}
