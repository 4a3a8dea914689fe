//! Configuration of `homeward-station run`: defaults → TOML file (`--config`) → environment
//! (`HOMEWARD_<FIELD>`, `HOMEWARD_<SECTION>__<FIELD>`) → flags, merged by
//! [`homeward_transport::Loader`]; unknown fields are refused everywhere.

use std::collections::BTreeSet;
use std::path::PathBuf;

use homeward_common::access::{rules_for, AccessSettings};
use homeward_common::check::{finite, non_negative, positive, require};
use homeward_common::ids::{FleetId, RobotId, StationId};
use homeward_common::occupancy::OccupancyConfig;
use homeward_common::peers::PeerTableConfig;
use homeward_common::site::{check_charging_time, COVERAGE_DELTA_T, TABLE_5_1_T_CH};
use homeward_common::wire::{Discharge, ModelKind, Validate as _};
use homeward_transport::config::Validate;
use homeward_transport::logging::LogSettings;
use homeward_transport::{ClockSettings, ConfigError, ZenohSettings};
use serde::{Deserialize, Serialize};

use super::core::CoreConfig;
use crate::dashboard::DashboardSettings;

/// Estimates a robot's `seq` may jump at once, and per fleet second after that: far above any
/// gossip rate (the station does not know the agents'), far below a forged `seq` near 2⁶⁴.
const SEQ_SLACK: u64 = 1024;
const MAX_SEQ_RATE: f64 = 1000.0;

/// The environment prefix of the station's variables.
pub const ENV_PREFIX: &str = "HOMEWARD_";

/// Everything `homeward-station run` needs. Times are fleet-clock seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationConfig {
    /// Fleet id (one key chunk). Default `"default"` (the agent's default). Flag `--fleet`.
    pub fleet: String,
    /// Station id (one key chunk). Default `"station"`. Flag `--station`.
    pub station: String,
    /// m, station centre `x_c` as `[x, y]`. Default `[0.0, 0.0]`. Flags `--x`, `--y`.
    pub position: [f64; 2],
    /// m, charging radius `δ`: inside when `D ≤ radius`; > 0. Default 0.3 (the agent's). Flag `--radius`.
    pub radius: f64,
    /// s, charging time `T_ch`; ≥ 0. Default 25 (Table 5.1). Flag `--t-ch`.
    pub t_ch: f64,
    /// s, the fleet's desired separation of arrivals `δ_t`; > 0. Default 165 (§5.7 coverage).
    /// Flag `--delta-t`.
    pub delta_t: f64,
    /// m, width of the ring around the region where a robot counts as waiting; ≥ 0.
    /// Default 0.3. Flag `--queue-ring`.
    pub queue_ring: f64,
    /// s, time in the ring while another robot is inside that counts as queueing; ≥ 0.
    /// Default 5.
    pub queue_dwell: f64,
    /// s, a robot silent this long is no longer counted for capacity and, if inside, departs
    /// as lost; > 0. Default 10. Flag `--stale-after`.
    pub stale_after: f64,
    /// Robot ids of the fleet: estimates of any other id are refused (`unknown_robot`). Empty
    /// (default): the `[access]` robots if `[access]` is set, else any valid id (a warning at
    /// start-up). Flag `--member` (repeatable).
    pub members: Vec<String>,
    /// The most robots the station follows at once (a flood of invented ids stops there,
    /// `table_full`); ≥ 1. Default 256.
    pub max_robots: usize,
    /// s (fleet clock), how far ahead of the station's clock an estimate may be stamped; ≥ 0.
    /// Unset (default): one wall second, `clock.speedup`. Flag `--max-future`.
    pub max_future_s: Option<f64>,
    /// Hz (wall clock), the agents' gossip rate (`gossip.rate_hz` of their config); > 0.
    /// Default 5 (the agents' default). Sets the reconnect window.
    pub gossip_rate_hz: f64,
    /// s (fleet clock): after the station starts, no robot departs as lost for silence before
    /// this long has passed (robots need the Zenoh lease and a gossip period or two to be
    /// heard again); ≥ 0. Unset (default): `clock.speedup × (lease + 2 / gossip_rate_hz)`
    /// with the lease of `zenoh.lease_ms` (Zenoh's 10 s when unset).
    pub reconnect_window_s: Option<f64>,
    /// Hz (wall clock), status publication rate; in (0, 100]. Default 1. Flag `--status-rate`.
    pub status_rate_hz: f64,
    /// How many recent steady separation errors the status's `errors.live` covers; ≥ 1.
    /// Default 20.
    pub stats_window: usize,
    /// How many recent separations the status lists (`last_separations`). Default 10.
    pub status_separations: usize,
    /// The durable event log. Default `<state_dir>/homeward-station-<station>.log`.
    /// Flag `--log-path`.
    pub log_path: Option<PathBuf>,
    /// Directory of the default log file. Default the working directory. Flag `--state-dir`.
    pub state_dir: Option<PathBuf>,
    /// The battery model the fleet runs: `"exponential"` (default, FW1 agents) or `"linear"`
    /// (chapter-4 agents, `mode = "linear"`). Estimates of the other model are refused
    /// (`other_model`); a linear fleet's capacity is chapter 4's (4.32)–(4.39).
    pub model: ModelKind,
    /// Battery used for capacity answers while no robot is seen (table `[capacity_discharge]`
    /// with `v0`, `k_b`, `k_e`, `v_lb`). Default none: such queries must give the battery.
    pub capacity_discharge: Option<Discharge>,
    /// Zenoh session (`[zenoh]`).
    pub zenoh: ZenohSettings,
    /// The fleet's members by role (`[access]`: `robots`, `stations`, `dashboards`,
    /// `routers`): with it, only their certificates may speak, each for itself (needs
    /// `[zenoh.tls]`). Default none.
    pub access: Option<AccessSettings>,
    /// Fleet clock (`[clock]`): `--speedup`, `--epoch`.
    pub clock: ClockSettings,
    /// Logging (`[log]`).
    pub log: LogSettings,
    /// The operators' dashboard and the run recorder (`[dashboard]`). Default off.
    pub dashboard: DashboardSettings,
}

