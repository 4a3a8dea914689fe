//! One simulated robot behind the robot I/O keys, sans IO: it takes the agent's commands
//! (`robot/<robot>/command`), advances its plant on the fleet clock and produces what a robot
//! stack and its mission controller would publish (`robot/<robot>/telemetry`, `.../nominal`).
//! The agent cannot tell it from a real robot; the `homeward-sim robot` binary does the Zenoh
//! I/O around it.
//!
//! Like a real robot stack it honours the command's `valid_until`: once a command has expired
//! (a frozen or crashed agent, a lost link) the base stops until a fresh command arrives.

pub mod config;
pub mod plant;

use std::collections::BTreeMap;

use homeward_common::ids::RobotId;
use homeward_common::wire::{self, Command, CommandMode, Nominal, Telemetry};
use homeward_common::Vec2;
use homeward_transport::config::ConfigError;
use serde::{Deserialize, Serialize};

use self::config::{PlantKind, RobotConfig};
use self::plant::{EnergyRobot, LinearRobot, VoltageRobot};
use crate::mission::MissionError;

/// The JSON ground truth published on `sim/<robot>/status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimStatus {
    /// Status schema version (1).
    pub schema: u16,
    pub robot: String,
    /// s, fleet clock.
    pub now: f64,
    pub plant: PlantKind,
    /// m, the controlled point.
    pub position: [f64; 2],
    /// rad, for a unicycle.
    pub heading: Option<f64>,
    /// V, the true voltage (voltage plant; the charge `E` for the linear plant).
    pub voltage: Option<f64>,
    /// V, the lowest true voltage (linear plant: `E`) at any tick so far.
    pub min_voltage: Option<f64>,
    /// J, energy consumed since the last charge (energy plant).
    pub energy: Option<f64>,
    /// J, the highest energy consumed before any charge so far (energy plant); V, the highest
    /// true `E` at any tick (linear plant).
    pub max_energy: Option<f64>,
    /// Battery swaps (charges) so far; for the linear plant, visits to the region completed.
    pub charges: u64,
    /// Held in the dock now.
    pub docked: bool,
    /// The command in force, if any.
    pub command: Option<CommandView>,
    pub counters: SimCounters,
    /// The command inbox (received, refused for size, dropped when full); filled by the
    /// process that owns the inbox.
    #[serde(default)]
    pub commands: homeward_transport::InboxStats,
}

/// The last command accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandView {
    pub mode: CommandMode,
    /// s, fleet: its stamp and the telemetry stamp it answers.
    pub stamp: f64,
    pub telemetry_stamp: Option<f64>,
    pub valid_until: f64,
    /// Still valid now.
    pub valid: bool,
}

/// What the simulated robot counted.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimCounters {
    /// Plant steps.
    pub ticks: u64,
    /// Commands accepted.
    pub commands: u64,
    /// Commands refused, by reason (`malformed`, `invalid`, `non_finite`, `out_of_order`, …).
    pub refused: BTreeMap<String, u64>,
    /// Ticks before the first command (the base stood still).
    pub idle_ticks: u64,
    /// Ticks during which the last command had expired (the base stood still).
    pub expired_ticks: u64,
    /// Times a command expired before the next one arrived.
    pub expirations: u64,
}

/// The robot's body and battery.
#[derive(Debug)]
enum Plant {
    Voltage(Box<VoltageRobot>),
    Energy(Box<EnergyRobot>),
    Linear(Box<LinearRobot>),
}

/// One simulated robot.
#[derive(Debug)]
pub struct RobotSim {
    robot: RobotId,
    kind: PlantKind,
    plant: Plant,
    command: Option<Command>,
    expired: bool,
    last_tick: Option<f64>,
    min_voltage: Option<f64>,
    max_energy: Option<f64>,
    counters: SimCounters,
}

impl RobotSim {
    /// The robot of a validated configuration, at its start.
    pub fn new(cfg: &RobotConfig) -> Result<Self, ConfigError> {
        let plant = match cfg.plant {
            PlantKind::Voltage => Plant::Voltage(Box::new(VoltageRobot::new(cfg)?)),
            PlantKind::Energy => Plant::Energy(Box::new(EnergyRobot::new(cfg)?)),
            PlantKind::Linear => Plant::Linear(Box::new(LinearRobot::new(cfg)?)),
        };
        Ok(Self {
            robot: cfg.robot.clone(),
            kind: cfg.plant,
            plant,
            command: None,
            expired: false,
            last_tick: None,
            min_voltage: None,
            max_energy: None,
            counters: SimCounters::default(),
        })
    }

