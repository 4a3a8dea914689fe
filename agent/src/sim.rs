//! The embedded simulated robot of `--sim`: the shared plant (`homeward_common::sim::plant`)
//! and mission (`homeward_common::sim::mission`), advanced on the fleet clock.

use homeward_common::battery::ExponentialBattery;
use homeward_common::sim::mission::{random_point, Mission, MissionError, WorldView};
use homeward_common::sim::plant::{BatteryPlant, Body, Dock, Kinematics};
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

impl SimRobot {
    /// Builds the robot from a validated configuration.
    pub fn new(cfg: &AgentConfig) -> Result<Self, ConfigError> {
        let s = &cfg.sim;
        let seed = cfg.sim_seed();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let station = Vec2::new(cfg.station.center[0], cfg.station.center[1]);
        let speed_limit = cfg.model.u_max.unwrap_or(1.0);
        let mission = Mission::new(
            s.mission.clone(),
            1,
            s.arena,
            station,
            cfg.station.radius,
            speed_limit,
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
        let positions = [self.body.position];
        let headings = [match self.body.kinematics {
            Kinematics::SingleIntegrator => None,
            Kinematics::Unicycle { .. } => Some(self.body.heading),
        }];
        let charging = [self.inside()];
        let world = WorldView {
            time: now,
            dt,
            positions: &positions,
            headings: &headings,
            charging: &charging,
            obstacles: &[],
        };
        self.mission.nominal(0, &world)
    }
}
