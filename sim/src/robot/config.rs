//! The simulated robot's configuration (`homeward-sim robot`): one strict `serde` tree merged
//! by the transport's loader from defaults → TOML file (`--config`) → environment
//! (`HOMEWARD_SIM_<SECTION>__<FIELD>`) → flags, like the daemons'.

use homeward_common::access::{rules_for, AccessSettings};
use homeward_common::battery::{BatterySettings, LinearBattery, LinearDischarge, TABLE_4_1};
use homeward_common::check::{loop_rate, positive};
use homeward_common::homing::RobotModel;
use homeward_common::ids::{FleetId, RobotId};
use homeward_common::site::StationSite;
use homeward_common::Vec2;
use homeward_transport::clock::ClockSettings;
use homeward_transport::config::{ConfigError, Validate};
use homeward_transport::flags::DaemonConfig;
use homeward_transport::logging::LogSettings;
use homeward_transport::session::ZenohSettings;
use serde::{Deserialize, Serialize};

use crate::mission::{Arena, MissionConfig, MissionKind};
use crate::plant::Kinematics;

/// Prefix of the simulated robot's environment variables.
pub const ENV_PREFIX: &str = "HOMEWARD_SIM_";

/// What the robot's battery reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantKind {
    /// A battery voltage following (5.6) with the `[battery]` truth (for FW1 agents).
    Voltage,
    /// The energy consumed since the last charge, integrating the `[power]` model (6.4) (for
    /// FW2 agents), with the power drawn.
    Energy,
    /// Chapter 4's linear battery `[linear_battery]` (4.6), charging at `k_ch` inside the
    /// region and reported as `voltage` (for `mode = "linear"` agents); no dock.
    Linear,
}

/// `[linear_battery]`: the true linear battery of the `"linear"` plant. Defaults: Table 4.1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinearBatteryTruth {
    /// V/s, discharge rate `k_e` outside the region. Default 0.012.
    pub k_e: f64,
    /// V/s, charge rate `k_ch` inside it. Default 0.5.
    pub k_ch: f64,
    /// V, full charge `E_max` (the start, unless `initial_voltage`). Default 13.2.
    pub e_max: f64,
    /// V, lowest admissible charge `E_lb` (validation only). Default 10.
    pub e_lb: f64,
}

impl Default for LinearBatteryTruth {
    fn default() -> Self {
        let d = LinearDischarge::from(TABLE_4_1);
        Self {
            k_e: d.k_e,
            k_ch: d.k_ch,
            e_max: d.e_max,
            e_lb: d.e_lb,
        }
    }
}

impl LinearBatteryTruth {
    /// The validated battery; the error names `linear_battery`.
    pub fn build(&self) -> Result<LinearBattery, ConfigError> {
        LinearBattery::new(self.k_e, self.k_ch, self.e_max, self.e_lb)
            .map_err(|e| ConfigError::invalid("linear_battery", e.to_string()))
    }
}

/// The whole configuration of one simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Fleet id. Default `"default"`. Flag `--fleet`.
    pub fleet: FleetId,
    /// Robot id: it answers `robot/<robot>/command` and writes `robot/<robot>/{telemetry,nominal}`.
    /// Default `"r1"`. Flag `--robot`.
    pub robot: RobotId,
    /// `"voltage"` (default), `"energy"` or `"linear"`.
    pub plant: PlantKind,
    /// The shared fleet clock (the agents' and the station's).
    pub clock: ClockSettings,
    /// Hz (wall clock), how often the plant advances and telemetry and the nominal are sent.
    /// Default 10.
    pub rate_hz: f64,
    /// Hz (wall clock), rate of the JSON status on `sim/<robot>/status`. Default 1.
    pub status_rate_hz: f64,
    /// Seed of the start position, the mission and the noise. Unset: a hash of the robot id.
    pub seed: Option<u64>,
    /// m, start of the controlled point. Unset: random in the arena, clear of the station.
    pub start: Option<[f64; 2]>,
    /// The true battery (`"voltage"` plant). Default: Table 5.1.
    pub battery: BatterySettings,
    /// The true battery of the `"linear"` plant. Default: Table 4.1.
    pub linear_battery: LinearBatteryTruth,
    /// V, the true start voltage (the `"linear"` plant: the start `E`). Unset: full.
    pub initial_voltage: Option<f64>,
    /// V, standard deviation of the voltage measurement noise. Default 0.
    pub noise_std: f64,
    /// `{ type = "single_integrator" }` (default) or `{ type = "unicycle", handle = 0.05 }`: the
    /// base follows the command's `u` through its own handle-point map (5.44).
    pub kinematics: Kinematics,
    /// m/s, the base's speed limit. Default 0.3.
    pub u_max: f64,
    /// The arena. Default −3..3 × −3..3.
    pub arena: Arena,
    /// The mission that writes `robot/<robot>/nominal`. Default: waypoint navigation through
    /// random waypoints.
    pub mission: MissionConfig,
    /// The station: where the dock holds the robot for `t_ch` and swaps its battery.
    pub station: StationSite,
    /// The power model of the `"energy"` plant (default: the Scout Mini fit (6.75) + 20 W on a
    /// unicycle with a 0.3 m handle); its handle also places the controlled point.
    pub power: RobotModel,
    /// Zenoh.
    pub zenoh: ZenohSettings,
    /// The fleet's members by role (`[access]`: `robots`, `stations`, `dashboards`,
    /// `routers`): with it, only their certificates may speak, each for itself (needs
    /// `[zenoh.tls]`). Default none.
    pub access: Option<AccessSettings>,
    /// Logging.
    pub log: LogSettings,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            fleet: FleetId::new("default").unwrap_or_else(|_| unreachable!("valid literal")),
            robot: RobotId::new("r1").unwrap_or_else(|_| unreachable!("valid literal")),
            plant: PlantKind::Voltage,
            clock: ClockSettings::default(),
            rate_hz: 10.0,
            status_rate_hz: 1.0,
            seed: None,
            start: None,
            battery: BatterySettings::default(),
            linear_battery: LinearBatteryTruth::default(),
            initial_voltage: None,
            noise_std: 0.0,
            kinematics: Kinematics::SingleIntegrator,
            u_max: 0.3,
            arena: Arena::default(),
            mission: MissionConfig {
                kind: MissionKind::Waypoint {
                    gain: 0.5,
                    tolerance: 0.1,
                    waypoints: Vec::new(),
                },
                ..MissionConfig::default()
            },
            station: StationSite::default(),
            power: RobotModel::default(),
            zenoh: ZenohSettings::default(),
            access: None,
            log: LogSettings::default(),
        }
    }
}