    /// Takes a command payload; `Err(reason)` refuses it (the command in force stays).
    pub fn on_command(&mut self, bytes: &[u8]) -> Result<(), &'static str> {
        let refused = match wire::decode_json::<Command>(bytes) {
            Ok(c) if self.command.as_ref().is_some_and(|old| c.stamp < old.stamp) => {
                Err("out_of_order")
            }
            Ok(c) => {
                self.command = Some(c);
                self.expired = false;
                self.counters.commands += 1;
                Ok(())
            }
            Err(e) => Err(match e {
                wire::WireError::NonFinite { .. } => "non_finite",
                wire::WireError::Invalid { .. } => "invalid",
                _ => "malformed",
            }),
        };
        if let Err(reason) = refused {
            *self.counters.refused.entry(reason.to_owned()).or_insert(0) += 1;
        }
        refused
    }

    /// Advances the plant to fleet time `now` under the command in force (zero-order hold; a
    /// command stops applying at its `valid_until`), then returns what the robot publishes:
    /// the mission's nominal (first, so the agent's step uses it) and the telemetry.
    pub fn tick(&mut self, now: f64) -> Result<(Nominal, Telemetry), MissionError> {
        let from = self.last_tick.unwrap_or(now);
        let dt = (now - from).max(0.0);
        self.last_tick = Some(now.max(from));
        self.counters.ticks += 1;
        let (u, held) = self.applied_command(from, dt);
        if dt > 0.0 {
            self.advance(u, held, dt, now);
        }
        self.track_truth();
        let nominal = Nominal {
            stamp: now.max(0.0),
            u: match &mut self.plant {
                Plant::Voltage(r) => r.nominal(now, dt.max(1e-3)),
                Plant::Energy(r) => r.nominal(now, dt.max(1e-3)),
                Plant::Linear(r) => r.nominal(now, dt.max(1e-3)),
            }
            .map(|u| [u.x, u.y])?,
        };
        Ok((nominal, self.telemetry(now)))
    }

    /// The command's velocity and for how long of `[from, from + dt]` it holds.
    fn applied_command(&mut self, from: f64, dt: f64) -> (Vec2, f64) {
        let Some(c) = &self.command else {
            self.counters.idle_ticks += 1;
            return (Vec2::zeros(), 0.0);
        };
        let held = (c.valid_until - from).clamp(0.0, dt);
        if held < dt {
            self.counters.expired_ticks += 1;
            if !self.expired {
                self.expired = true;
                self.counters.expirations += 1;
            }
        }
        (Vec2::new(c.u[0], c.u[1]), held)
    }

    fn advance(&mut self, u: Vec2, held: f64, dt: f64, now: f64) {
        let split = [(u, held), (Vec2::zeros(), dt - held)];
        let mut t = now - dt;
        for (u, span) in split.into_iter().filter(|(_, span)| *span > 0.0) {
            t += span;
            match &mut self.plant {
                Plant::Voltage(r) => r.advance(u, span, t),
                Plant::Energy(r) => {
                    r.advance(u, span, t);
                }
                Plant::Linear(r) => r.advance(u, span),
            }
        }
    }

    fn track_truth(&mut self) {
        match &self.plant {
            Plant::Voltage(r) => {
                let v = r.battery.voltage;
                self.min_voltage = Some(self.min_voltage.map_or(v, |m| m.min(v)));
            }
            Plant::Energy(r) => {
                let e = r.energy;
                self.max_energy = Some(self.max_energy.map_or(e, |m| m.max(e)));
            }
            Plant::Linear(r) => {
                let e = r.energy;
                self.min_voltage = Some(self.min_voltage.map_or(e, |m| m.min(e)));
                self.max_energy = Some(self.max_energy.map_or(e, |m| m.max(e)));
            }
        }
    }

    fn telemetry(&mut self, now: f64) -> Telemetry {
        let stamp = now.max(0.0);
        match &mut self.plant {
            Plant::Voltage(r) => {
                let heading = r
                    .body
                    .unicycle_inputs(Vec2::zeros())
                    .map(|_| r.body.heading);
                Telemetry {
                    stamp,
                    position: [r.body.position.x, r.body.position.y],
                    heading,
                    voltage: Some(r.measure()),
                    energy: None,
                    power: None,
                }
            }
            Plant::Linear(r) => {
                let heading = r.body.kinematics.handle().map(|_| r.body.heading);
                Telemetry {
                    stamp,
                    position: [r.body.position.x, r.body.position.y],
                    heading,
                    voltage: Some(r.measure()),
                    energy: None,
                    power: None,
                }
            }
            Plant::Energy(r) => {
                let p = r.position();
                Telemetry {
                    stamp,
                    position: [p.x, p.y],
                    heading: r.heading(),
                    voltage: None,
                    energy: Some(r.energy),
                    power: Some(r.power),
                }
            }
        }
    }

    /// The ground truth at fleet time `now`.
    pub fn status(&self, now: f64) -> SimStatus {
        let (position, heading, voltage, energy, charges, docked) = match &self.plant {
            Plant::Voltage(r) => (
                r.body.position,
                r.body
                    .unicycle_inputs(Vec2::zeros())
                    .map(|_| r.body.heading),
                Some(r.battery.voltage),
                None,
                r.charges,
                r.dock.holding(),
            ),
            Plant::Energy(r) => (
                r.position(),
                r.heading(),
                None,
                Some(r.energy),
                r.charges,
                r.dock.holding(),
            ),
            Plant::Linear(r) => (
                r.body.position,
                r.body.kinematics.handle().map(|_| r.body.heading),
                Some(r.energy),
                None,
                r.charges,
                false,
            ),
        };
        SimStatus {
            schema: 1,
            robot: self.robot.to_string(),
            now,
            plant: self.kind,
            position: [position.x, position.y],
            heading,
            voltage,
            min_voltage: self.min_voltage,
            energy,
            max_energy: self.max_energy,
            charges,
            docked,
            command: self.command.as_ref().map(|c| CommandView {
                mode: c.mode,
                stamp: c.stamp,
                telemetry_stamp: c.telemetry_stamp,
                valid_until: c.valid_until,
                valid: c.is_valid_at(now),
            }),
            counters: self.counters.clone(),
            commands: Default::default(),
        }
    }
}

#[cfg(test)]
mod tests;
