//! Scenario configuration: every parameter of a simulated fleet, serde-strict so that a TOML
//! or JSON scenario file with a misspelt key is refused, and the built-in scenarios of the
//! thesis's section 5.7.

use super::gossip::GossipConfig;
use super::mission::{Arena, CollisionAvoidance, MissionConfig, MissionKind, RandomWalk};
use super::plant::Kinematics;
use homeward_common::agent::{AgentParams, Gains};
use homeward_common::battery::ExponentialBattery;
use homeward_common::battery::{DischargeOverrides, TABLE_5_1, TABLE_5_2};
use homeward_common::capacity::{
    CapacityError, ExponentialCapacity, HeterogeneousCapacity, RobotDischarge, Verdict,
};
use homeward_common::cbf::{ChargingStation, DrainBound};
use homeward_common::check::{non_negative, positive, ValueError};
use homeward_common::estimator::EstimatorSettings;
use homeward_common::ids::RobotId;
pub use homeward_common::site::StationSite;
use homeward_common::site::{COVERAGE_DELTA_T, TABLE_5_3_T_CH};
use homeward_common::wire::Discharge;
use serde::{Deserialize, Deserializer, Serialize};

/// A scenario's `[battery]`: the robot's discharge model (5.6) and its lower bound, which the
/// agent uses exactly. Fields left out take Table 5.1's values; an unknown field is refused.
fn battery_over_table_5_1<'de, D: Deserializer<'de>>(d: D) -> Result<Discharge, D::Error> {
    Ok(DischargeOverrides::deserialize(d)?.over(TABLE_5_1))
}

/// The true battery of the simulated robots, relative to the model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TruthConfig {
    /// Relative mismatch of `k_e`: the true `k_e` is `k_e (1 + k_e_mismatch)`. Positive values
    /// make the model optimistic (non-conservative). Default 0.
    pub k_e_mismatch: f64,
    /// Relative mismatch of `k_b`: the true `k_b` is `k_b (1 + k_b_mismatch)`. Default 0.
    pub k_b_mismatch: f64,
    /// V, standard deviation of the Gaussian voltage-measurement noise. Default 0.
    pub noise_std: f64,
    /// Per-robot spread of the `k_e` mismatch: each robot's is `k_e_mismatch` plus a seeded
    /// draw, uniform in `±k_e_spread`. Default 0.
    pub k_e_spread: f64,
    /// Per-robot spread of the `k_b` mismatch, as `k_e_spread`. Default 0.
    pub k_b_spread: f64,
    /// V per m/s: the measured voltage sags by this much per m/s of the robot's speed (the
    /// battery's own voltage does not). Default 0.
    pub sag: f64,
    /// Relative growth of the true `k_e` at every charge (capacity fade). Default 0.
    pub ageing: f64,
}

impl TruthConfig {
    /// Batteries exactly as the model says.
    pub const EXACT: Self = Self {
        k_e_mismatch: 0.0,
        k_b_mismatch: 0.0,
        noise_std: 0.0,
        k_e_spread: 0.0,
        k_b_spread: 0.0,
        sag: 0.0,
        ageing: 0.0,
    };
}

impl Default for TruthConfig {
    fn default() -> Self {
        Self::EXACT
    }
}

