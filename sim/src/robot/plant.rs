//! The simulated robot's plants, advanced on the fleet clock: [`VoltageRobot`] (a battery
//! voltage following (5.6), for FW1 agents), [`EnergyRobot`] (the energy integrating a power
//! model (6.4)–(6.5)/(6.51), for FW2 agents) and [`LinearRobot`] (chapter 4's linear battery
//! charging in place, for `mode = "linear"` agents). Each carries its own mission, which writes the
//! nominal command a mission controller would.

use homeward_common::battery::LinearBattery;
use homeward_common::homing::RobotModel;
use homeward_common::unicycle::{HandleMap, Pose};
use homeward_common::Vec2;
use homeward_transport::config::ConfigError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::config::RobotConfig;
use crate::mission::{random_point, Mission, MissionError, WorldView};
use crate::plant::{BatteryPlant, Body, Dock, Kinematics};

/// A robot whose battery is a voltage (5.6).
#[derive(Debug)]
pub struct VoltageRobot {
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
fn mission_and_start(cfg: &RobotConfig) -> Result<(Mission, Vec2, ChaCha8Rng), ConfigError> {
    let seed = cfg.seed();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let station = cfg.station_center();
    let mission = Mission::new(
        cfg.mission.clone(),
        1,
        cfg.arena,
        station,
        cfg.station.radius,
        cfg.u_max,
        seed,
    )
    .map_err(|e: MissionError| ConfigError::invalid("mission", e.to_string()))?;
    let start = match cfg.start {
        Some(p) => Vec2::new(p[0], p[1]),
        None => random_point(
            &mut rng,
            &cfg.arena,
            station,
            cfg.mission.station.delta_safe + 0.2,
            0.2,
        ),
    };
    Ok((mission, start, rng))
}

impl VoltageRobot {
    /// Builds the robot from a validated configuration.
    pub fn new(cfg: &RobotConfig) -> Result<Self, ConfigError> {
        let station = cfg.station_center();
        let (mission, start, rng) = mission_and_start(cfg)?;
        let truth = cfg
            .battery
            .build()
            .map_err(|e| ConfigError::invalid("battery", e.to_string()))?;
        let mut battery = BatteryPlant::full(truth, cfg.noise_std);
        if let Some(v) = cfg.initial_voltage {
            battery.voltage = v;
        }
        Ok(Self {
            body: {
                let mut body = Body::new(start, 0.0, cfg.kinematics, cfg.u_max);
                body.recharge(battery.voltage);
                body
            },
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
            self.battery.discharge_with(&self.body, dt);
        }
        let inside = self.inside();
        if self.dock.update(now, inside, self.t_ch) {
            self.battery.swap();
            self.body.recharge(self.battery.voltage);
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
            Kinematics::Unicycle { .. } | Kinematics::DifferentialDrive { .. } => {
                Some(self.body.heading)
            }
        };
        let (position, inside) = (self.body.position, self.inside());
        solo_nominal(&mut self.mission, now, dt, position, heading, inside)
    }
}

/// A robot whose battery is an energy budget: `Ė = P` (6.4) with the configured power model —
/// `P(‖u‖)` (6.5) for a single integrator, `P_u(v, ω)` (6.51) for a unicycle driven through
/// the handle map (6.49) — docked for `station.t_ch` on arrival, then `E = 0`. The body
/// follows `power` (its handle is `power.reserve.handle`); `kinematics` is the voltage plant's.
#[derive(Debug)]
pub struct EnergyRobot {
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

impl EnergyRobot {
    /// Builds the robot from a validated configuration; `start` is the controlled point.
    pub fn new(cfg: &RobotConfig) -> Result<Self, ConfigError> {
        let (mission, start, _rng) = mission_and_start(cfg)?;
        let model = cfg.power;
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
            u_max: cfg.u_max,
            energy: 0.0,
            power: model.linear().power(0.0),
            dock: Dock::Free,
            mission,
            station: cfg.station_center(),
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

/// The nominal of a one-robot mission (each simulated robot is alone in its world).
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

/// A robot with chapter 4's linear battery (4.6) that charges in place: `Ė = −k_e` outside
/// the charging region, `+k_ch` inside (membership at the start of each step, as in
/// `homeward-sim linear`). No dock: the base does what the command says while it charges, and
/// `E` is not clamped at `E_max` (an overshoot stays visible).
#[derive(Debug)]
pub struct LinearRobot {
    /// The body (single integrator or unicycle).
    pub body: Body,
    /// The true battery.
    pub battery: LinearBattery,
    /// V, the true charge `E`.
    pub energy: f64,
    noise_std: f64,
    mission: Mission,
    rng: ChaCha8Rng,
    station: Vec2,
    radius: f64,
    was_inside: bool,
    /// Visits completed (the robot entered the region and left it again).
    pub charges: u64,
}

impl LinearRobot {
    /// Builds the robot from a validated configuration: full (`E_max`) unless
    /// `initial_voltage` says otherwise.
    pub fn new(cfg: &RobotConfig) -> Result<Self, ConfigError> {
        let (mission, start, rng) = mission_and_start(cfg)?;
        let battery = cfg.linear_battery.build()?;
        let station = cfg.station_center();
        let body = Body::new(start, 0.0, cfg.kinematics, cfg.u_max);
        let inside = (body.position - station).norm() <= cfg.station.radius;
        Ok(Self {
            body,
            battery,
            energy: cfg.initial_voltage.unwrap_or(battery.e_max()),
            noise_std: cfg.noise_std,
            mission,
            rng,
            station,
            radius: cfg.station.radius,
            was_inside: inside,
            charges: 0,
        })
    }

    /// Whether the controlled point is inside the charging region.
    pub fn inside(&self) -> bool {
        (self.body.position - self.station).norm() <= self.radius
    }

    /// Advances by `dt` fleet seconds under `command` (zero-order hold).
    pub fn advance(&mut self, command: Vec2, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let charging = self.inside();
        self.energy += self.battery.rate(charging) * dt;
        self.body.advance(command, dt);
        let inside = self.inside();
        if self.was_inside && !inside {
            self.charges += 1;
        }
        self.was_inside = inside;
    }

    /// A measurement of `E`, V: the truth plus Gaussian noise of `noise_std` (Box–Muller).
    pub fn measure(&mut self) -> f64 {
        if self.noise_std <= 0.0 {
            return self.energy;
        }
        let u1: f64 = self.rng.gen_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = self.rng.gen();
        let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        self.energy + self.noise_std * g
    }

    /// The mission's nominal velocity at fleet time `now`, m/s.
    pub fn nominal(&mut self, now: f64, dt: f64) -> Result<Vec2, MissionError> {
        let heading = self.body.kinematics.handle().map(|_| self.body.heading);
        let (position, inside) = (self.body.position, self.inside());
        solo_nominal(&mut self.mission, now, dt, position, heading, inside)
    }
}
