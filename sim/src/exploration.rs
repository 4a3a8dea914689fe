//! One FW2 exploration run (thesis §6.7): a unicycle explores an unknown maze by frontiers,
//! an A* planner re-plans the way home every `T` seconds through Algorithm 2, and the homing
//! filter (ES-CBF or the threshold baseline (6.76)) decides when and how it goes back.
//!
//! Each return ends at the station with a battery swap; the run records every energy on
//! arrival (`EOA = E_nom − E`), the area the lidar has seen, and what the filter did.

use super::drive::battery::{BatteryState, CHOSEN_INITIAL_VOLTAGE};
use super::drive::motor::RobotState;
use super::drive::settings::DriveSettings;
use super::drive::{DriveError, DrivePlant};
use super::explore::{ExplorerConfig, FrontierExplorer, Knowledge, Lidar};
use super::maze::Maze;
use super::planner::HomingPlanner;
use homeward_common::cbf::ChargingStation;
use homeward_common::check::{positive, ValueError};
use homeward_common::homing::{
    Admission, Homing, HomingError, HomingInput, HomingParams, HomingSettings, HomingStep,
    ReturnPolicy, RobotModel,
};
use homeward_common::power::UnicyclePower;
use homeward_common::unicycle::{HandleMap, Pose};
use homeward_common::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Everything about a run except the maze, the method and the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorationConfig {
    /// s, control period.
    pub dt: f64,
    /// Returns to the station per run.
    pub sorties: u32,
    /// s, when set the run ends at this simulated time whatever the sorties (a fixed-duration
    /// comparison: as many returns as fit, the one under way at the end cut off, not counted).
    pub duration: Option<f64>,
    /// s, a sortie that has not come home by then is cut off and counted as a violation.
    pub sortie_timeout: f64,
    /// s, the battery swap at the station.
    pub t_ch: f64,
    /// m/s, the speed limit `u_max`.
    pub u_max: f64,
    /// m, charging radius `δ`.
    pub station_radius: f64,
    /// s, the planner's period `T`.
    pub replan_period: f64,
    /// m, obstacle clearance of the homing planner: the robot may trail the path by
    /// `tracking + lag_slack`, and its wheel centre sits `ℓ` behind the handle point.
    pub clearance: f64,
    /// s, lidar period.
    pub scan_period: f64,
    pub lidar: Lidar,
    pub explorer: ExplorerConfig,
    /// The power surface `P_u(v, ω)`: what the battery of the unicycle body pays, and the
    /// filter's model of the robot either way.
    pub power: UnicyclePower,
    pub drive: HandleMap,
    /// What moves and what the battery pays: the unicycle at `power` (default), or Appendix
    /// A's differential drive and the energy its motors draw.
    pub body: MazeBody,
    /// What the energy row is fed as the current power `P`.
    pub power_feed: PowerFeed,
    /// The filter's settings: `E_nom` (§6.7: 12 kJ), `v_r`, the tracking distance `d` and the
    /// rest. `robot` is the filter's model of the plant: a unicycle whose reserve `handle` is
    /// `drive.handle` (default: the same power surface as `power`). The policy comes from the
    /// run's method.
    pub homing: HomingSettings,
}

impl Default for ExplorationConfig {
    fn default() -> Self {
        Self {
            dt: 0.1,
            sorties: 2,
            duration: None,
            sortie_timeout: 3600.0,
            t_ch: 10.0,
            u_max: 1.0,
            station_radius: 1.0,
            replan_period: 2.0,
            clearance: 0.6,
            scan_period: 0.2,
            lidar: Lidar::default(),
            explorer: ExplorerConfig::default(),
            power: UnicyclePower::default(),
            drive: HandleMap::default(),
            body: MazeBody::Unicycle,
            power_feed: PowerFeed::Measured,
            homing: HomingSettings {
                tracking: 0.5,
                energy_margin: MAZE_ENERGY_MARGIN,
                ..HomingSettings::default()
            },
        }
    }
}

