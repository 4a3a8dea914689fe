//! The embedded simulated robot of `--sim`: the shared plant (`homeward_common::sim::plant`)
//! and mission (`homeward_common::sim::mission`), advanced on the fleet clock. FW1
//! (`mode = "voltage"`) runs [`SimRobot`] (a battery voltage); FW2 (`mode = "path"`) runs
//! [`PathSim`] (an energy integrating the power model).

use homeward_common::battery::ExponentialBattery;
use homeward_common::homing::RobotModel;
use homeward_common::sim::mission::{random_point, Mission, MissionError, WorldView};
use homeward_common::sim::plant::{BatteryPlant, Body, Dock, Kinematics};
use homeward_common::unicycle::{HandleMap, Pose};
use homeward_common::Vec2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::AgentConfig;
use homeward_transport::config::ConfigError;

/// One simulated robot.
#[derive(Debug)]
pub struct SimRobot {
    /// The body.
    pub body: Body,
    /// The true battery.
    pub battery: BatteryPlant,
    /// The dock state.
    pub dock: Dock,
    mission: Mission,
    rng: ChaCha8Rng,
    station: Vec2,
    radius: f64,
    t_ch: f64,
    /// Battery swaps so far.
    pub charges: u64,
}

/// The mission, the start position and the noise generator of a simulated robot.
fn mission_and_start(cfg: &AgentConfig) -> Result<(Mission, Vec2, ChaCha8Rng), ConfigError> {
    let s = &cfg.sim;
    let seed = cfg.sim_seed();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let station = Vec2::new(cfg.station.center[0], cfg.station.center[1]);
    let mission = Mission::new(
        s.mission.clone(),
        1,
        s.arena,
        station,
        cfg.station.radius,
        cfg.model.u_max.unwrap_or(1.0),
        seed,
    )
    .map_err(|e: MissionError| ConfigError::invalid("sim.mission", e.to_string()))?;
    let start = match s.start {
        Some(p) => Vec2::new(p[0], p[1]),
        None => random_point(
            &mut rng,
            &s.arena,
            station,
            s.mission.station.delta_safe + 0.2,
            0.2,
        ),
    };
    Ok((mission, start, rng))
}

impl SimRobot {
    /// Builds the robot from a validated configuration.
    pub fn new(cfg: &AgentConfig) -> Result<Self, ConfigError> {
        let s = &cfg.sim;
        let station = Vec2::new(cfg.station.center[0], cfg.station.center[1]);
        let speed_limit = cfg.model.u_max.unwrap_or(1.0);
        let (mission, start, rng) = mission_and_start(cfg)?;
        let t = s.truth.unwrap_or(cfg.model.battery);
        let truth = ExponentialBattery::new(t.v0, t.k_b, t.k_e)
            .map_err(|e| ConfigError::invalid("sim.truth", e.to_string()))?;
        let mut battery = BatteryPlant::full(truth, s.noise_std);
        if let Some(v) = s.initial_voltage {
            battery.voltage = v;
        }
        Ok(Self {
            body: Body::new(start, 0.0, s.kinematics, speed_limit),
            battery,
            dock: Dock::Free,
            mission,
            rng,
            station,
            radius: cfg.station.radius,
            t_ch: cfg.station.t_ch,
            charges: 0,
        })
    }

    /// Whether the robot is inside the charging region.
    pub fn inside(&self) -> bool {
        (self.body.position - self.station).norm() <= self.radius
    }

    /// Advances the plant by `dt` fleet seconds under `command` (zero-order hold), ending at
    /// fleet time `now`.
    pub fn advance(&mut self, command: Vec2, dt: f64, now: f64) {
        if dt <= 0.0 {
            return;
        }
        let u = if self.dock.holding() {
            Vec2::zeros()
        } else {
            command
        };
        self.body.advance(u, dt);
        // Docked robots run on the station's power, as in the simulator's fleet runner.
        if !self.dock.holding() {
            self.battery.discharge(dt);
        }
        let inside = self.inside();
        if self.dock.update(now, inside, self.t_ch) {
            self.battery.swap();
            self.charges += 1;
        }
    }

    /// A voltage measurement, V.
    pub fn measure(&mut self) -> f64 {
        self.battery.measure(&mut self.rng)
    }

    /// The mission's nominal velocity at fleet time `now`, m/s.
    pub fn nominal(&mut self, now: f64, dt: f64) -> Result<Vec2, MissionError> {
        let heading = match self.body.kinematics {
            Kinematics::SingleIntegrator => None,
            Kinematics::Unicycle { .. } => Some(self.body.heading),
        };
        let (position, inside) = (self.body.position, self.inside());
        solo_nominal(&mut self.mission, now, dt, position, heading, inside)
    }
}

