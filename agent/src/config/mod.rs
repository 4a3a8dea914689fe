//! The agent's configuration: one strict `serde` tree, merged by
//! [`homeward_transport::config::Loader`] from defaults → TOML file (`--config`) → environment
//! (`HOMEWARD_<SECTION>__<FIELD>`) → flags. Every field documents its unit and default; the
//! defaults run (`homeward-agent` alone starts and waits for its robot's telemetry).

use std::collections::BTreeSet;

use homeward_common::access::{rules_for, AccessSettings};
use homeward_common::agent::{AgentParams, Gains};
pub use homeward_common::battery::BatterySettings;
use homeward_common::battery::{ExponentialBattery, TABLE_5_1};
use homeward_common::cbf::DrainBound;
use homeward_common::check::{loop_rate, non_negative, positive, ValueError};
use homeward_common::estimator::power::PowerFitSettings;
use homeward_common::estimator::EstimatorSettings;
use homeward_common::homing::{HomingError, HomingParams, HomingSettings};
use homeward_common::ids::{FleetId, RobotId};
use homeward_common::path::PathError;
use homeward_common::peers::{PeerSite, PeerTableConfig};
use homeward_common::power::{PowerError, ReturnStability};
use homeward_common::site::StationSite;
use homeward_common::wire::ModelKind;
use homeward_transport::clock::ClockSettings;
use homeward_transport::config::{ConfigError, Validate};
use homeward_transport::flags::DaemonConfig;
use homeward_transport::logging::LogSettings;
use homeward_transport::session::ZenohSettings;
use serde::{Deserialize, Serialize};

mod linear;
pub use linear::{LinearBatterySettings, LinearSettings};

/// Prefix of the agent's environment variables.
pub const ENV_PREFIX: &str = "HOMEWARD_";

/// The whole agent configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// Fleet id, one key chunk (`[A-Za-z0-9._-]`, ≤ 64 bytes). Default `"default"`.
    /// Flag `--fleet`, env `HOMEWARD_FLEET`.
    pub fleet: FleetId,
    /// Robot id, one key chunk, unique in the fleet. Default `"r1"`. Flag `--robot`,
    /// env `HOMEWARD_ROBOT`.
    pub robot: RobotId,
    /// `"voltage"` (FW1, default: the battery-voltage filter and the arrival gossip),
    /// `"path"` (FW2: energy sufficiency along a planner's path, `[path]`) or `"linear"`
    /// (chapter 4: a linear battery that charges in place, `[linear]`, with the gossip).
    pub mode: Mode,
    /// The shared fleet clock.
    pub clock: ClockSettings,
    /// The control loop.
    pub control: ControlSettings,
    /// Gossip of the arrival estimate.
    pub gossip: GossipSettings,
    /// The peer table.
    pub peers: PeerSettings,
    /// The status feed.
    pub status: StatusSettings,
    /// The robot's energy model and the coordination parameters.
    pub model: ModelSettings,
    /// The online battery estimator (FW1): fit `model.battery` from the robot's own voltage
    /// trace and step with the fit (docs/estimator.md). Default off.
    pub estimator: EstimatorSettings,
    /// Where the estimator's fit is kept across restarts (`estimator-<robot>.json`; the
    /// systemd unit's `StateDirectory`). Default none: the fit starts over at each start.
    pub state_dir: Option<std::path::PathBuf>,
    /// The online fit of the power model (6.5) from the telemetry's `power` (FW2), and
    /// Lemma 12 re-checked with it (docs/estimator.md). Default off.
    pub power_fit: PowerFitSettings,
    /// The charging station.
    pub station: StationSettings,
    /// FW2 (`mode = "path"`).
    pub path: HomingSettings,
    /// Chapter 4 (`mode = "linear"`).
    pub linear: LinearSettings,
    /// Zenoh.
    pub zenoh: ZenohSettings,
    /// The fleet's members by role (`[access]`: `robots`, `stations`, `dashboards`,
    /// `routers`): with it, only their certificates may speak, each for itself (needs
    /// `[zenoh.tls]`). Default none.
    pub access: Option<AccessSettings>,
    /// Logging.
    pub log: LogSettings,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            fleet: FleetId::new("default").unwrap_or_else(|_| unreachable!("valid literal")),
            robot: RobotId::new("r1").unwrap_or_else(|_| unreachable!("valid literal")),
            mode: Mode::Voltage,
            clock: ClockSettings::default(),
            control: ControlSettings::default(),
            gossip: GossipSettings::default(),
            peers: PeerSettings::default(),
            status: StatusSettings::default(),
            model: ModelSettings::default(),
            estimator: EstimatorSettings::default(),
            state_dir: None,
            power_fit: PowerFitSettings::default(),
            station: StationSettings::default(),
            path: HomingSettings::default(),
            linear: LinearSettings::default(),
            zenoh: ZenohSettings::default(),
            access: None,
            log: LogSettings::default(),
        }
    }
}