/// The maze robot's body.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum MazeBody {
    /// The unicycle (6.48) under the handle map, integrated exactly; the battery pays the
    /// surface `power` at `(v, ω)`, so the filter's model is the truth.
    #[default]
    Unicycle,
    /// Appendix A's differential drive (docs/drive.md), its handle point at `drive.handle`
    /// following the command through the wheel-speed loop; the battery pays `∫ V_o I_t dt`.
    /// The filter keeps its model `power`, which is then not the truth.
    DifferentialDrive {
        #[serde(default)]
        plant: DriveSettings,
    },
}

/// J, the maze runs' `energy_margin`: what one 0.1 s control period can cost before the next
/// correction, `P dt` (≤ 12 J at full speed) plus the heading reserve's worst step,
/// `c_ψ ω_max dt` = 179.9 J/rad × 2.5 rad/s × 0.1 s = 45 J. With the default 10 J the least
/// `h_e` over the 600-return campaign was −27 J; with 60 J it was +27 J (docs/fw2.md).
pub const MAZE_ENERGY_MARGIN: f64 = 60.0;

/// A, the idle current of the maze's differential drive ([`ExplorationConfig::on_the_drive`]):
/// a small computer and lidar, about 8 W from the full pack.
pub const DRIVE_IDLE_CURRENT: f64 = 1.0;

impl ExplorationConfig {
    /// The maze robot as Appendix A's differential drive with `plant` (its idle current must
    /// be positive), and the filter's model its steady power surface
    /// ([`DriveSettings::steady_power_surface`]) in place of the Scout Mini's: the surface is
    /// the drive's in steady motion, the energy row sees what its battery really delivers.
    pub fn on_the_drive(mut self, plant: DriveSettings) -> Result<Self, DriveError> {
        let surface = plant.steady_power_surface(CHOSEN_INITIAL_VOLTAGE, self.u_max)?;
        self.body = MazeBody::DifferentialDrive { plant };
        self.power = surface;
        if let RobotModel::Unicycle { power, .. } = &mut self.homing.robot {
            *power = surface;
        }
        Ok(self)
    }

    /// The filter parameters for a maze whose station is at `station`.
    pub fn homing_params(&self, station: Vec2) -> HomingParams {
        HomingParams {
            settings: self.homing,
            u_max: self.u_max,
            station: ChargingStation {
                center: station,
                radius: self.station_radius,
            },
        }
    }
}

/// The power the energy row (6.57) sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PowerFeed {
    /// The plant's true power `P_u(v, ω)`, as a power sensor would report it.
    Measured,
    /// (6.73)'s `P(u) + Δ_ω`: the straight-line model at the last command plus the modelled
    /// turning power at `s`. Turning spikes then reach the barrier through the measured `E`
    /// (at rate `γ_e`) instead of speeding up the reference at once.
    Model,
}

/// The method under test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Method {
    EsCbf,
    Threshold { tau: f64 },
}

impl Method {
    /// `"es_cbf"` or `"threshold_0.3"`.
    pub fn label(&self) -> String {
        match self {
            Self::EsCbf => "es_cbf".to_owned(),
            Self::Threshold { tau } => format!("threshold_{tau}"),
        }
    }

    pub fn policy(&self) -> ReturnPolicy {
        match *self {
            Self::EsCbf => ReturnPolicy::EsCbf,
            Self::Threshold { tau } => ReturnPolicy::Threshold { tau },
        }
    }
}