impl Default for StationConfig {
    fn default() -> Self {
        Self {
            fleet: "default".into(),
            station: "station".into(),
            position: [0.0, 0.0],
            radius: 0.3,
            t_ch: TABLE_5_1_T_CH,
            delta_t: COVERAGE_DELTA_T,
            queue_ring: 0.3,
            queue_dwell: 5.0,
            stale_after: 10.0,
            members: Vec::new(),
            max_robots: homeward_common::peers::DEFAULT_MAX_ROBOTS,
            max_future_s: None,
            gossip_rate_hz: 5.0,
            reconnect_window_s: None,
            status_rate_hz: 1.0,
            stats_window: 20,
            status_separations: 10,
            log_path: None,
            state_dir: None,
            model: ModelKind::Exponential,
            capacity_discharge: None,
            zenoh: ZenohSettings::default(),
            access: None,
            clock: ClockSettings::default(),
            log: LogSettings::default(),
            dashboard: DashboardSettings::default(),
        }
    }
}

impl Validate for StationConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        FleetId::new(self.fleet.as_str())
            .map_err(|e| ConfigError::invalid("fleet", e.to_string()))?;
        StationId::new(self.station.as_str())
            .map_err(|e| ConfigError::invalid("station", e.to_string()))?;
        finite("position", self.position[0])?;
        finite("position", self.position[1])?;
        positive("radius", self.radius)?;
        check_charging_time("t_ch", self.t_ch)?;
        positive("delta_t", self.delta_t)?;
        non_negative("queue_ring", self.queue_ring)?;
        non_negative("queue_dwell", self.queue_dwell)?;
        positive("stale_after", self.stale_after)?;
        for (i, m) in self.members.iter().enumerate() {
            RobotId::new(m.as_str())
                .map_err(|e| ConfigError::invalid(format!("members[{i}]"), e.to_string()))?;
        }
        if self.max_robots == 0 {
            return Err(ConfigError::invalid("max_robots", "must be at least 1"));
        }
        if let Some(f) = self.max_future_s {
            non_negative("max_future_s", f)?;
        }
        positive("gossip_rate_hz", self.gossip_rate_hz)?;
        if let Some(w) = self.reconnect_window_s {
            non_negative("reconnect_window_s", w)?;
        }
        let rate = self.status_rate_hz;
        require(
            "status_rate_hz",
            rate,
            rate > 0.0 && rate <= 100.0,
            "must be in (0, 100] Hz",
        )?;
        if self.stats_window == 0 {
            return Err(ConfigError::invalid("stats_window", "must be at least 1"));
        }
        if self.model == ModelKind::Linear && self.capacity_discharge.is_some() {
            return Err(ConfigError::invalid(
                "capacity_discharge",
                "is the exponential model's; with model = \"linear\" the capacity uses the \
                 robots' advertised batteries: remove it",
            ));
        }
        if let Some(d) = &self.capacity_discharge {
            d.validate()
                .map_err(|e| ConfigError::invalid("capacity_discharge", e.to_string()))?;
        }
        self.clock.validate("clock")?;
        self.session_settings()?.validate("zenoh")?;
        self.dashboard.validate()?;
        Ok(())
    }
}

impl StationConfig {
    /// The log file: `log_path`, else `<state_dir or .>/homeward-station-<station>.log`.
    pub fn log_file(&self) -> PathBuf {
        self.log_path.clone().unwrap_or_else(|| {
            self.state_dir
                .clone()
                .unwrap_or_else(|| PathBuf::from("."))
                .join(default_log_name(&self.station))
        })
    }