/// Which framework the agent runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// FW1 (chapter 5): voltage barrier, coordination of arrivals by gossip.
    Voltage,
    /// FW2 (chapter 6): energy barrier along `robot/<robot>/path`; single robot, no gossip.
    Path,
    /// Chapter 4: linear battery charging in place (`h_s`, `h_ov`, Algorithm 1), gossip of
    /// `T_L` (4.12); telemetry `voltage` is the charge `E`.
    Linear,
}

/// The configuration field a core FW2 error is about.
fn homing_field(e: &HomingError) -> String {
    match e {
        HomingError::Value(ValueError { name: field, .. }) => match *field {
            "station.radius" => "station.radius".to_owned(),
            f if f.starts_with("station.center") => "station.center".to_owned(),
            "tau" => "path.policy.tau".to_owned(),
            f => format!("path.{f}"),
        },
        HomingError::Power(p) => match p {
            PowerError::ReturnSpeedUnstable { .. } => "path.v_r".to_owned(),
            PowerError::SpeedLimitTooLow { .. } => "model.u_max".to_owned(),
            PowerError::Value(ValueError { name, .. }) => match *name {
                "v_r" => "path.v_r".to_owned(),
                "u_max" => "model.u_max".to_owned(),
                n => format!("path.robot.{n}"),
            },
            PowerError::TurningPowerDecreasing { .. } => "path.robot.power.omega_max".to_owned(),
        },
        HomingError::Path(PathError::Value(ValueError { name, .. })) => {
            match name.strip_prefix("turning.") {
                Some(rest) => format!("path.robot.reserve.{rest}"),
                None => format!("path.{name}"),
            }
        }
        HomingError::Path(_) => "path".to_owned(),
    }
}

/// What to command when the robot's telemetry stops arriving.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TelemetryLossPolicy {
    /// Command zero velocity.
    Stop,
    /// Command the straight return to the station at `v_r` from the last known position.
    StraightReturn,
}

/// `[control]`: the control loop and the robot I/O rules. Wall-clock durations are converted
/// to the fleet clock with `clock.speedup` (the stamps of telemetry, nominal and commands are
/// fleet time).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSettings {
    /// Hz (wall clock), rate of the watchdog: the step runs on each accepted telemetry sample;
    /// at this rate the agent checks that its input is still fresh and otherwise applies
    /// `on_telemetry_loss`. Default 10.
    pub rate_hz: f64,
    /// s (wall clock), telemetry whose stamp is older than this is stale: it is refused on
    /// arrival (`too_old`), and once the latest sample is this old `on_telemetry_loss`
    /// applies. Default 1.
    pub telemetry_timeout_s: f64,
    /// `"stop"` or `"straight_return"`. Default `"stop"`.
    pub on_telemetry_loss: TelemetryLossPolicy,
    /// s (wall clock), a nominal command whose stamp is older than this is replaced by zero.
    /// Default 1.
    pub nominal_timeout_s: f64,
    /// s (wall clock), telemetry and nominals stamped further ahead of the fleet clock are
    /// refused (`from_future`). Default 0.25.
    pub max_input_future_s: f64,
    /// s (wall clock), telemetry repeating the same position and voltage (bit for bit) while
    /// the robot is told to move is a frozen pipeline after this long (`frozen`). Default 1.
    pub frozen_after_s: f64,
    /// V, the highest plausible voltage reading; readings at or below `V0 − k_b` (the model's
    /// asymptote) or above this are refused (`implausible_voltage`). Unset (default):
    /// `V0 + 0.5`.
    pub voltage_max: Option<f64>,
    /// s (wall clock), each command's `valid_until` is its stamp plus this: the robot stack
    /// must stop when it passes without a newer command. Default 0.5.
    pub command_ttl_s: f64,
}