/// What one run measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExplorationRun {
    pub maze: String,
    pub seed: u64,
    pub method: Method,
    /// m/s.
    pub v_r: f64,
    /// J, energy on arrival of each return, in order.
    pub eoa: Vec<f64>,
    /// Some return arrived with `EOA < 0` (or never arrived).
    pub violated: bool,
    /// Sorties cut off by the timeout (the run ends there).
    pub timeouts: u32,
    /// m², area observed by the lidar.
    pub area: f64,
    /// s, simulated time.
    pub time: f64,
    /// J, the least `h_e` seen (ES-CBF's barrier; the baseline's is reported for comparison).
    pub min_h_e: f64,
    /// J, per completed return: the turning reserve when the return began (the turning part
    /// of the price), and what the plant then spent on the way home beyond the straight-line
    /// price `P_u(v, 0)` of the commanded speed: the unicycle's turning energy
    /// `P_u(v, ω) − P_u(v, 0)`, or all the drive drew beyond it (negative where it drew less).
    #[serde(default)]
    pub turning_reserved: Vec<f64>,
    #[serde(default)]
    pub turning_used: Vec<f64>,
    /// m, the path left when each of those returns began.
    #[serde(default)]
    pub return_length: Vec<f64>,
    /// Frozen paths replaced by a plan well inside the budget (a return called off).
    #[serde(default)]
    pub readmitted: u64,
    /// Control steps with the wheel centre inside an occupied cell.
    pub wall_contacts: u64,
    pub steps: u64,
    pub admitted: u64,
    pub sequential: u64,
    pub frozen_refusals: u64,
    pub fallbacks: u64,
    /// Planner calls that found no path over the known map.
    pub plan_failures: u64,
}

/// Why a run could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExplorationError {
    #[error(transparent)]
    Homing(#[from] HomingError),
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error("`homing.robot`: {0}")]
    Robot(&'static str),
    #[error("body: {0}")]
    Drive(#[from] DriveError),
}

/// Run `method` in `maze` with `seed`.
pub fn run(
    config: &ExplorationConfig,
    maze: &Maze,
    method: Method,
    seed: u64,
) -> Result<ExplorationRun, ExplorationError> {
    let mut run = Run::new(config, maze, method, seed)?;
    let within = |t: f64| config.duration.is_none_or(|d| t < d);
    while run.sortie < config.sorties && within(run.t) && run.tick()? {}
    Ok(run.finish())
}

/// A run in progress: the robot, what it knows, its filter, and the clock.
struct Run<'a> {
    config: &'a ExplorationConfig,
    maze: &'a Maze,
    homing: Homing,
    knowledge: Knowledge,
    explorer: FrontierExplorer,
    planner: HomingPlanner,
    pose: Pose,
    /// The differential drive's plant, when that is the body (`pose` then follows it).
    drive: Option<DrivePlant>,
    /// s, simulated time.
    t: f64,
    /// J, spent since the last swap.
    energy: f64,
    /// W, what the energy row is fed.
    power: f64,
    next_scan: f64,
    next_plan: f64,
    sortie_start: f64,
    sortie: u32,
    /// The return under way: its turning reserve and path left at the start, and the turning
    /// energy since.
    homeward: Option<(f64, f64, f64)>,
    out: ExplorationRun,
}

