//! One FW2 exploration run (thesis §6.7): a unicycle explores an unknown maze by frontiers,
//! an A* planner re-plans the way home every `T` seconds through Algorithm 2, and the homing
//! filter (ES-CBF or the threshold baseline (6.76)) decides when and how it goes back.
//!
//! Each return ends at the station with a battery swap; the run records every energy on
//! arrival (`EOA = E_nom − E`), the area the lidar has seen, and what the filter did.

use super::explore::{ExplorerConfig, FrontierExplorer, Knowledge, Lidar};
use super::maze::Maze;
use super::planner::HomingPlanner;
use homeward_common::cbf::ChargingStation;
use homeward_common::homing::{
    Admission, Homing, HomingError, HomingInput, HomingParams, HomingSettings, HomingStep,
    ReturnPolicy, RobotModel,
};
use homeward_common::path::TurningReserve;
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
    /// s, a sortie that has not come home by then is cut off and counted as a violation.
    pub sortie_timeout: f64,
    /// s, the battery swap at the station.
    pub t_ch: f64,
    /// J, `E_nom` (thesis §6.7: 12 kJ).
    pub e_nom: f64,
    /// m/s, `v_r`.
    pub v_r: f64,
    /// m/s, the speed limit `u_max`.
    pub u_max: f64,
    /// m, charging radius `δ`.
    pub station_radius: f64,
    /// m, tracking distance `d`.
    pub tracking: f64,
    /// s, the planner's period `T`.
    pub replan_period: f64,
    /// m, obstacle clearance of the homing planner: the robot may trail the path by
    /// `tracking + lag_slack`, and its wheel centre sits `ℓ` behind the handle point.
    pub clearance: f64,
    /// s, lidar period.
    pub scan_period: f64,
    pub lidar: Lidar,
    pub explorer: ExplorerConfig,
    pub power: UnicyclePower,
    pub drive: HandleMap,
    /// What the energy row is fed as the current power `P`.
    pub power_feed: PowerFeed,
    /// The filter's settings. `e_nom`, `v_r`, `tracking` and the robot model come from the
    /// fields above, the policy from the run's method.
    pub homing: HomingSettings,
}

impl Default for ExplorationConfig {
    fn default() -> Self {
        Self {
            dt: 0.1,
            sorties: 2,
            sortie_timeout: 3600.0,
            t_ch: 10.0,
            e_nom: 12_000.0,
            v_r: 0.5,
            u_max: 1.0,
            station_radius: 1.0,
            tracking: 0.5,
            replan_period: 2.0,
            clearance: 0.6,
            scan_period: 0.2,
            lidar: Lidar::default(),
            explorer: ExplorerConfig::default(),
            power: UnicyclePower::default(),
            drive: HandleMap::default(),
            power_feed: PowerFeed::Measured,
            homing: HomingSettings::default(),
        }
    }
}