impl Default for ControlSettings {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            telemetry_timeout_s: 1.0,
            on_telemetry_loss: TelemetryLossPolicy::Stop,
            nominal_timeout_s: 1.0,
            max_input_future_s: 0.25,
            frozen_after_s: 1.0,
            voltage_max: None,
            command_ttl_s: 0.5,
        }
    }
}

/// `[gossip]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GossipSettings {
    /// Hz (wall clock), rate at which the estimate is published. Default 5.
    pub rate_hz: f64,
}

impl Default for GossipSettings {
    fn default() -> Self {
        Self { rate_hz: 5.0 }
    }
}

/// `[peers]`: what peers may say (see `homeward_common::peers`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PeerSettings {
    /// s (fleet clock), an estimate older than this leaves `N'` and allows a restart of its
    /// robot. Unset (default): 5 gossip periods, `5 × clock.speedup / gossip.rate_hz`.
    pub max_age_s: Option<f64>,
    /// s (fleet clock), estimates stamped further ahead than this are refused. Unset
    /// (default): `clock.speedup` (one wall second of skew).
    pub max_future_s: Option<f64>,
    /// Peers count only while their liveliness token `alive/agent/<robot>` is up. Default true.
    pub require_liveliness: bool,
    /// The fleet's robots; estimates of others are refused (`unknown_robot`) and their
    /// liveliness tokens ignored. Empty (default): the `[access]` robots if `[access]` is set,
    /// else any robot (a warning at start-up).
    pub members: Vec<RobotId>,
    /// The most robots the peer table holds (a flood of invented ids stops there, see
    /// `table_full`). ≥ 1. Default 256.
    pub max_robots: usize,
    /// s (fleet clock), how far a peer's `t_a` may be from the arrival time (5.20) of its own
    /// voltage, `V_m` and model. Default 0.5.
    pub t_a_tolerance_s: f64,
    /// s (fleet clock), the window over which a peer's voltage must run down. Default 60.
    pub check_window_s: f64,
    /// The least share of a window its voltage drop must be worth in model time. Default 0.25.
    pub min_discharge_ratio: f64,
    /// s (fleet clock), how much longer than its `T_a,full` a peer may stay returning.
    /// Default 60.
    pub overdue_slack_s: f64,
    /// s (fleet clock), the first quarantine of an implausible peer (doubling per offence, up
    /// to 16×). Default 60.
    pub quarantine_s: f64,
    /// Estimates a peer's `seq` may jump at once beyond what the gossip rate allows. Default 64.
    pub seq_slack: u64,
}

impl Default for PeerSettings {
    fn default() -> Self {
        Self {
            max_age_s: None,
            max_future_s: None,
            require_liveliness: true,
            members: Vec::new(),
            max_robots: homeward_common::peers::DEFAULT_MAX_ROBOTS,
            t_a_tolerance_s: 0.5,
            check_window_s: 60.0,
            min_discharge_ratio: 0.25,
            overdue_slack_s: 60.0,
            quarantine_s: 60.0,
            seq_slack: 64,
        }
    }
}

/// `[status]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatusSettings {
    /// Hz (wall clock), rate of the JSON status on `agent/<robot>/status`. Default 1.
    pub rate_hz: f64,
}

impl Default for StatusSettings {
    fn default() -> Self {
        Self { rate_hz: 1.0 }
    }
}