/// The FW2 robot of `--sim` in path mode: `Ė = P` (6.4) with the configured power model —
/// `P(‖u‖)` (6.5) for a single integrator, `P_u(v, ω)` (6.51) for a unicycle driven through
/// the handle map (6.49) — docked for `station.t_ch` on arrival, then `E = 0`. The plant
/// follows `path.robot` (its handle is `path.robot.reserve.handle`); `sim.kinematics` is FW1's.
#[derive(Debug)]
pub struct PathSim {
    /// Wheel centre and heading (a single integrator: its position, heading unused).
    pub pose: Pose,
    model: RobotModel,
    map: Option<HandleMap>,
    u_max: f64,
    /// J, energy consumed since the last charge, `E`.
    pub energy: f64,
    /// W, power drawn over the last step.
    pub power: f64,
    /// The dock state.
    pub dock: Dock,
    mission: Mission,
    station: Vec2,
    radius: f64,
    t_ch: f64,
    /// Charges so far.
    pub charges: u64,
}

impl PathSim {
    /// Builds the robot from a validated path-mode configuration; `sim.start` is the
    /// controlled point.
    pub fn new(cfg: &AgentConfig) -> Result<Self, ConfigError> {
        let (mission, start, _rng) = mission_and_start(cfg)?;
        let model = cfg.path.robot;
        let map = match model {
            RobotModel::Unicycle { reserve, .. } => Some(HandleMap {
                handle: reserve.handle,
                ..HandleMap::default()
            }),
            RobotModel::SingleIntegrator { .. } => None,
        };
        let handle = map.map_or(0.0, |m| m.handle);
        Ok(Self {
            pose: Pose {
                centre: start - handle * Vec2::new(1.0, 0.0),
                heading: 0.0,
            },
            model,
            map,
            u_max: cfg.model.u_max.unwrap_or(1.0),
            energy: 0.0,
            power: model.linear().power(0.0),
            dock: Dock::Free,
            mission,
            station: Vec2::new(cfg.station.center[0], cfg.station.center[1]),
            radius: cfg.station.radius,
            t_ch: cfg.station.t_ch,
            charges: 0,
        })
    }

    /// m, the controlled point (the handle point of a unicycle).
    pub fn position(&self) -> Vec2 {
        self.pose.handle_point(self.map.map_or(0.0, |m| m.handle))
    }

    /// rad, the heading of a unicycle.
    pub fn heading(&self) -> Option<f64> {
        self.map.map(|_| self.pose.heading)
    }

    /// `(v, ω)` for the command `u` at the current heading (unicycles).
    pub fn inputs(&self, u: Vec2) -> Option<(f64, f64)> {
        self.map.map(|m| m.inputs(self.pose.heading, u))
    }

    /// Whether the controlled point is inside the charging region.
    pub fn inside(&self) -> bool {
        (self.position() - self.station).norm() <= self.radius
    }

    /// Advances by `dt` fleet seconds under `command` (zero-order hold), ending at fleet time
    /// `now`; returns `true` when a charge completed (then `E = 0`).
    pub fn advance(&mut self, command: Vec2, dt: f64, now: f64) -> bool {
        if dt <= 0.0 {
            return false;
        }
        if self.dock.holding() {
            // Docked robots run on the station's power.
            self.power = 0.0;
        } else {
            let n = command.norm();
            let u = if n > self.u_max {
                command * (self.u_max / n)
            } else {
                command
            };
            self.power = match (self.model, self.map) {
                (RobotModel::Unicycle { power, .. }, Some(map)) => {
                    let (v, w) = map.inputs(self.pose.heading, u);
                    self.pose.advance(v, w, dt);
                    power.power(v, w)
                }
                (model, _) => {
                    self.pose.centre += u * dt;
                    model.linear().power(u.norm())
                }
            };
            self.energy += self.power * dt;
        }
        let inside = self.inside();
        if self.dock.update(now, inside, self.t_ch) {
            self.energy = 0.0;
            self.charges += 1;
            return true;
        }
        false
    }

    /// The mission's nominal velocity at fleet time `now`, m/s.
    pub fn nominal(&mut self, now: f64, dt: f64) -> Result<Vec2, MissionError> {
        let (position, heading, inside) = (self.position(), self.heading(), self.inside());
        solo_nominal(&mut self.mission, now, dt, position, heading, inside)
    }
}

/// The nominal of a one-robot mission (the embedded robot is alone in its world).
fn solo_nominal(
    mission: &mut Mission,
    now: f64,
    dt: f64,
    position: Vec2,
    heading: Option<f64>,
    charging: bool,
) -> Result<Vec2, MissionError> {
    let world = WorldView {
        time: now,
        dt,
        positions: &[position],
        headings: &[heading],
        charging: &[charging],
        obstacles: &[],
    };
    mission.nominal(0, &world)
}