impl ExplorationConfig {
    /// The filter parameters for a maze whose station is at `station`.
    pub fn homing_params(&self, station: Vec2) -> HomingParams {
        HomingParams {
            settings: HomingSettings {
                e_nom: self.e_nom,
                v_r: self.v_r,
                tracking: self.tracking,
                robot: RobotModel::Unicycle {
                    power: self.power,
                    reserve: TurningReserve {
                        handle: self.drive.handle,
                        ..TurningReserve::default()
                    },
                },
                ..self.homing
            },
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
    #[error("`{field}` = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
}

/// Run `method` in `maze` with `seed`.
pub fn run(
    config: &ExplorationConfig,
    maze: &Maze,
    method: Method,
    seed: u64,
) -> Result<ExplorationRun, ExplorationError> {
    check_periods(config)?;
    let mut params = config.homing_params(maze.station);
    params.settings.policy = method.policy();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_f00d);
    let handle = config.drive.handle;
    let mut pose = Pose {
        centre: maze.start,
        heading: rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
    };
    let mut homing = Homing::new(params, pose.handle_point(handle))?;
    let mut knowledge = Knowledge::new(&maze.grid);
    knowledge.mark_free_disc(maze.start, 1.5);
    knowledge.mark_free_disc(maze.station, 1.5);
    let mut explorer = FrontierExplorer::new(config.explorer, seed);
    let planner = HomingPlanner {
        clearance: config.clearance,
    };

    let mut out = ExplorationRun::new(config, maze, method, seed);
    let dt = config.dt;
    let (mut t, mut energy, mut power) = (0.0, 0.0, config.power.power(0.0, 0.0));
    let (mut next_scan, mut next_plan, mut sortie_start) = (0.0, 0.0, 0.0);
    let mut sortie = 0;
    while sortie < config.sorties {
        let x = pose.handle_point(handle);
        if t >= next_scan {
            config
                .lidar
                .scan(&maze.grid, pose.centre, pose.heading, &mut knowledge);
            next_scan = t + config.scan_period;
        }
        let nominal = explorer.nominal(t, x, &knowledge);
        if t >= next_plan {
            next_plan = t + config.replan_period;
            let nominal_power = config.power.linear().power(nominal.norm());
            if !offer_plan(
                &planner,
                &knowledge,
                &mut homing,
                maze.station,
                x,
                (energy, nominal_power),
            ) {
                out.plan_failures += 1;
            }
        }
        let step = homing.step(
            &HomingInput {
                position: x,
                energy,
                power,
                nominal,
            },
            dt,
        );
        out.min_h_e = out.min_h_e.min(step.h_e);
        let (v, w) = config
            .drive
            .inputs(pose.heading, Vec2::new(step.u[0], step.u[1]));
        let true_power = config.power.power(v, w);
        energy += true_power * dt;
        power = fed_power(config, &step, true_power);
        pose.advance(v, w, dt);
        t += dt;
        out.steps += 1;
        if maze.grid.occupied_at(pose.centre) {
            out.wall_contacts += 1;
        }
        if t - sortie_start > config.sortie_timeout {
            // Stranded: the run ends here, its return counted as a violation.
            out.eoa.push(config.e_nom - energy);
            out.violated = true;
            out.timeouts += 1;
            break;
        }
        if homing.arrived(pose.handle_point(handle)) && step.returning {
            let eoa = config.e_nom - energy;
            out.eoa.push(eoa);
            out.violated |= eoa < 0.0;
            sortie += 1;
            // The swap: the robot waits at the station, then starts over with a full budget.
            t += config.t_ch;
            energy = 0.0;
            power = config.power.power(0.0, 0.0);
            sortie_start = t;
            homing.reset(pose.handle_point(handle));
            next_plan = t;
        }
    }
    let c = homing.counters();
    out.admitted = c.admitted;
    out.sequential = c.sequential;
    out.frozen_refusals = c.frozen_refusals;
    out.fallbacks = c.fallbacks;
    out.area = knowledge.area_covered();
    out.time = t;
    Ok(out)
}

/// The run's periods are positive.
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
        Admission::Admitted | Admission::Sequential { .. } | Admission::Frozen => true,
    }
}

/// W, the power the energy row sees next step ([`PowerFeed`]).
fn fed_power(config: &ExplorationConfig, step: &HomingStep, true_power: f64) -> f64 {
    match config.power_feed {
        PowerFeed::Measured => true_power,
        PowerFeed::Model => config.power.linear().power(step.u[0].hypot(step.u[1])) + step.reserve,
    }
}

fn check_periods(config: &ExplorationConfig) -> Result<(), ExplorationError> {
    for (field, value) in [
        ("dt", config.dt),
        ("scan_period", config.scan_period),
        ("replan_period", config.replan_period),
        ("sortie_timeout", config.sortie_timeout),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(ExplorationError::Invalid {
                field,
                value,
                reason: "must be positive",
            });
        }
    }
    Ok(())
}

impl ExplorationRun {
    /// A run of `method` in `maze` with `seed`, before its first step.
    fn new(config: &ExplorationConfig, maze: &Maze, method: Method, seed: u64) -> Self {
        Self {
            maze: maze.name.clone(),
            seed,
            method,
            v_r: config.v_r,
            eoa: Vec::with_capacity(config.sorties as usize),
            violated: false,
            timeouts: 0,
            area: 0.0,
            time: 0.0,
            min_h_e: f64::INFINITY,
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