impl<'a> Run<'a> {
    fn new(
        config: &'a ExplorationConfig,
        maze: &'a Maze,
        method: Method,
        seed: u64,
    ) -> Result<Self, ExplorationError> {
        check(config)?;
        let mut params = config.homing_params(maze.station);
        params.settings.policy = method.policy();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_f00d);
        let pose = Pose {
            centre: maze.start,
            heading: rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
        };
        let homing = Homing::new(params, pose.handle_point(config.drive.handle))?;
        let drive = match config.body {
            MazeBody::Unicycle => None,
            MazeBody::DifferentialDrive { plant } => Some(DrivePlant::from_settings(
                &plant,
                config.drive.handle,
                RobotState::at_rest(pose.centre, pose.heading),
                BatteryState::charged(CHOSEN_INITIAL_VOLTAGE),
            )?),
        };
        let mut knowledge = Knowledge::new(&maze.grid);
        knowledge.mark_free_disc(maze.start, 1.5);
        knowledge.mark_free_disc(maze.station, 1.5);
        Ok(Self {
            config,
            maze,
            homing,
            knowledge,
            explorer: FrontierExplorer::new(config.explorer, seed),
            planner: HomingPlanner {
                clearance: config.clearance,
            },
            pose,
            drive,
            t: 0.0,
            energy: 0.0,
            power: match config.body {
                MazeBody::Unicycle => config.power.power(0.0, 0.0),
                MazeBody::DifferentialDrive { plant } => {
                    CHOSEN_INITIAL_VOLTAGE * plant.idle_current
                }
            },
            next_scan: 0.0,
            next_plan: 0.0,
            sortie_start: 0.0,
            sortie: 0,
            homeward: None,
            out: ExplorationRun::new(config, maze, method, seed),
        })
    }

    /// The handle point, what the filter steers.
    fn x(&self) -> Vec2 {
        self.pose.handle_point(self.config.drive.handle)
    }

    /// One control step; `false` when the run ends early (a stranded sortie).
    fn tick(&mut self) -> Result<bool, ExplorationError> {
        let (config, x) = (self.config, self.x());
        if self.t >= self.next_scan {
            config.lidar.scan(
                &self.maze.grid,
                self.pose.centre,
                self.pose.heading,
                &mut self.knowledge,
            );
            self.next_scan = self.t + config.scan_period;
        }
        let nominal = self.explorer.nominal(self.t, x, &self.knowledge);
        if self.t >= self.next_plan {
            self.replan(x, nominal);
        }
        let input = HomingInput {
            position: x,
            energy: self.energy,
            power: self.power,
            nominal,
            heading: Some(self.pose.heading),
        };
        let step = self.homing.step(&input, config.dt);
        self.out.min_h_e = self.out.min_h_e.min(step.h_e);
        let (spent, turning) = self.move_body(Vec2::new(step.u[0], step.u[1]))?;
        self.energy += spent;
        self.homeward = match (self.homeward, step.returning) {
            (_, false) => None,
            (None, true) => Some((step.turning, step.remaining, 0.0)),
            (Some(r), true) => Some(r),
        }
        .map(|(reserved, left, used)| (reserved, left, used + turning));
        self.power = fed_power(config, &step, spent / config.dt);
        self.t += config.dt;
        self.out.steps += 1;
        if self.maze.grid.occupied_at(self.pose.centre) {
            self.out.wall_contacts += 1;
        }
        if self.t - self.sortie_start > config.sortie_timeout {
            // Stranded: the run ends here, its return counted as a violation.
            self.out.eoa.push(config.homing.e_nom - self.energy);
            self.out.violated = true;
            self.out.timeouts += 1;
            return Ok(false);
        }
        if self.homing.arrived(self.x()) && step.returning {
            self.dock();
        }
        Ok(true)
    }

    /// Moves the body one period under `u`. Returns the energy the battery paid (J) and the
    /// part of it the straight-line model `P_u(v, 0)` does not price (J): for the unicycle its
    /// turning; for the drive whatever it drew beyond `P_u(v, 0)` at the commanded speed
    /// (turning, accelerating, the weave, and the model's error).
    fn move_body(&mut self, u: Vec2) -> Result<(f64, f64), DriveError> {
        let config = self.config;
        let dt = config.dt;
        let Some(plant) = self.drive.as_mut() else {
            let (v, w) = config.drive.inputs(self.pose.heading, u);
            self.pose.advance(v, w, dt);
            return Ok((config.power.power(v, w) * dt, config.power.turning(w) * dt));
        };
        // The model prices the commanded speed, as it does for the unicycle.
        let (v, _) = config.drive.inputs(self.pose.heading, u);
        let spent = plant.advance_metered(&u, dt)?;
        self.pose = Pose {
            centre: plant.robot().position,
            heading: plant.robot().heading,
        };
        Ok((spent, spent - config.power.power(v, 0.0) * dt))
    }

    /// W, what the energy row is fed at rest: the model's idle power, or what the drive's
    /// battery delivers standing still.
    fn resting_power(&self) -> f64 {
        match &self.drive {
            None => self.config.power.power(0.0, 0.0),
            Some(plant) => plant.output_voltage() * plant.total_current(),
        }
    }

    /// Every `T` seconds: a new path home, offered to the filter.
    fn replan(&mut self, x: Vec2, nominal: Vec2) {
        self.next_plan = self.t + self.config.replan_period;
        let nominal_power = self.config.power.linear().power(nominal.norm());
        let offer = (self.energy, nominal_power);
        let station = self.maze.station;
        if !offer_plan(
            &self.planner,
            &self.knowledge,
            &mut self.homing,
            station,
            x,
            offer,
        ) {
            self.out.plan_failures += 1;
        }
    }

    /// Home: the energy on arrival is recorded, then the swap, then a new sortie.
    fn dock(&mut self) {
        let eoa = self.config.homing.e_nom - self.energy;
        self.out.eoa.push(eoa);
        if let Some((reserved, left, used)) = self.homeward.take() {
            self.out.turning_reserved.push(reserved);
            self.out.turning_used.push(used);
            self.out.return_length.push(left);
        }
        self.out.violated |= eoa < 0.0;
        self.sortie += 1;
        // The robot waits at the station, then starts over with a full budget.
        self.t += self.config.t_ch;
        self.energy = 0.0;
        if let Some(plant) = self.drive.as_mut() {
            plant.halt();
            plant.recharge(CHOSEN_INITIAL_VOLTAGE);
        }
        self.power = self.resting_power();
        self.sortie_start = self.t;
        self.homing.reset(self.x());
        self.next_plan = self.t;
    }

    fn finish(mut self) -> ExplorationRun {
        let c = self.homing.counters();
        self.out.admitted = c.admitted;
        self.out.sequential = c.sequential;
        self.out.frozen_refusals = c.frozen_refusals;
        self.out.fallbacks = c.fallbacks;
        self.out.readmitted = c.readmitted;
        self.out.area = self.knowledge.area_covered();
        self.out.time = self.t;
        self.out
    }
}