impl RobotConfig {
    /// The seed: configured, or FNV-1a of the robot id (stable across runs and platforms).
    pub fn seed(&self) -> u64 {
        self.seed.unwrap_or_else(|| {
            self.robot
                .as_str()
                .bytes()
                .fold(0xcbf2_9ce4_8422_2325, |h, b| {
                    (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
                })
        })
    }

    /// The station centre.
    pub fn station_center(&self) -> Vec2 {
        self.station.charging_station().center
    }
}

impl Validate for RobotConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        self.clock.validate("clock")?;
        loop_rate("rate_hz", self.rate_hz)?;
        loop_rate("status_rate_hz", self.status_rate_hz)?;
        let battery = self
            .battery
            .build()
            .map_err(|e| ConfigError::invalid("battery", e.to_string()))?;
        if self.plant == PlantKind::Linear {
            self.validate_linear()?;
        } else if let Some(v) = self.initial_voltage {
            if !(v.is_finite() && v > battery.floor() && v <= battery.v0()) {
                return Err(ConfigError::invalid(
                    "initial_voltage",
                    format!(
                        "{v} V must lie in (v0 - k_b, v0] = ({}, {}]",
                        battery.floor(),
                        battery.v0()
                    ),
                ));
            }
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(ConfigError::invalid(
                "noise_std",
                format!("must be finite and >= 0, got {}", self.noise_std),
            ));
        }
        if let Some(handle) = self.kinematics.handle() {
            positive("kinematics.handle", handle)?;
            self.kinematics
                .validate_plant()
                .map_err(|e| ConfigError::invalid("kinematics.plant", e.to_string()))?;
        }
        positive("u_max", self.u_max)?;
        self.station.validate()?;
        let arena = &self.arena;
        if !(arena.min[0] < arena.max[0] && arena.min[1] < arena.max[1]) {
            return Err(ConfigError::invalid(
                "arena",
                "`min` must be below `max` on both axes",
            ));
        }
        if let Some(p) = self.start {
            if !arena.contains(Vec2::new(p[0], p[1]), 0.0) {
                return Err(ConfigError::invalid(
                    "start",
                    format!("({}, {}) lies outside the arena", p[0], p[1]),
                ));
            }
        }
        self.mission
            .validate(self.station.radius)
            .map_err(|e| ConfigError::invalid("mission", e.to_string()))?;
        if self.plant == PlantKind::Energy {
            let (power, reserve) = match &self.power {
                RobotModel::SingleIntegrator { power } => (power.validate(), Ok(())),
                RobotModel::Unicycle { power, reserve } => (power.validate(), reserve.validate()),
            };
            power.map_err(|e| ConfigError::invalid("power.power", e.to_string()))?;
            reserve.map_err(|e| ConfigError::invalid("power.reserve", e.to_string()))?;
        }
        self.session_settings()?.validate("zenoh")?;
        Ok(())
    }
}

impl RobotConfig {
    /// The `"linear"` plant's checks: its battery, a start `E` in `(0, E_max]`, and a body
    /// that needs no battery voltage (a differential drive's motors run on (A.7)).
    fn validate_linear(&self) -> Result<(), ConfigError> {
        let b = self.linear_battery.build()?;
        if let Some(e) = self.initial_voltage {
            if !(e.is_finite() && e > 0.0 && e <= b.e_max()) {
                return Err(ConfigError::invalid(
                    "initial_voltage",
                    format!("{e} V must lie in (0, E_max] = (0, {}]", b.e_max()),
                ));
            }
        }
        if matches!(self.kinematics, Kinematics::DifferentialDrive { .. }) {
            return Err(ConfigError::invalid(
                "kinematics",
                "the linear plant drives a single integrator or a unicycle: a differential drive's motors need the voltage battery",
            ));
        }
        Ok(())
    }
}

impl DaemonConfig for RobotConfig {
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
}