    /// The state machine's parameters (the config must be validated).
    pub fn core(&self) -> Result<CoreConfig, ConfigError> {
        Ok(CoreConfig {
            fleet: FleetId::new(self.fleet.as_str())
                .map_err(|e| ConfigError::invalid("fleet", e.to_string()))?,
            station: StationId::new(self.station.as_str())
                .map_err(|e| ConfigError::invalid("station", e.to_string()))?,
            position: self.position,
            occupancy: OccupancyConfig {
                radius: self.radius,
                delta_t: self.delta_t,
                queue_ring: self.queue_ring,
                queue_dwell: self.queue_dwell,
            },
            t_ch: self.t_ch,
            stale_after: self.stale_after,
            stats_window: self.stats_window,
            status_separations: self.status_separations,
            fallback_discharge: self.capacity_discharge,
            peers: self.peer_rules(),
        })
    }

    /// The Zenoh settings the session opens with: `[zenoh]` with the `[access]` rules.
    pub fn session_settings(&self) -> Result<ZenohSettings, ConfigError> {
        self.zenoh
            .with_access_control(rules_for(self.access.as_ref(), &self.fleet))
    }

    /// The fleet's members: `members`, else the `[access]` robots, else none (any robot).
    pub fn member_set(&self) -> Option<BTreeSet<RobotId>> {
        let list = if self.members.is_empty() {
            &self.access.as_ref()?.robots
        } else {
            &self.members
        };
        Some(
            list.iter()
                .filter_map(|m| RobotId::new(m.as_str()).ok())
                .collect(),
        )
    }

    /// The admission rules for estimates: the agents' peer-table rules, with the station's
    /// staleness and members, and sequence bounds for any gossip rate.
    pub fn peer_rules(&self) -> PeerTableConfig {
        PeerTableConfig {
            max_age: self.stale_after,
            max_future: self.max_future_s.unwrap_or(self.clock.speedup),
            // Liveliness only removes (a robot without a token is still heard).
            require_liveliness: false,
            members: self.member_set(),
            max_robots: self.max_robots,
            seq_slack: SEQ_SLACK,
            max_seq_rate: MAX_SEQ_RATE,
            model: self.model,
            ..PeerTableConfig::default()
        }
    }

    /// s (fleet clock), the reconnect window after a start.
    pub fn reconnect_window(&self) -> f64 {
        self.reconnect_window_s.unwrap_or_else(|| {
            let lease = self.zenoh.lease_ms.map_or(10.0, |ms| ms as f64 / 1000.0);
            self.clock.speedup * (lease + 2.0 / self.gossip_rate_hz)
        })
    }
}

/// `homeward-station-<station>.log`.
pub fn default_log_name(station: &str) -> String {
    format!("homeward-station-{station}.log")
}

#[cfg(test)]
mod tests {
    use super::*;
    use homeward_transport::{Loader, Override};

    #[test]
    fn config_defaults_validate_and_layers_apply() {
        let c: StationConfig = Loader::new(ENV_PREFIX).load().expect("defaults");
        assert_eq!(
            c.log_file(),
            PathBuf::from("./homeward-station-station.log")
        );
        let c: StationConfig = Loader::new(ENV_PREFIX)
            .env([("HOMEWARD_DELTA_T".to_owned(), "120".to_owned())])
            .overrides([
                Override::flag("--station", "station", "dock-1"),
                Override::flag("--state-dir", "state_dir", "/var/lib/hw"),
            ])
            .load()
            .expect("layers");
        assert_eq!(c.delta_t, 120.0);
        assert_eq!(
            c.log_file(),
            PathBuf::from("/var/lib/hw/homeward-station-dock-1.log")
        );
    }

    #[test]
    fn config_bad_values_name_the_field() {
        let e = Loader::new(ENV_PREFIX)
            .overrides([Override::flag("--radius", "radius", -1.0)])
            .load::<StationConfig>()
            .expect_err("radius");
        assert!(e.to_string().contains("radius"), "{e}");
        let e = Loader::new(ENV_PREFIX)
            .overrides([Override::flag("--station", "station", "a/b")])
            .load::<StationConfig>()
            .expect_err("id");
        assert!(e.to_string().contains("station"), "{e}");
        let e = Loader::new(ENV_PREFIX)
            .env([("HOMEWARD_NOPE".to_owned(), "1".to_owned())])
            .load::<StationConfig>()
            .expect_err("unknown");
        assert!(e.to_string().contains("HOMEWARD_NOPE"), "{e}");
    }

    #[test]
    fn a_linear_station_follows_the_linear_model_and_refuses_an_exponential_fallback() {
        let sets = |list: &[&str]| {
            Loader::new(ENV_PREFIX)
                .overrides(
                    list.iter()
                        .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
                )
                .load::<StationConfig>()
        };
        let c = sets(&["model=\"linear\""]).expect("valid");
        assert_eq!(c.peer_rules().model, ModelKind::Linear);
        let e = sets(&[
            "model=\"linear\"",
            "capacity_discharge={ v0 = 8.1, k_b = 1.1911, k_e = 0.0012, v_lb = 7.2 }",
        ])
        .expect_err("an exponential fallback for a linear fleet");
        assert!(e.to_string().contains("capacity_discharge"), "{e}");
        let e = sets(&["model=\"quadratic\""]).expect_err("no such model");
        assert!(e.to_string().contains("model"), "{e}");
    }
}