/// Plans a path home from `x` over what is known and offers it at `(energy, nominal power)`;
/// `false` when no path was found or the path was invalid.
fn offer_plan(
    planner: &HomingPlanner,
    knowledge: &Knowledge,
    homing: &mut Homing,
    station: Vec2,
    x: Vec2,
    (energy, nominal_power): (f64, f64),
) -> bool {
    let Some(path) = planner.plan(knowledge, x, station) else {
        return false;
    };
    match homing.offer(&path, x, energy, nominal_power) {
        Admission::Invalid { .. } => false,
        Admission::Admitted
        | Admission::Sequential { .. }
        | Admission::Frozen
        | Admission::Readmitted { .. } => true,
    }
}

/// W, the power the energy row sees next step ([`PowerFeed`]).
fn fed_power(config: &ExplorationConfig, step: &HomingStep, true_power: f64) -> f64 {
    match config.power_feed {
        PowerFeed::Measured => true_power,
        PowerFeed::Model => config.power.linear().power(step.u[0].hypot(step.u[1])) + step.reserve,
    }
}

/// The run's periods are positive, and the filter models the robot that runs: a unicycle
/// with its handle point where the drive puts it.
fn check(config: &ExplorationConfig) -> Result<(), ExplorationError> {
    positive("dt", config.dt)?;
    positive("scan_period", config.scan_period)?;
    positive("replan_period", config.replan_period)?;
    positive("sortie_timeout", config.sortie_timeout)?;
    if let Some(d) = config.duration {
        positive("duration", d)?;
    }
    match config.homing.robot {
        RobotModel::Unicycle { reserve, .. } if reserve.handle == config.drive.handle => Ok(()),
        RobotModel::Unicycle { .. } => Err(ExplorationError::Robot(
            "`reserve.handle` must equal `drive.handle`",
        )),
        RobotModel::SingleIntegrator { .. } => Err(ExplorationError::Robot(
            "the maze robot is a unicycle: `type = \"unicycle\"`",
        )),
    }
}

impl ExplorationRun {
    /// A run of `method` in `maze` with `seed`, before its first step.
    fn new(config: &ExplorationConfig, maze: &Maze, method: Method, seed: u64) -> Self {
        Self {
            maze: maze.name.clone(),
            seed,
            method,
            v_r: config.homing.v_r,
            eoa: Vec::with_capacity(config.sorties.min(64) as usize),
            violated: false,
            timeouts: 0,
            area: 0.0,
            time: 0.0,
            min_h_e: f64::INFINITY,
            turning_reserved: Vec::new(),
            turning_used: Vec::new(),
            return_length: Vec::new(),
            readmitted: 0,
            wall_contacts: 0,
            steps: 0,
            admitted: 0,
            sequential: 0,
            frozen_refusals: 0,
            fallbacks: 0,
            plan_failures: 0,
        }
    }
}