/// The agent's parameters besides the battery model and `δ_t` (see [`AgentParams`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// V, margin above `V_lb` for the lowest targeted `V_m` (`AgentParams::v_lb_margin`).
    /// Default 0.001.
    pub v_lb_margin: f64,
    /// V, upper guard on `V_m` (`h_U`), below `V0`. Default 7.95.
    pub v_m_max: f64,
    /// m/s, return speed `v_r` of `Γ` (5.8). Default 0.1.
    pub v_r: f64,
    /// m/s, speed limit of the robot (QP cone and plant). Default 0.3.
    pub u_max: f64,
    /// CBF gains and QP weights (`beta_s`, `beta_c`, `beta_l`, `k_p`, `epsilon`, `w_eta`).
    pub gains: Gains,
    /// s, tie floor on `|T_ai − T_aj|` (Remark 4). Default 0.001.
    pub tie_floor: f64,
    /// V, charged once `V ≥ V0 − charged_tolerance`. Default 0.001.
    pub charged_tolerance: f64,
    /// `{ rate = V/s, sag = V }`: the drain bound's energy row (`AgentParams::drain_bound`).
    /// Unset (default): none.
    pub drain_bound: Option<DrainBound>,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            v_lb_margin: 1e-3,
            v_m_max: 7.95,
            v_r: 0.1,
            u_max: 0.3,
            gains: Gains::default(),
            tie_floor: 1e-3,
            charged_tolerance: 1e-3,
            drain_bound: None,
        }
    }
}

/// Randomly placed cylindrical obstacles (section 5.7.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObstacleConfig {
    /// Number of obstacles. Default 0 (9 in `random_walk_obstacles`).
    pub count: usize,
    /// m, radius. Default 0.15.
    pub radius: f64,
    /// m, least free gap between two obstacles, and between an obstacle and the station's
    /// keep-out circle. Default 0.3.
    pub clearance: f64,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        Self {
            count: 0,
            radius: 0.15,
            clearance: 0.3,
        }
    }
}

/// The robot bodies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BodyConfig {
    /// Kinematics: `{ type = "single_integrator" }` (default) or
    /// `{ type = "unicycle", handle = 0.05 }` (handle `ℓ` in m, (5.44)).
    pub kinematics: Kinematics,
    /// m, body radius: walls and obstacles stop the body this far out. Default 0.07 (Khepera IV).
    pub radius: f64,
    /// m, least distance between robots' initial positions. Default 0.5.
    pub initial_spacing: f64,
}

impl Default for BodyConfig {
    fn default() -> Self {
        Self {
            kinematics: Kinematics::SingleIntegrator,
            radius: 0.07,
            initial_spacing: 0.5,
        }
    }
}

/// How the robots' initial `V_m` are chosen (Remark 4: they must differ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum InitialVm {
    /// `AgentParams::initial_v_m_spread`: spread evenly in voltage over `[V_lb, V_m,max]`; the
    /// coordination CBF has to separate the arrivals during the first cycle.
    Spread,
    /// `AgentParams::initial_v_m`: arrival times spaced from the last robot (which targets `V_lb`): robot `k`
    /// targets the `V_m` that makes it arrive `(N − 1 − k) spacing` earlier ((5.20) inverted).
    /// The spacing is `δ_t,cr` (every gap, the wrap-around included, equals `δ_t,cr ≥ δ_t`),
    /// reduced if needed so that the highest `V_m` stays below `V_m,max`.
    Schedule,
}

/// A complete simulated fleet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Name used for output folders and plots. Default "custom".
    pub name: String,
    /// Number of robots `N`. Default 7.
    pub robots: usize,
    /// Charging cycles every robot must complete before the run ends. Default 5.
    pub cycles: u32,
    /// s, the run stops here even if not every robot has completed `cycles` (0: automatic,
    /// `(cycles + 2) (T_a,full + T_ch)`). Default 0.
    pub max_time: f64,
    /// s, control period. Default 0.1 (10 Hz, as the thesis's robots).
    pub dt: f64,
    /// s, period of the CSV time series (0: no CSV). Default 1.
    pub record_period: f64,
    /// s, desired separation of consecutive arrivals `δ_t`. Default 165 (coverage).
    pub delta_t: f64,
    #[serde(deserialize_with = "battery_over_table_5_1")]
    pub battery: Discharge,
    pub truth: TruthConfig,
    pub agent: AgentConfig,
    pub station: StationSite,
    /// The walls. Default: 6 m × 6 m centred on the origin.
    pub arena: Arena,
    pub body: BodyConfig,
    pub obstacles: ObstacleConfig,
    pub mission: MissionConfig,
    pub gossip: GossipConfig,
    /// Initial `V_m`: `{ type = "schedule" }` (default) or `{ type = "spread" }`.
    pub initial_v_m: InitialVm,
    /// The online battery estimator of every robot (off by default: the thesis's robots know
    /// their model).
    pub estimator: EstimatorSettings,
    /// When positive, `δ_t` is this share of the *true* fleet's `δ_t,cr` (Remark 9, each
    /// robot's drawn battery aged by `cycles` charges) instead of `delta_t`. Default 0.
    pub delta_t_true_share: f64,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "custom".to_string(),
            robots: 7,
            cycles: 5,
            max_time: 0.0,
            dt: 0.1,
            record_period: 1.0,
            delta_t: COVERAGE_DELTA_T,
            battery: TABLE_5_1,
            truth: TruthConfig::default(),
            agent: AgentConfig::default(),
            station: StationSite::default(),
            arena: Arena::default(),
            body: BodyConfig::default(),
            obstacles: ObstacleConfig::default(),
            mission: MissionConfig::default(),
            gossip: GossipConfig::default(),
            initial_v_m: InitialVm::Schedule,
            estimator: EstimatorSettings::default(),
            delta_t_true_share: 0.0,
        }
    }
}