/// `[model]`: the robot's conservative battery model and the coordination parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSettings {
    /// The discharge model the filter uses (fit from below).
    pub battery: BatterySettings,
    /// V, lowest admissible arrival voltage `V_lb`; `V0 − k_b < V_lb < V0`. Default 7.2.
    pub v_lb: f64,
    /// V, margin kept above `V_lb` for `h_L` and the jump on entry. Default 0.001.
    pub v_lb_margin: f64,
    /// V, upper guard on `V_m` (`h_U`), in `(V_lb + margin, V0)`. Default 7.95.
    pub v_m_max: f64,
    /// s, desired separation of consecutive arrivals `δ_t`. Default 60.
    pub delta_t: f64,
    /// m/s, return speed `v_r` of `Γ`; ≤ `u_max`. Default 0.1.
    pub v_r: f64,
    /// m/s, the robot's speed limit; unset: unconstrained. Default 0.3.
    pub u_max: Option<f64>,
    /// Barrier and QP gains (`beta_s` 0.5, `beta_c` 0.05, `beta_l` 0.05, `k_p` 1, `epsilon`
    /// 0.05, `w_eta` 1 — see `homeward_common::agent::Gains`).
    pub gains: Gains,
    /// s, arrival-time differences below this are ties broken by robot id. Default 0.001.
    pub tie_floor: f64,
    /// V, charged once `V ≥ V0 − charged_tolerance`. Default 0.001.
    pub charged_tolerance: f64,
    /// `{ rate = V/s, sag = V }`: a second energy row for a pack that drains with its motor
    /// current (Appendix A's (A.18)), from the current limit of the motor drivers. Unset
    /// (default): the model's row alone.
    pub drain_bound: Option<DrainBound>,
    /// V, initial `V_m`. Unset (default): scheduled by `fleet_index` of `fleet_size` so that
    /// first arrivals from a full battery are `δ_t,cr` apart (Remark 4, Proposition 1; see
    /// `AgentParams::initial_v_m`).
    pub initial_v_m: Option<f64>,
    /// This robot's index in the fleet, 0-based, `< fleet_size`. Default 0.
    pub fleet_index: usize,
    /// Number of robots in the fleet, ≥ 1. Default 1.
    pub fleet_size: usize,
}

impl Default for ModelSettings {
    fn default() -> Self {
        Self {
            battery: BatterySettings::default(),
            v_lb: TABLE_5_1.v_lb,
            v_lb_margin: 1e-3,
            v_m_max: 7.95,
            delta_t: 60.0,
            v_r: 0.1,
            u_max: Some(0.3),
            gains: Gains::default(),
            tie_floor: 1e-3,
            charged_tolerance: 1e-3,
            drain_bound: None,
            initial_v_m: None,
            fleet_index: 0,
            fleet_size: 1,
        }
    }
}

/// `[station]`: the charging station: `center` (m, default `[0, 0]`), `radius` (m, charging
/// radius `δ`, > 0, default 0.3), `t_ch` (s fleet, charging time `T_ch`, > 0, default 25; it
/// schedules the initial `V_m` and the capacity limit `δ_t,cr` of the robots in view).
pub type StationSettings = StationSite;

fn battery(b: &BatterySettings, field: &str) -> Result<ExponentialBattery, ConfigError> {
    b.build()
        .map_err(|e| ConfigError::invalid(field, e.to_string()))
}

impl AgentConfig {
    /// The step's parameters (validated).
    pub fn agent_params(&self) -> Result<AgentParams, ConfigError> {
        let m = &self.model;
        let p = AgentParams {
            battery: battery(&m.battery, "model.battery")?,
            v_lb: m.v_lb,
            v_lb_margin: m.v_lb_margin,
            v_m_max: m.v_m_max,
            delta_t: m.delta_t,
            station: self.station.charging_station(),
            v_r: m.v_r,
            u_max: m.u_max,
            gains: m.gains,
            tie_floor: m.tie_floor,
            charged_tolerance: m.charged_tolerance,
            drain_bound: m.drain_bound,
        };
        p.validate().map_err(|e| {
            // The core names its parameters without the section; add it.
            ConfigError::invalid("model (or station)", e.to_string())
        })?;
        Ok(p)
    }

    /// FW2's parameters (validated, Lemma 12 included) and Lemma 12's figures.
    pub fn homing_params(&self) -> Result<(HomingParams, ReturnStability), ConfigError> {
        let Some(u_max) = self.model.u_max else {
            return Err(ConfigError::invalid(
                "model.u_max",
                "path mode needs a speed limit: Lemma 12 checks v_r <= sqrt(m0/m2) <= u_max",
            ));
        };
        let h = HomingParams {
            settings: self.path,
            u_max,
            station: self.station.charging_station(),
        };
        let stability = h
            .validate()
            .map_err(|e| ConfigError::invalid(homing_field(&e), e.to_string()))?;
        Ok((h, stability))
    }

    /// s (fleet clock), the effective staleness age of estimates.
    pub fn max_age(&self) -> f64 {
        self.peers
            .max_age_s
            .unwrap_or(5.0 * self.clock.speedup / self.gossip.rate_hz)
    }