/// Names of the built-in scenarios.
pub const BUILT_IN: [&str; 4] = [
    "coverage",
    "random_walk",
    "random_walk_obstacles",
    "waypoint",
];

/// An invalid scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("unknown built-in scenario `{0}` (known: coverage, random_walk, random_walk_obstacles, waypoint)")]
    Unknown(String),
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error("`robots` must be at least 1")]
    NoRobots,
    #[error("`cycles` must be at least 1")]
    NoCycles,
    #[error("`gossip.drop_rate` = {0} must lie in [0, 1)")]
    DropRate(f64),
    #[error("`{name}` = {value} must be at most {most}")]
    TooLarge {
        name: &'static str,
        value: f64,
        most: f64,
    },
    #[error("`truth.{name}` = {value} must be above -1 (the true parameter must stay positive)")]
    Mismatch { name: &'static str, value: f64 },
    #[error("the station (radius {radius} m at ({x}, {y})) must lie inside the arena")]
    StationOutside { x: f64, y: f64, radius: f64 },
    #[error("agent: {0}")]
    Agent(#[from] homeward_common::agent::StepError),
    #[error("mission: {0}")]
    Mission(#[from] super::mission::MissionError),
    #[error("capacity: {0}")]
    Capacity(#[from] CapacityError),
    #[error("the true battery is invalid: {0}")]
    Truth(homeward_common::battery::BatteryError),
    #[error("body.kinematics: {0}")]
    Drive(#[from] crate::drive::DriveError),
}

impl Scenario {
    /// A built-in scenario by name.
    ///
    /// * `coverage`: Table 5.1, `δ_t` 165 s, Voronoi coverage (5.47) with the station keep-out
    ///   (5.49).
    /// * `random_walk`: Table 5.2 (`k_e` 0.00195), `δ_t` 105 s, random walk (5.50)–(5.52) with
    ///   inter-robot avoidance (5.53).
    /// * `random_walk_obstacles`: `random_walk` among 9 random cylinders of radius 0.15 m.
    /// * `waypoint`: Table 5.3 (3 robots, `k_e` 0.00195, `T_ch` 65 s), `δ_t` 220 s, waypoint
    ///   navigation (5.54) — the thesis's Cognifly experiment.
    pub fn built_in(name: &str) -> Result<Self, ScenarioError> {
        let walk = |name: &str, obstacles: usize| Scenario {
            name: name.to_string(),
            delta_t: 105.0,
            battery: TABLE_5_2,
            obstacles: ObstacleConfig {
                count: obstacles,
                ..ObstacleConfig::default()
            },
            mission: MissionConfig {
                kind: MissionKind::RandomWalk(RandomWalk::default()),
                collision: CollisionAvoidance {
                    enabled: true,
                    ..CollisionAvoidance::default()
                },
                ..MissionConfig::default()
            },
            ..Scenario::default()
        };
        match name {
            "coverage" => Ok(Scenario {
                name: name.to_string(),
                ..Scenario::default()
            }),
            "random_walk" => Ok(walk(name, 0)),
            "random_walk_obstacles" => Ok(walk(name, 9)),
            "waypoint" => Ok(Scenario {
                name: name.to_string(),
                robots: 3,
                delta_t: 220.0,
                battery: TABLE_5_2,
                station: StationSite {
                    t_ch: TABLE_5_3_T_CH,
                    ..StationSite::default()
                },
                mission: MissionConfig {
                    kind: MissionKind::Waypoint {
                        gain: 0.5,
                        tolerance: 0.1,
                        waypoints: Vec::new(),
                    },
                    ..MissionConfig::default()
                },
                ..Scenario::default()
            }),
            other => Err(ScenarioError::Unknown(other.to_string())),
        }
    }

    /// The robot's (conservative) model.
    pub fn model(&self) -> Result<ExponentialBattery, ScenarioError> {
        let b = self.battery;
        Ok(ExponentialBattery::new(b.v0, b.k_b, b.k_e)
            .map_err(homeward_common::agent::StepError::from)?)
    }

    /// The true battery of the plant.
    pub fn truth(&self) -> Result<ExponentialBattery, ScenarioError> {
        let b = self.battery;
        ExponentialBattery::new(
            b.v0,
            b.k_b * (1.0 + self.truth.k_b_mismatch),
            b.k_e * (1.0 + self.truth.k_e_mismatch),
        )
        .map_err(ScenarioError::Truth)
    }

    /// The true battery of each robot for `seed`: the mismatch plus each robot's seeded draw
    /// within the spreads (as of the first charge; `ageing` acts from there).
    pub fn truths(
        &self,
        rng: &mut impl rand::Rng,
    ) -> Result<Vec<ExponentialBattery>, ScenarioError> {
        let b = self.battery;
        let t = self.truth;
        let mut draw = |spread: f64| {
            if spread > 0.0 {
                rng.gen_range(-spread..=spread)
            } else {
                0.0
            }
        };
        (0..self.robots)
            .map(|_| {
                let k_e = b.k_e * (1.0 + t.k_e_mismatch + draw(t.k_e_spread));
                let k_b = b.k_b * (1.0 + t.k_b_mismatch + draw(t.k_b_spread));
                ExponentialBattery::new(b.v0, k_b, k_e).map_err(ScenarioError::Truth)
            })
            .collect()
    }

    /// s, `δ_t,cr` (5.38) of a fleet of true batteries (Remark 9), each aged by `cycles`
    /// charges: the separation the true fleet can keep to its last charge.
    pub fn true_delta_t_cr(&self, truths: &[ExponentialBattery]) -> Result<f64, ScenarioError> {
        let age = (1.0 + self.truth.ageing).powi(self.cycles as i32);
        let robots = truths
            .iter()
            .enumerate()
            .map(|(k, b)| {
                Ok(RobotDischarge {
                    id: RobotId::new(format!("r{k}")).expect("a valid id"),
                    battery: ExponentialBattery::new(b.v0(), b.k_b(), b.k_e() * age)
                        .map_err(ScenarioError::Truth)?,
                })
            })
            .collect::<Result<Vec<_>, ScenarioError>>()?;
        let c = HeterogeneousCapacity::new(
            self.battery.v0,
            self.battery.v_lb,
            self.station.t_ch,
            robots,
        )?;
        Ok(c.delta_t_cr())
    }

    pub fn charging_station(&self) -> ChargingStation {
        self.station.charging_station()
    }

    /// The agent parameters every robot runs with.
    pub fn agent_params(&self) -> Result<AgentParams, ScenarioError> {
        let a = self.agent;
        let p = AgentParams {
            battery: self.model()?,
            v_lb: self.battery.v_lb,
            v_lb_margin: a.v_lb_margin,
            v_m_max: a.v_m_max,
            delta_t: self.delta_t,
            station: self.charging_station(),
            v_r: a.v_r,
            u_max: Some(a.u_max),
            gains: a.gains,
            tie_floor: a.tie_floor,
            charged_tolerance: a.charged_tolerance,
            drain_bound: a.drain_bound,
        };
        p.validate()?;
        Ok(p)
    }

    /// The station capacity of this fleet (section 5.6), from the robots' model.
    pub fn capacity(&self) -> Result<ExponentialCapacity, ScenarioError> {
        Ok(ExponentialCapacity::new(
            self.model()?,
            self.battery.v_lb,
            self.station.t_ch,
            self.robots as u64,
        )?)
    }

    /// The capacity verdict for this scenario's `δ_t` ((5.38)–(5.40)): empty when feasible.
    pub fn capacity_verdict(&self) -> Result<Verdict, ScenarioError> {
        Ok(self.capacity()?.check(Some(self.delta_t))?)
    }

    /// V, the initial `V_m` of every robot (see [`InitialVm`]).
    pub fn initial_v_ms(&self) -> Result<Vec<f64>, ScenarioError> {
        let p = self.agent_params()?;
        let n = self.robots;
        match self.initial_v_m {
            InitialVm::Spread => Ok((0..n).map(|k| p.initial_v_m_spread(k, n)).collect()),
            InitialVm::Schedule => Ok((0..n)
                .map(|k| p.initial_v_m(k, n, self.station.t_ch))
                .collect()),
        }
    }

    /// s, the run's time cap: `max_time`, or `(cycles + 2)(T_a,full + T_ch)` when 0.
    pub fn time_cap(&self) -> Result<f64, ScenarioError> {
        if self.max_time > 0.0 {
            return Ok(self.max_time);
        }
        let cap = self.capacity()?;
        Ok(f64::from(self.cycles + 2) * (cap.t_a_full() + cap.t_ch()))
    }

    /// Check every parameter; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.robots == 0 {
            return Err(ScenarioError::NoRobots);
        }
        if self.cycles == 0 {
            return Err(ScenarioError::NoCycles);
        }
        non_negative("max_time", self.max_time)?;
        positive("dt", self.dt)?;
        non_negative("record_period", self.record_period)?;
        positive("delta_t", self.delta_t)?;
        self.station.validate()?;
        non_negative("truth.noise_std", self.truth.noise_std)?;
        non_negative("truth.sag", self.truth.sag)?;
        non_negative("delta_t_true_share", self.delta_t_true_share)?;
        for (name, value, most) in [
            ("truth.k_e_spread", self.truth.k_e_spread, 0.5),
            ("truth.k_b_spread", self.truth.k_b_spread, 0.5),
            ("truth.ageing", self.truth.ageing, 0.1),
        ] {
            non_negative(name, value)?;
            if value > most {
                return Err(ScenarioError::TooLarge { name, value, most });
            }
        }
        self.estimator.validate()?;
        for (name, value) in [
            (
                "k_e_mismatch",
                self.truth.k_e_mismatch - self.truth.k_e_spread,
            ),
            (
                "k_b_mismatch",
                self.truth.k_b_mismatch - self.truth.k_b_spread,
            ),
        ] {
            if !(value.is_finite() && value > -1.0) {
                return Err(ScenarioError::Mismatch { name, value });
            }
        }
        self.truth()?;
        positive("body.radius", self.body.radius)?;
        non_negative("body.initial_spacing", self.body.initial_spacing)?;
        if let Some(handle) = self.body.kinematics.handle() {
            positive("body.kinematics.handle", handle)?;
        }
        self.body.kinematics.validate_plant()?;
        positive("obstacles.radius", self.obstacles.radius)?;
        non_negative("obstacles.clearance", self.obstacles.clearance)?;
        positive("arena.width", self.arena.width())?;
        positive("arena.height", self.arena.height())?;
        let st = self.charging_station();
        if !self.arena.contains(st.center, st.radius) {
            return Err(ScenarioError::StationOutside {
                x: st.center.x,
                y: st.center.y,
                radius: st.radius,
            });
        }
        self.gossip.validate()?;
        self.agent_params()?;
        self.mission.validate(self.station.radius)?;
        self.capacity()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_ins_are_valid_and_feasible() {
        for name in BUILT_IN {
            let s = Scenario::built_in(name).expect("known");
            s.validate().expect("valid");
            assert!(s.capacity_verdict().expect("ok").is_feasible(), "{name}");
        }
    }

    #[test]
    fn built_in_limits_match_the_tables() {
        let cr = |n: &str| {
            Scenario::built_in(n)
                .expect("known")
                .capacity()
                .expect("ok")
                .delta_t_cr()
        };
        assert!((cr("coverage") - 171.3).abs() < 0.05); // Table 5.1
        assert!((cr("random_walk") - 106.8).abs() < 0.05); // Table 5.2
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = serde_json::from_str::<Scenario>(r#"{"robts": 3}"#);
        assert!(e.is_err());
        let e = serde_json::from_str::<Scenario>(r#"{"battery": {"ke": 0.1}}"#);
        assert!(e.is_err());
        let ok: Scenario =
            serde_json::from_str(r#"{"robots": 3, "battery": {"k_e": 0.002}}"#).expect("valid");
        assert_eq!(ok.robots, 3);
        assert_eq!(ok.battery.k_b, 1.1911);
    }

    #[test]
    fn a_partial_battery_table_keeps_table_5_1_for_the_rest() {
        let s: Scenario = toml::from_str("[battery]\nk_e = 0.002\n").expect("parses");
        assert_eq!(
            s.battery,
            Discharge {
                k_e: 0.002,
                ..TABLE_5_1
            }
        );
        let s: Scenario = toml::from_str("robots = 2\n").expect("parses");
        assert_eq!(s.battery, TABLE_5_1);
        let e = toml::from_str::<Scenario>("[battery]\nke = 0.1\n").expect_err("unknown field");
        assert!(e.to_string().contains("ke"), "{e}");
        let e = toml::from_str::<Scenario>("[battery]\nk_e = \"x\"\n").expect_err("a string");
        // The error points at the field itself.
        assert!(e.to_string().contains("k_e = \"x\""), "{e}");
    }

    #[test]
    fn a_differential_drive_body_takes_its_plant_settings_from_the_file() {
        let text = "[body]\nkinematics = { type = \"differential_drive\", handle = 0.1, plant = { capacity_scale = 0.01, idle_current = 0.2 } }\n";
        let s: Scenario = toml::from_str(text).expect("parses");
        s.validate().expect("valid");
        let Kinematics::DifferentialDrive { handle, plant } = s.body.kinematics else {
            panic!("{:?}", s.body.kinematics);
        };
        assert_eq!(
            (handle, plant.capacity_scale, plant.idle_current),
            (0.1, 0.01, 0.2)
        );
        assert_eq!(
            plant.k_p,
            crate::drive::settings::DriveSettings::default().k_p
        );
        let bad = text.replace("0.01", "-0.01");
        let s: Scenario = toml::from_str(&bad).expect("parses");
        let e = s.validate().expect_err("a negative pack").to_string();
        assert!(e.contains("plant.capacity_scale"), "{e}");
        let unknown = text.replace("idle_current", "idle");
        assert!(toml::from_str::<Scenario>(&unknown).is_err());
    }

    #[test]
    fn bad_values_are_named() {
        let s = Scenario {
            dt: 0.0,
            ..Scenario::default()
        };
        assert!(matches!(
            s.validate(),
            Err(ScenarioError::Value(ValueError { name: "dt", .. }))
        ));
        let s = Scenario {
            truth: TruthConfig {
                k_e_mismatch: -1.5,
                ..TruthConfig::default()
            },
            ..Scenario::default()
        };
        assert!(matches!(s.validate(), Err(ScenarioError::Mismatch { .. })));
    }
}