    /// s (fleet clock), how far ahead an estimate may be stamped.
    pub fn max_future(&self) -> f64 {
        self.peers.max_future_s.unwrap_or(self.clock.speedup)
    }

    /// Fleet seconds per wall second `s`.
    pub fn fleet_s(&self, wall_s: f64) -> f64 {
        wall_s * self.clock.speedup
    }

    /// V, the highest plausible voltage reading (with the linear model, of `E`).
    pub fn voltage_max(&self) -> f64 {
        let full = match self.mode {
            Mode::Linear => self.linear.battery.e_max,
            Mode::Voltage | Mode::Path => self.model.battery.v0,
        };
        self.control.voltage_max.unwrap_or(full + 0.5)
    }

    /// The peer table's settings.
    /// The fleet's members: `peers.members`, else the `[access]` robots, else none (any).
    pub fn members(&self) -> Option<BTreeSet<RobotId>> {
        if !self.peers.members.is_empty() {
            return Some(self.peers.members.iter().cloned().collect());
        }
        let robots = &self.access.as_ref()?.robots;
        Some(
            robots
                .iter()
                .filter_map(|r| RobotId::new(r.as_str()).ok())
                .collect(),
        )
    }

    pub fn peer_table(&self) -> PeerTableConfig {
        let p = &self.peers;
        PeerTableConfig {
            max_age: self.max_age(),
            max_future: self.max_future(),
            require_liveliness: p.require_liveliness,
            members: self.members(),
            max_robots: p.max_robots,
            seq_slack: p.seq_slack,
            // A peer on the same settings sends gossip.rate_hz per wall second; allow four times.
            max_seq_rate: 4.0 * self.gossip.rate_hz / self.clock.speedup,
            t_a_tolerance: p.t_a_tolerance_s,
            check_window: p.check_window_s,
            min_discharge_ratio: p.min_discharge_ratio,
            overdue_slack: p.overdue_slack_s,
            quarantine: p.quarantine_s,
            // The fleet shares its station and its speed limit: no peer returns faster.
            station: self.model.u_max.map(|max_speed| PeerSite {
                center: self.station.center,
                radius: self.station.radius,
                max_speed,
            }),
            model: match self.mode {
                Mode::Linear => ModelKind::Linear,
                Mode::Voltage | Mode::Path => ModelKind::Exponential,
            },
            // Chapter 4's stays are shorter than δ_t: keep a departed arrival for δ_t.
            keep_arrival: (self.mode == Mode::Linear).then_some(self.linear.delta_t),
        }
    }

    /// V, the initial `V_m`.
    pub fn initial_v_m(&self, params: &AgentParams) -> f64 {
        self.model.initial_v_m.unwrap_or_else(|| {
            params.initial_v_m(
                self.model.fleet_index,
                self.model.fleet_size,
                self.station.t_ch,
            )
        })
    }

    /// The configuration with every computed default filled in (what `--print-config` shows
    /// and what the agent runs with).
    pub fn resolved(&self) -> Result<AgentConfig, ConfigError> {
        let mut c = self.clone();
        let params = self.agent_params()?;
        c.model.initial_v_m = Some(self.initial_v_m(&params));
        c.peers.max_age_s = Some(self.max_age());
        c.peers.max_future_s = Some(self.max_future());
        c.control.voltage_max = Some(self.voltage_max());
        if self.mode == Mode::Path {
            let (h, _) = self.homing_params()?;
            c.path.delta_m = Some(h.delta_m());
        }
        if self.mode == Mode::Linear {
            let p = self.linear_params()?;
            c.linear.initial_e_min = Some(self.initial_e_min(&p));
        }
        Ok(c)
    }
}

impl DaemonConfig for AgentConfig {
    fn zenoh(&self) -> &ZenohSettings {
        &self.zenoh
    }
    fn session_settings(&self) -> Result<ZenohSettings, ConfigError> {
        self.zenoh
            .with_access_control(rules_for(self.access.as_ref(), self.fleet.as_str()))
    }
    fn log(&self) -> &LogSettings {
        &self.log
    }
    fn printable(&self) -> Result<String, ConfigError> {
        toml::to_string_pretty(&self.resolved()?).map_err(|e| ConfigError::Merged(e.to_string()))
    }
}

impl Validate for AgentConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        self.clock.validate("clock")?;
        self.estimator.validate()?;
        self.power_fit.validate()?;
        if self.power_fit.enabled && self.mode != Mode::Path {
            return Err(ConfigError::invalid(
                "power_fit.enabled",
                "the power fit is FW2's: it needs mode = \"path\"".to_owned(),
            ));
        }
        if self.mode == Mode::Linear {
            self.validate_linear()?;
        }
        if self.estimator.enabled && self.mode != Mode::Voltage {
            return Err(ConfigError::invalid(
                "estimator.enabled",
                "the estimator fits FW1's voltage model: it needs mode = \"voltage\"".to_owned(),
            ));
        }
        if self.model.drain_bound.is_some() && self.mode != Mode::Voltage {
            return Err(ConfigError::invalid(
                "model.drain_bound",
                "the drain bound is a row of FW1's filter: it needs mode = \"voltage\"".to_owned(),
            ));
        }
        let c = &self.control;
        loop_rate("control.rate_hz", c.rate_hz)?;
        positive("control.telemetry_timeout_s", c.telemetry_timeout_s)?;
        positive("control.nominal_timeout_s", c.nominal_timeout_s)?;
        non_negative("control.max_input_future_s", c.max_input_future_s)?;
        positive("control.frozen_after_s", c.frozen_after_s)?;
        positive("control.command_ttl_s", c.command_ttl_s)?;
        loop_rate("gossip.rate_hz", self.gossip.rate_hz)?;
        loop_rate("status.rate_hz", self.status.rate_hz)?;
        self.validate_peers()?;
        self.station.validate()?;
        if self.model.fleet_size == 0 {
            return Err(ConfigError::invalid("model.fleet_size", "must be >= 1"));
        }
        if self.model.fleet_index >= self.model.fleet_size {
            return Err(ConfigError::invalid(
                "model.fleet_index",
                format!(
                    "{} must be below model.fleet_size = {}",
                    self.model.fleet_index, self.model.fleet_size
                ),
            ));
        }
        let params = self.agent_params()?;
        if self.mode == Mode::Path {
            self.homing_params()?;
        }
        if let Some(v) = self.model.initial_v_m {
            if !(v.is_finite() && v > params.v_m_floor() && v < params.v_m_max) {
                return Err(ConfigError::invalid(
                    "model.initial_v_m",
                    format!(
                        "{v} V must lie in (V_lb + margin (+ drain_bound.sag), v_m_max) = ({}, {})",
                        params.v_m_floor(),
                        params.v_m_max
                    ),
                ));
            }
        }
        let v_max = self.voltage_max();
        if self.mode != Mode::Linear && !(v_max.is_finite() && v_max >= params.battery.v0()) {
            return Err(ConfigError::invalid(
                "control.voltage_max",
                format!(
                    "{v_max} V must be at least the full voltage v0 = {} V (a full battery must read as plausible)",
                    params.battery.v0()
                ),
            ));
        }
        self.session_settings()?.validate("zenoh")?;
        Ok(())
    }
}

impl AgentConfig {
    fn validate_peers(&self) -> Result<(), ConfigError> {
        let p = &self.peers;
        if let Some(a) = p.max_age_s {
            positive("peers.max_age_s", a)?;
            let period = self.clock.speedup / self.gossip.rate_hz;
            if a < 2.0 * period {
                return Err(ConfigError::invalid(
                    "peers.max_age_s",
                    format!(
                        "{a} s is less than two gossip periods on the fleet clock ({:.3} s = 2 × clock.speedup / gossip.rate_hz): every peer would flicker out of N'",
                        2.0 * period
                    ),
                ));
            }
        }
        if let Some(f) = p.max_future_s {
            non_negative("peers.max_future_s", f)?;
        }
        positive("peers.t_a_tolerance_s", p.t_a_tolerance_s)?;
        positive("peers.check_window_s", p.check_window_s)?;
        if !(p.min_discharge_ratio > 0.0 && p.min_discharge_ratio <= 1.0) {
            return Err(ConfigError::invalid(
                "peers.min_discharge_ratio",
                format!("must lie in (0, 1], got {}", p.min_discharge_ratio),
            ));
        }
        non_negative("peers.overdue_slack_s", p.overdue_slack_s)?;
        positive("peers.quarantine_s", p.quarantine_s)?;
        if p.max_robots == 0 {
            return Err(ConfigError::invalid(
                "peers.max_robots",
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
