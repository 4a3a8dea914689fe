//! `homeward-sim demo`: a whole fleet on this machine — one station service, N agents and N
//! simulated robots (`homeward-sim robot`, each speaking its agent's robot I/O keys like a robot
//! stack) over real Zenoh on 127.0.0.1 — with a live table, stopped after every robot has
//! charged `--cycles` times (or on SIGINT/SIGTERM), and a report.
//!
//! # Topology
//! Every process is a Zenoh peer listening on its own `tcp/127.0.0.1:<port>`, multicast
//! scouting off, gossip scouting on; every one connects to the station's port as its seed and
//! gossip completes the mesh. Ports are picked free at start (`listen/exit_on_failure:false`
//! covers the small race).
//!
//! # Clock
//! All processes get the same `--epoch` (now) and `--speedup` (default 25), so that they share
//! the scaled fleet clock `t = speedup × (wall − epoch)` (docs/architecture.md). At 25× one charging cycle
//! of the Table 5.2 scenario (`T_a,full + T_ch ≈ 745 s`) lasts about 30 s of wall time. The
//! agents step every 0.2 fleet seconds (the simulator's accuracy degrades quickly above that:
//! with 1 s steps its own separation errors reach −16 s) and gossip every fleet second.
//!
//! # Outputs (`--out DIR`, default `runs/demo`)
//! `report.json` (the simulator's summary fields, [`ScenarioSummary`], flattened, plus a
//! `demo` section), `sample_run.svg` and `separation_errors.svg` (the simulator's plots,
//! [`crate::plots`]), `station-events.log` (the station's durable log: the separations and
//! overlaps of the report come from it), `config/*.toml` (every process's configuration) and
//! `logs/*.log` (every process's output).
//!
//! # Children
//! Every child runs in its own process group (a terminal's Ctrl-C reaches only the demo, which
//! then stops them in order) and is SIGKILLed and reaped when the demo's [`Procs`] guard is
//! dropped — also on an error or a panic. The graceful stop sends SIGTERM, waits up to
//! [`STOP_BUDGET`], then SIGKILLs; a second signal during the stop kills at once.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{IsTerminal, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use clap::Args;
use homeward_agent::config::AgentConfig;
use homeward_common::battery::BatterySettings;
use homeward_common::ids::{FleetId, RobotId, StationId};
use homeward_common::keys;
use homeward_common::occupancy::{ErrorStats, OccupancyEvent, Separation};
use homeward_common::wire::{self, Discharge, Phase};
use homeward_sim::campaign::{write_json, ScenarioSummary, Timing};
use homeward_sim::fleet::Series;
use homeward_sim::robot::config::RobotConfig;
use homeward_sim::scenario::{Scenario, BUILT_IN};
use homeward_transport::clock::wall_unix_now;
use homeward_transport::{ClockSettings, ZenohMode, ZenohSettings};
use serde::{Deserialize, Serialize};
use tokio::signal::unix::{signal, Signal, SignalKind};
use zenoh::handlers::{FifoChannel, FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};

use crate::{EXIT_FAILURE, EXIT_USAGE};
use homeward_sim::plots;
use homeward_station::dashboard::DashboardSettings;
use homeward_station::eventlog;
use homeward_station::service::config::StationConfig;
use homeward_station::service::status::StationStatus;

/// Wall time the children get to exit after SIGTERM before they are SIGKILLed.
pub const STOP_BUDGET: Duration = Duration::from_secs(5);
/// Wall time the processes get to come up (liveliness tokens visible).
const STARTUP_BUDGET: Duration = Duration::from_secs(30);
/// Monitor tick: child checks, time-series samples, stop condition.
const TICK: Duration = Duration::from_millis(250);
/// The live table is redrawn every this many ticks (1 s); without a terminal, every 10 s.
const TABLE_TICKS: u32 = 4;
const PLAIN_TABLE_TICKS: u32 = 40;
/// The station's id in the demo.
const STATION_ID: &str = "dock";

/// Flags of `homeward-sim demo`. Every flag has a default: `homeward-sim demo` alone
/// runs the Table 5.2 fleet (7 robots) for 2 charging cycles.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Number of robots N (default: the scenario's; 7 for random_walk).
    #[arg(long)]
    pub robots: Option<usize>,
    /// A built-in scenario (coverage, random_walk, random_walk_obstacles, waypoint) or a
    /// scenario file (TOML, or JSON if it ends in .json; the fields of `simulate`'s scenarios).
    /// Default random_walk: Table 5.2 (k_e 0.00195, delta_t 105 s, T_ch 25 s, 7 robots).
    #[arg(long, value_name = "NAME|FILE", default_value = "random_walk")]
    pub scenario: String,
    /// Stop once every robot has charged K times (battery swaps).
    #[arg(long, value_name = "K", default_value_t = 2)]
    pub cycles: u32,
    /// Fleet-clock speed-up, fleet seconds per wall second (default 25: one Table 5.2 cycle,
    /// T_a,full + T_ch = 745 s, in about 30 s).
    #[arg(long, value_name = "X", default_value_t = 25.0)]
    pub speedup: f64,
    /// Output folder: report.json, plots, the station's event log, configs and process logs.
    #[arg(long, value_name = "DIR", default_value = "runs/demo")]
    pub out: PathBuf,
    /// The homeward-agent binary (default: next to this executable, else on PATH).
    #[arg(long, value_name = "PATH")]
    pub agent_bin: Option<PathBuf>,
    /// The homeward-station binary (default: next to this executable, else on PATH).
    #[arg(long, value_name = "PATH")]
    pub station_bin: Option<PathBuf>,
    /// Telemetry rate of every simulated robot, Hz wall: each sample is one agent step (and
    /// the agents' watchdog rate). Default: a step every 0.2 fleet seconds, i.e. 5 × speed-up,
    /// within [10, 200].
    #[arg(long, value_name = "HZ")]
    pub control_rate: Option<f64>,
    /// Gossip (estimate) rate of every agent, Hz wall (default: an estimate every fleet
    /// second, i.e. the speed-up, within [5, 50]).
    #[arg(long, value_name = "HZ")]
    pub gossip_rate: Option<f64>,
    /// Fleet id.
    #[arg(long, default_value = "demo")]
    pub fleet: String,
    /// Seed of the robots' start positions and missions (robot k uses seed × 1000 + k).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Zenoh port of the station on 127.0.0.1, the fleet's seed (default: a free port).
    #[arg(long)]
    pub port: Option<u16>,
    /// Give up after this many wall seconds (default: (cycles + 2) cycles of the scenario
    /// at the speed-up, plus 30 s).
    #[arg(long, value_name = "SECONDS")]
    pub max_wall: Option<f64>,
    /// No live table: a progress line every 10 s.
    #[arg(long)]
    pub quiet: bool,
    /// Run even if the scenario's delta_t exceeds delta_t,cr (to watch the infeasible case).
    #[arg(long)]
    pub allow_infeasible: bool,
    /// Where the station serves the operators' dashboard (default: a free port on 127.0.0.1).
    #[arg(long, value_name = "IP:PORT", conflicts_with = "no_dashboard")]
    pub dashboard: Option<String>,
    /// No dashboard.
    #[arg(long)]
    pub no_dashboard: bool,
    /// Record every estimate, status and event of the run to this MCAP file.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
}

// ---------------------------------------------------------------------------------------------
// The plan: everything decided before a process starts.

/// One robot to start: its agent and its simulated robot.
#[derive(Debug, Clone)]
struct RobotPlan {
    id: RobotId,
    initial_v_m: f64,
    config: AgentConfig,
    robot: RobotConfig,
}

/// The resolved demo.
#[derive(Debug, Clone)]
struct Plan {
    scenario: Scenario,
    fleet: FleetId,
    station: StationId,
    station_config: StationConfig,
    robots: Vec<RobotPlan>,
    agent_bin: PathBuf,
    station_bin: PathBuf,
    sim_bin: PathBuf,
    out: PathBuf,
    cycles: u32,
    speedup: f64,
    epoch: f64,
    control_rate: f64,
    gossip_rate: f64,
    station_port: u16,
    /// Where the station serves its dashboard.
    dashboard: Option<String>,
    max_wall: Duration,
    delta_t_cr: f64,
    tolerance: Tolerance,
    notes: Vec<String>,
}

/// The separation tolerance of the distributed fleet, fleet seconds.
///
/// `tol = 2 (T_g + T_c)`, with `T_g = speedup / gossip_rate` the fleet time between two
/// estimates of a robot and `T_c = speedup / control_rate` the fleet time of one control step:
/// * measurement: the station dates an arrival by the first estimate it receives from inside
///   the region; the plant crossed the edge up to one control step before the step that saw it
///   and the estimate leaves up to one gossip period after that step, so each arrival is dated
///   late by `[0, T_g + T_c)` and a difference of two arrivals is off by less than `T_g + T_c`;
/// * coordination: a peer's `T_a` is aged exactly on use, but whatever the peer did with its
///   `η` since its last estimate (at most `T_g` old, used at the next control step) is unseen,
///   which shifts the arrival it is spaced from by at most another `T_g + T_c`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Tolerance {
    /// s (fleet), the gossip period `T_g`.
    pub gossip_period: f64,
    /// s (fleet), the control period `T_c`.
    pub control_period: f64,
    /// s (fleet), `2 (T_g + T_c)`.
    pub tol: f64,
}

impl Tolerance {
    /// `tol` for a clock speed-up and the agents' gossip and control rates (Hz wall).
    pub fn new(speedup: f64, gossip_rate_hz: f64, control_rate_hz: f64) -> Self {
        let gossip_period = speedup / gossip_rate_hz;
        let control_period = speedup / control_rate_hz;
        Self {
            gossip_period,
            control_period,
            tol: 2.0 * (gossip_period + control_period),
        }
    }
}

fn load_scenario(spec: &str) -> anyhow::Result<Scenario> {
    if BUILT_IN.contains(&spec) {
        return Scenario::built_in(spec).map_err(anyhow::Error::from);
    }
    let path = Path::new(spec);
    if !path.is_file() {
        bail!(
            "`{spec}` is neither a built-in scenario ({}) nor a file",
            BUILT_IN.join(", ")
        );
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("reading `{spec}`"))?;
    let mut s: Scenario = if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).with_context(|| format!("`{spec}`"))?
    } else {
        toml::from_str(&text).with_context(|| format!("`{spec}`"))?
    };
    if s.name == Scenario::default().name {
        if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
            s.name = stem.to_string();
        }
    }
    Ok(s)
}

/// What a simulated robot of the demo is made of.
struct RobotSpec<'a> {
    scenario: &'a Scenario,
    fleet: &'a FleetId,
    id: &'a RobotId,
    clock: ClockSettings,
    rate_hz: f64,
    seed: u64,
    /// The true battery when it differs from the agents' model.
    truth: Option<BatterySettings>,
    /// Its agent's port: the robot joins the mesh there.
    agent_port: u16,
}

/// The simulated robot of one agent: the scenario's plant and mission, on the agent's port.
fn robot_config(r: RobotSpec<'_>) -> RobotConfig {
    let s = r.scenario;
    RobotConfig {
        fleet: r.fleet.clone(),
        robot: r.id.clone(),
        clock: r.clock,
        rate_hz: r.rate_hz,
        status_rate_hz: 2.0,
        seed: Some(r.seed),
        battery: r.truth.unwrap_or(BatterySettings {
            v0: s.battery.v0,
            k_b: s.battery.k_b,
            k_e: s.battery.k_e,
        }),
        noise_std: s.truth.noise_std,
        kinematics: s.body.kinematics,
        u_max: s.agent.u_max,
        arena: s.arena,
        mission: s.mission.clone(),
        station: s.station,
        zenoh: ZenohSettings {
            mode: ZenohMode::Peer,
            listen: vec!["tcp/127.0.0.1:0".to_owned()],
            connect: vec![endpoint(r.agent_port)],
            ..ZenohSettings::default()
        },
        ..RobotConfig::default()
    }
}

/// The binary `name`: `explicit` (its flag `flag`), else next to this executable (or one level
/// up, for test executables in `target/<profile>/deps`), else on `PATH`.
fn find_bin(name: &str, flag: &str, explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    if let Some(p) = explicit {
        if p.is_file() {
            return Ok(p.to_path_buf());
        }
        bail!("{flag} `{}`: no such file", p.display());
    }
    let exe = std::env::current_exe().context("locating this executable")?;
    let mut candidates = Vec::new();
    if let Some(dir) = exe.parent() {
        candidates.push(dir.join(name));
        if let Some(up) = dir.parent() {
            candidates.push(up.join(name));
        }
    }
    if let Some(path) = std::env::var_os("PATH") {
        candidates.extend(std::env::split_paths(&path).map(|d| d.join(name)));
    }
    candidates.into_iter().find(|c| c.is_file()).ok_or_else(|| {
        anyhow!(
            "{name} was found neither next to `{}` nor on PATH: build the workspace              (`cargo build --release`) or pass {flag} PATH",
            exe.display()
        )
    })
}

/// A free TCP port on 127.0.0.1 (bound, read, released).
fn free_port() -> anyhow::Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("binding 127.0.0.1:0")?;
    Ok(l.local_addr().context("reading the bound port")?.port())
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// V, the initial `V_m` of every robot: the scenario's (Remark 4: distinct, the schedule or
/// the spread of `initial_v_m`), moved strictly inside the agent's admissible open interval
/// `(V_lb + margin, v_m_max)`.
fn initial_v_ms(s: &Scenario) -> anyhow::Result<Vec<f64>> {
    let p = s.agent_params()?;
    let (lo, hi) = (p.v_m_floor(), p.v_m_max);
    let inset = 1e-4 * (hi - lo);
    let v = s.initial_v_ms()?;
    Ok(v.into_iter()
        .map(|v| v.clamp(lo + inset, hi - inset))
        .collect())
}

impl Plan {
    fn new(args: &DemoArgs) -> anyhow::Result<Self> {
        let mut scenario = load_scenario(&args.scenario)?;
        if let Some(n) = args.robots {
            scenario.robots = n;
        }
        if args.cycles == 0 {
            bail!("--cycles must be at least 1");
        }
        scenario.cycles = args.cycles;
        scenario
            .validate()
            .with_context(|| format!("scenario `{}`", scenario.name))?;
        if !(args.speedup.is_finite() && args.speedup > 0.0 && args.speedup <= 1000.0) {
            bail!("--speedup must be in (0, 1000], got {}", args.speedup);
        }
        let speedup = args.speedup;
        let control_rate = args
            .control_rate
            .unwrap_or((5.0 * speedup).clamp(10.0, 200.0));
        let gossip_rate = args.gossip_rate.unwrap_or(speedup.clamp(5.0, 50.0));
        for (flag, v) in [
            ("--control-rate", control_rate),
            ("--gossip-rate", gossip_rate),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 200.0) {
                bail!("{flag} must be in (0, 200] Hz, got {v}");
            }
        }
        let capacity = scenario.capacity()?;
        let verdict = scenario.capacity_verdict()?;
        for v in &verdict.violations {
            eprintln!(
                "{}: scenario `{}` with {} robots is INFEASIBLE: {v}",
                if args.allow_infeasible {
                    "warning (--allow-infeasible)"
                } else {
                    "refused"
                },
                scenario.name,
                scenario.robots
            );
        }
        if !verdict.is_feasible() && !args.allow_infeasible {
            bail!(
                "delta_t = {} s is above what {} robots can keep (delta_t,cr = {:.1} s): use \
                 fewer robots, a scenario with a smaller delta_t, or --allow-infeasible",
                scenario.delta_t,
                scenario.robots,
                capacity.delta_t_cr()
            );
        }
        let fleet = FleetId::new(args.fleet.as_str()).context("--fleet")?;
        let station = StationId::new(STATION_ID)?;
        let agent_bin = find_bin("homeward-agent", "--agent-bin", args.agent_bin.as_deref())?;
        let station_bin = find_bin(
            "homeward-station",
            "--station-bin",
            args.station_bin.as_deref(),
        )?;
        let sim_bin = std::env::current_exe().context("locating homeward-sim")?;
        let station_port = match args.port {
            Some(p) => p,
            None => free_port()?,
        };
        let dashboard = match (&args.dashboard, args.no_dashboard) {
            (_, true) => None,
            (Some(a), false) => Some(a.clone()),
            (None, false) => Some(format!("127.0.0.1:{}", free_port()?)),
        };
        let epoch = wall_unix_now();
        let clock = ClockSettings { speedup, epoch };
        let gossip_period = speedup / gossip_rate;
        let cycle_s = capacity.t_a_full() + capacity.t_ch();
        let max_wall = args.max_wall.unwrap_or(
            f64::from(args.cycles + 2) * cycle_s / speedup + STARTUP_BUDGET.as_secs_f64(),
        );
        if !(max_wall.is_finite() && max_wall > 0.0) {
            bail!("--max-wall must be positive, got {max_wall}");
        }
        let mut notes = Vec::new();
        if scenario.obstacles.count > 0 {
            notes.push(format!(
                "the scenario's {} obstacles are not simulated: the simulated robots have none",
                scenario.obstacles.count
            ));
        }
        if scenario.mission.collision.enabled {
            notes.push(
                "inter-robot collision avoidance of the mission is inactive: each simulated \
                 robot's mission sees only its own robot"
                    .to_owned(),
            );
        }
        notes.push(format!(
            "gossip delay and loss come from Zenoh, not from the scenario's `gossip` section; \
             control step {:.3} s fleet (scenario dt {} s)",
            speedup / control_rate,
            scenario.dt
        ));

        let station_config = StationConfig {
            fleet: fleet.as_str().to_owned(),
            station: station.as_str().to_owned(),
            position: scenario.station.center,
            radius: scenario.station.radius,
            t_ch: scenario.station.t_ch,
            delta_t: scenario.delta_t,
            // Forget a silent robot only after 10 missed estimates.
            stale_after: (10.0 * gossip_period).max(10.0),
            status_rate_hz: 2.0,
            log_path: Some(args.out.join("station-events.log")),
            capacity_discharge: Some(Discharge {
                v0: scenario.battery.v0,
                k_b: scenario.battery.k_b,
                k_e: scenario.battery.k_e,
                v_lb: scenario.battery.v_lb,
            }),
            zenoh: ZenohSettings {
                mode: ZenohMode::Peer,
                listen: vec![endpoint(station_port)],
                overrides: vec!["listen/exit_on_failure:false".to_owned()],
                ..ZenohSettings::default()
            },
            clock,
            dashboard: DashboardSettings {
                listen: dashboard.clone(),
                record: args.record.clone(),
                ..DashboardSettings::default()
            },
            ..StationConfig::default()
        };

        let n = scenario.robots;
        let ids = (1..=n)
            .map(|k| RobotId::new(format!("r{k}")).map_err(anyhow::Error::from))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let v_ms = initial_v_ms(&scenario)?;
        let truth = scenario.truth()?;
        let mismatch = scenario.truth.k_e_mismatch != 0.0 || scenario.truth.k_b_mismatch != 0.0;
        let mut robots = Vec::with_capacity(n);
        for (k, (id, v_m)) in ids.iter().zip(&v_ms).enumerate() {
            let mut c = AgentConfig {
                fleet: fleet.clone(),
                robot: id.clone(),
                clock,
                ..AgentConfig::default()
            };
            c.control.rate_hz = control_rate;
            // The expiry is wall time: at the speed-up, 0.1 s lets a robot whose agent stopped
            // drive 2.5 fleet s (×25) on its last command, not 12.5.
            c.control.command_ttl_s = 0.1;
            c.gossip.rate_hz = gossip_rate;
            c.status.rate_hz = 2.0;
            c.peers.members = ids.clone();
            let (b, a) = (scenario.battery, scenario.agent);
            c.model.battery = BatterySettings {
                v0: b.v0,
                k_b: b.k_b,
                k_e: b.k_e,
            };
            c.model.v_lb = b.v_lb;
            c.model.v_lb_margin = a.v_lb_margin;
            c.model.v_m_max = a.v_m_max;
            c.model.delta_t = scenario.delta_t;
            c.model.v_r = a.v_r;
            c.model.u_max = Some(a.u_max);
            c.model.gains = a.gains;
            c.model.tie_floor = a.tie_floor;
            c.model.charged_tolerance = a.charged_tolerance;
            c.model.initial_v_m = Some(*v_m);
            c.model.fleet_index = k;
            c.model.fleet_size = n;
            c.station.center = scenario.station.center;
            c.station.radius = scenario.station.radius;
            c.station.t_ch = scenario.station.t_ch;
            let agent_port = free_port()?;
            c.zenoh = ZenohSettings {
                mode: ZenohMode::Peer,
                listen: vec![endpoint(agent_port)],
                connect: vec![endpoint(station_port)],
                overrides: vec!["listen/exit_on_failure:false".to_owned()],
                ..ZenohSettings::default()
            };
            let robot = robot_config(RobotSpec {
                scenario: &scenario,
                fleet: &fleet,
                id,
                clock,
                rate_hz: control_rate,
                seed: args.seed.wrapping_mul(1000).wrapping_add(k as u64),
                truth: mismatch.then(|| BatterySettings::from(truth)),
                agent_port,
            });
            robots.push(RobotPlan {
                id: id.clone(),
                initial_v_m: *v_m,
                config: c,
                robot,
            });
        }
        Ok(Self {
            delta_t_cr: capacity.delta_t_cr(),
            tolerance: Tolerance::new(speedup, gossip_rate, control_rate),
            scenario,
            fleet,
            station,
            station_config,
            robots,
            agent_bin,
            station_bin,
            sim_bin,
            out: args.out.clone(),
            cycles: args.cycles,
            speedup,
            epoch,
            control_rate,
            gossip_rate,
            station_port,
            dashboard,
            max_wall: Duration::from_secs_f64(max_wall),
            notes,
        })
    }

    fn write_configs(&self) -> anyhow::Result<(PathBuf, Vec<(PathBuf, PathBuf)>)> {
        let dir = self.out.join("config");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let write = |name: String, text: String| -> anyhow::Result<PathBuf> {
            let path = dir.join(name);
            std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
            Ok(path)
        };
        let station = write(
            "station.toml".to_owned(),
            toml::to_string_pretty(&self.station_config).context("encoding the station config")?,
        )?;
        let agents = self
            .robots
            .iter()
            .map(|r| {
                let agent = toml::to_string_pretty(&r.config)
                    .with_context(|| format!("encoding the agent config of {}", r.id))?;
                let robot = toml::to_string_pretty(&r.robot)
                    .with_context(|| format!("encoding the robot config of {}", r.id))?;
                Ok((
                    write(format!("{}.toml", r.id), agent)?,
                    write(format!("{}.robot.toml", r.id), robot)?,
                ))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok((station, agents))
    }
}

// ---------------------------------------------------------------------------------------------
// Child processes.

/// One child process.
struct Proc {
    name: String,
    child: Option<Child>,
    log: PathBuf,
    status: Option<ExitStatus>,
    /// The demo asked it to stop (an exit is expected).
    stopping: bool,
}

/// Every child of the demo; SIGKILLed and reaped on drop (errors and panics included).
#[derive(Default)]
struct Procs {
    procs: Vec<Proc>,
}

impl Procs {
    fn spawn(
        &mut self,
        name: &str,
        program: &Path,
        args: &[&str],
        log: PathBuf,
    ) -> anyhow::Result<()> {
        let out = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let err = out.try_clone().context("duplicating the log file handle")?;
        let child = Command::new(program)
            .args(args)
            .env_remove("RUST_LOG")
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            // Its own process group: a terminal's Ctrl-C reaches the demo only, which stops
            // the children in order.
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting {name} (`{}`)", program.display()))?;
        self.procs.push(Proc {
            name: name.to_owned(),
            child: Some(child),
            log,
            status: None,
            stopping: false,
        });
        Ok(())
    }

    /// Reaps children that exited; returns those that exited unexpectedly.
    fn reap(&mut self) -> Vec<(String, ExitStatus)> {
        let mut gone = Vec::new();
        for p in &mut self.procs {
            let Some(c) = p.child.as_mut() else { continue };
            if let Ok(Some(status)) = c.try_wait() {
                p.status = Some(status);
                p.child = None;
                if !p.stopping {
                    gone.push((p.name.clone(), status));
                }
            }
        }
        gone
    }

    fn running(&self) -> usize {
        self.procs.iter().filter(|p| p.child.is_some()).count()
    }

    /// SIGTERM to every running child (`kill -TERM`: std has no safe signal call).
    fn terminate(&mut self) {
        for p in &mut self.procs {
            if let Some(c) = &p.child {
                p.stopping = true;
                let _ = Command::new("kill")
                    .arg("-TERM")
                    .arg(c.id().to_string())
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .status();
            }
        }
    }

    /// SIGKILL and reap every running child.
    fn kill_all(&mut self) {
        for p in &mut self.procs {
            if let Some(mut c) = p.child.take() {
                p.stopping = true;
                let _ = c.kill();
                if let Ok(s) = c.wait() {
                    p.status = Some(s);
                }
            }
        }
    }

    fn log_tail(&self, name: &str, lines: usize) -> String {
        let Some(p) = self.procs.iter().find(|p| p.name == name) else {
            return String::new();
        };
        let text = std::fs::read_to_string(&p.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }

    fn exit_codes(&self) -> BTreeMap<String, Option<i32>> {
        self.procs
            .iter()
            .map(|p| (p.name.clone(), p.status.and_then(|s| s.code())))
            .collect()
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        self.kill_all();
    }
}

// ---------------------------------------------------------------------------------------------
// What the monitor reads: the agents' JSON status (a partial view: unknown fields ignored, as
// any dashboard would read it), estimates, the station's status and events.

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct AgentStatusView {
    robot: String,
    state: Option<StateView>,
    diagnostics: Option<DiagnosticsView>,
    control: ControlView,
    peers: PeersView,
    rejected: BTreeMap<String, BTreeMap<String, u64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct StateView {
    charges: Option<u64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct DiagnosticsView {
    h_c: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct ControlView {
    steps: u64,
    fallbacks: u64,
    relaxations: BTreeMap<String, u64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct PeersView {
    in_view: usize,
}

/// What the monitor knows of one robot.
#[derive(Debug, Clone)]
struct RobotLive {
    alive: bool,
    /// From the last estimate.
    stamp: Option<f64>,
    position: [f64; 2],
    voltage: f64,
    v_m: f64,
    t_a: f64,
    phase: Option<Phase>,
    estimates: u64,
    /// V, least `V − V_lb` over every estimate.
    min_margin: f64,
    /// From the last status.
    charges: u64,
    h_c: Option<f64>,
    steps: u64,
    fallbacks: u64,
    relaxations: u64,
    peers_in_view: usize,
    rejected: u64,
}

impl Default for RobotLive {
    fn default() -> Self {
        Self {
            alive: false,
            stamp: None,
            position: [f64::NAN; 2],
            voltage: f64::NAN,
            v_m: f64::NAN,
            t_a: f64::NAN,
            phase: None,
            estimates: 0,
            min_margin: f64::INFINITY,
            charges: 0,
            h_c: None,
            steps: 0,
            fallbacks: 0,
            relaxations: 0,
            peers_in_view: 0,
            rejected: 0,
        }
    }
}

/// The monitor's state.
struct Monitor {
    fleet: FleetId,
    v_lb: f64,
    radius: f64,
    center: [f64; 2],
    robots: BTreeMap<RobotId, RobotLive>,
    order: Vec<RobotId>,
    station_alive: bool,
    station: Option<StationStatus>,
    events: Vec<OccupancyEvent>,
    series: Series,
    min_robot_distance: f64,
    bad_messages: u64,
}

impl Monitor {
    fn new(plan: &Plan) -> Self {
        let n = plan.robots.len();
        Self {
            fleet: plan.fleet.clone(),
            v_lb: plan.scenario.battery.v_lb,
            radius: plan.scenario.station.radius,
            center: plan.scenario.station.center,
            robots: plan
                .robots
                .iter()
                .map(|r| (r.id.clone(), RobotLive::default()))
                .collect(),
            order: plan.robots.iter().map(|r| r.id.clone()).collect(),
            station_alive: false,
            station: None,
            events: Vec::new(),
            series: Series {
                time: Vec::new(),
                voltage: vec![Vec::new(); n],
                v_m: vec![Vec::new(); n],
                distance: vec![Vec::new(); n],
                min_h_c: Vec::new(),
                v_lb: plan.scenario.battery.v_lb,
            },
            min_robot_distance: f64::INFINITY,
            bad_messages: 0,
        }
    }

    fn distance(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.center[0]).hypot(p[1] - self.center[1])
    }

    fn on_estimate(&mut self, s: &Sample) {
        let Some(robot) = keys::parse_robot_from_estimate_key(&self.fleet, s.key_expr().as_str())
        else {
            self.bad_messages += 1;
            return;
        };
        let Ok(e) = wire::decode(&s.payload().to_bytes()) else {
            self.bad_messages += 1;
            return;
        };
        let v_lb = self.v_lb;
        let Some(r) = self.robots.get_mut(&robot) else {
            self.bad_messages += 1;
            return;
        };
        if e.robot != robot || r.stamp.is_some_and(|t| e.stamp < t) {
            return;
        }
        r.stamp = Some(e.stamp);
        r.position = e.position;
        r.voltage = e.voltage;
        r.v_m = e.v_m;
        r.t_a = e.t_a;
        r.phase = Some(e.phase);
        r.estimates += 1;
        r.min_margin = r.min_margin.min(e.voltage - v_lb);
    }

    fn on_agent_status(&mut self, s: &Sample) {
        let Some(robot) =
            keys::parse_robot_from_agent_status_key(&self.fleet, s.key_expr().as_str())
        else {
            self.bad_messages += 1;
            return;
        };
        let Ok(v) = serde_json::from_slice::<AgentStatusView>(&s.payload().to_bytes()) else {
            self.bad_messages += 1;
            return;
        };
        let Some(r) = self.robots.get_mut(&robot) else {
            return;
        };
        if v.robot != robot.as_str() {
            return;
        }
        if let Some(c) = v.state.as_ref().and_then(|s| s.charges) {
            r.charges = c;
        }
        r.h_c = v.diagnostics.and_then(|d| d.h_c);
        r.steps = v.control.steps;
        r.fallbacks = v.control.fallbacks;
        r.relaxations = v
            .control
            .relaxations
            .iter()
            .filter(|(k, _)| k.as_str() != "none")
            .map(|(_, n)| n)
            .sum();
        r.peers_in_view = v.peers.in_view;
        r.rejected = v.rejected.values().flat_map(|m| m.values()).sum();
    }

    fn on_station_status(&mut self, s: &Sample) {
        match serde_json::from_slice::<StationStatus>(&s.payload().to_bytes()) {
            Ok(st) => self.station = Some(st),
            Err(_) => self.bad_messages += 1,
        }
    }

    fn on_event(&mut self, s: &Sample) {
        let text = String::from_utf8_lossy(&s.payload().to_bytes()).into_owned();
        match eventlog::decode_line(text.trim_end()) {
            Ok(rec) => self.events.push(rec.event),
            Err(_) => self.bad_messages += 1,
        }
    }

    fn on_liveliness(&mut self, s: &Sample) {
        let key = s.key_expr().as_str();
        let up = s.kind() == SampleKind::Put;
        if let Some(robot) = keys::parse_robot_from_alive_key(&self.fleet, key) {
            if let Some(r) = self.robots.get_mut(&robot) {
                r.alive = up;
            }
        } else if keys::parse_station_from_alive_key(&self.fleet, key).is_some() {
            self.station_alive = up;
        }
    }

    fn all_alive(&self) -> bool {
        self.station_alive && self.robots.values().all(|r| r.alive)
    }

    fn min_charges(&self) -> u64 {
        self.robots.values().map(|r| r.charges).min().unwrap_or(0)
    }

    /// One time-series sample at fleet time `t` (once every robot has been heard).
    fn record(&mut self, t: f64) {
        if self.robots.values().any(|r| r.stamp.is_none()) {
            return;
        }
        self.series.time.push(t);
        let mut min_h_c = f64::NAN;
        let mut outside = Vec::new();
        for (k, id) in self.order.iter().enumerate() {
            let Some(r) = self.robots.get(id) else {
                continue;
            };
            let d = self.distance(r.position);
            if let Some(v) = self.series.voltage.get_mut(k) {
                v.push(r.voltage);
            }
            if let Some(v) = self.series.v_m.get_mut(k) {
                v.push(r.v_m);
            }
            if let Some(v) = self.series.distance.get_mut(k) {
                v.push(d);
            }
            if d > self.radius {
                outside.push(r.position);
                if let Some(h) = r.h_c.filter(|h| h.is_finite()) {
                    min_h_c = if min_h_c.is_nan() { h } else { min_h_c.min(h) };
                }
            }
        }
        self.series.min_h_c.push(min_h_c);
        for (i, a) in outside.iter().enumerate() {
            for b in &outside[i + 1..] {
                let d = (a[0] - b[0]).hypot(a[1] - b[1]);
                self.min_robot_distance = self.min_robot_distance.min(d);
            }
        }
    }

    /// The robots ranked by predicted arrival instant `stamp + T_a` (1 = next to arrive),
    /// among those not charging.
    fn arrival_ranks(&self) -> BTreeMap<RobotId, usize> {
        let mut v: Vec<(&RobotId, f64)> = self
            .robots
            .iter()
            .filter(|(_, r)| r.phase != Some(Phase::Charging) && r.t_a.is_finite())
            .filter_map(|(id, r)| r.stamp.map(|t| (id, t + r.t_a)))
            .collect();
        v.sort_by(|a, b| a.1.total_cmp(&b.1));
        v.into_iter()
            .enumerate()
            .map(|(k, (id, _))| (id.clone(), k + 1))
            .collect()
    }

    fn table(&self, plan: &Plan, now: f64, wall: f64) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Homeward demo — fleet `{}`, {} robots, scenario `{}` (δ_t {} s, δ_t,cr {:.1} s, T_ch {} s)",
            plan.fleet,
            plan.robots.len(),
            plan.scenario.name,
            plan.scenario.delta_t,
            plan.delta_t_cr,
            plan.scenario.station.t_ch
        );
        let _ = writeln!(
            s,
            "fleet time {:>7.1} s (×{}), wall {:>5.1} s, charged {}/{} cycles; Ctrl-C stops and writes the report",
            now,
            plan.speedup,
            wall,
            self.min_charges(),
            plan.cycles
        );
        let _ = writeln!(
            s,
            "{:<6} {:<10} {:>7} {:>7} {:>8} {:>6} {:>6} {:>7} {:>5} {:>6}",
            "robot", "phase", "V", "V_m", "T_a", "D", "next", "charges", "peers", "h_c"
        );
        let ranks = self.arrival_ranks();
        for id in &self.order {
            let Some(r) = self.robots.get(id) else {
                continue;
            };
            let phase = match (r.alive, r.phase) {
                (false, _) => "down",
                (true, None) => "starting",
                (true, Some(Phase::Mission)) => "mission",
                (true, Some(Phase::Returning)) => "returning",
                (true, Some(Phase::Charging)) => "charging",
            };
            let aged_t_a = r.stamp.map_or(f64::NAN, |t| r.t_a - (now - t));
            let next = ranks
                .get(id)
                .map_or_else(|| "-".to_owned(), |k| k.to_string());
            let h_c = r.h_c.map_or_else(|| "-".to_owned(), |h| format!("{h:.3}"));
            let _ = writeln!(
                s,
                "{:<6} {:<10} {:>7.4} {:>7.4} {:>8.1} {:>6.2} {:>6} {:>7} {:>5} {:>6}",
                id.as_str(),
                phase,
                r.voltage,
                r.v_m,
                aged_t_a,
                self.distance(r.position),
                next,
                r.charges,
                r.peers_in_view,
                h_c
            );
        }
        match &self.station {
            Some(st) => {
                let inside: Vec<String> = st
                    .inside
                    .iter()
                    .map(|i| format!("{} ({:.0} s)", i.robot, i.time_inside))
                    .collect();
                let _ = writeln!(
                    s,
                    "station `{}`{}: occupancy {} [{}], arrivals {}, overlaps {}, queueing {}, capacity {}",
                    st.station,
                    if self.station_alive { "" } else { " (down)" },
                    st.occupancy,
                    inside.join(", "),
                    st.robots.iter().map(|r| r.cycles).sum::<u32>(),
                    st.overlaps,
                    st.queueing,
                    match st.capacity.feasible {
                        Some(true) => "feasible",
                        Some(false) => "INFEASIBLE",
                        None => "-",
                    }
                );
                let last: Vec<String> = st
                    .last_separations
                    .iter()
                    .rev()
                    .take(4)
                    .map(|x| {
                        format!(
                            "{}→{} {:.1} s ({:+.1})",
                            x.earlier, x.later, x.separation, x.error
                        )
                    })
                    .collect();
                let _ = writeln!(s, "last separations (newest first): {}", last.join(", "));
            }
            None => {
                let _ = writeln!(s, "station: no status yet");
            }
        }
        s
    }
}

// ---------------------------------------------------------------------------------------------
// The report.

/// `report.json`: the simulator's summary of one run ([`ScenarioSummary`], flattened) and the
/// demo's own figures.
#[derive(Debug, Serialize)]
pub struct Report {
    #[serde(flatten)]
    pub summary: ScenarioSummary,
    pub demo: DemoSection,
}

/// The `demo` section of `report.json`.
#[derive(Debug, Serialize)]
pub struct DemoSection {
    /// Why the run ended: `cycles`, `signal`, `timeout` or `child_exit`.
    pub stopped_by: String,
    /// Every robot charged `cycles_requested` times.
    pub completed: bool,
    pub cycles_requested: u32,
    /// s, wall time from the first process start to the stop.
    pub wall_seconds: f64,
    pub speedup: f64,
    /// s, Unix time at which the fleet clock read 0.
    pub epoch: f64,
    pub control_rate_hz: f64,
    pub gossip_rate_hz: f64,
    /// The separation tolerance of the distributed fleet and its terms (fleet s).
    pub tolerance: Tolerance,
    /// Steady separations (after each robot's first cycle) below `δ_t − tol`.
    pub separations_below_tol: usize,
    /// Every consecutive-arrival pair the station logged, first cycles included.
    pub separations: Vec<Separation>,
    /// Per robot.
    pub robots: Vec<RobotReport>,
    /// The station's last status counters (estimates accepted, rejections, events logged…).
    pub station_counters: Option<homeward_station::service::status::Counters>,
    /// Exit codes of every child (`null`: killed by a signal).
    pub exit_codes: BTreeMap<String, Option<i32>>,
    /// Every child was reaped before the report was written.
    pub children_reaped: bool,
    /// Feed messages the monitor could not decode.
    pub bad_messages: u64,
    /// What the distributed run does not reproduce of the scenario, and field notes.
    pub notes: Vec<String>,
}

/// One robot in `report.json`.
#[derive(Debug, Serialize)]
pub struct RobotReport {
    pub robot: String,
    /// V, the initial `V_m` it was started with (distinct per robot, Remark 4).
    pub initial_v_m: f64,
    /// Battery swaps completed (from its status).
    pub charges: u64,
    /// Arrivals the station logged.
    pub arrivals: u32,
    /// V, least `V − V_lb` over its estimates.
    pub min_voltage_margin: f64,
    pub control_steps: u64,
    pub fallbacks: u64,
    pub relaxations: u64,
    /// Messages its agent refused.
    pub rejected: u64,
}

/// Builds the report from the station's durable log and the monitor.
fn build_report(
    plan: &Plan,
    mon: &Monitor,
    stopped_by: &str,
    wall: f64,
    fleet_seconds: f64,
    procs: &Procs,
) -> anyhow::Result<Report> {
    let log_path = plan.out.join("station-events.log");
    let recovered = eventlog::read_log(&log_path)
        .with_context(|| format!("reading the station's log {}", log_path.display()))?;
    let events: Vec<OccupancyEvent> = if recovered.records.is_empty() {
        mon.events.clone()
    } else {
        recovered.records.into_iter().map(|r| r.event).collect()
    };
    let mut separations = Vec::new();
    let mut overlaps = 0u64;
    let mut queueing = 0u64;
    let mut arrivals: BTreeMap<String, u32> = BTreeMap::new();
    for e in &events {
        match e {
            OccupancyEvent::Arrival {
                robot, separation, ..
            } => {
                *arrivals.entry(robot.clone()).or_default() += 1;
                if let Some(s) = separation {
                    separations.push(s.clone());
                }
            }
            OccupancyEvent::Overlap { .. } => overlaps += 1,
            OccupancyEvent::Queueing { .. } => queueing += 1,
            OccupancyEvent::Departure { .. } => {}
        }
    }
    let delta_t = plan.scenario.delta_t;
    let errors: Vec<f64> = separations
        .iter()
        .filter(|s| !s.first_cycle)
        .map(|s| s.error)
        .collect();
    let min_err = errors.iter().copied().min_by(f64::total_cmp);
    let min_margin = mon
        .robots
        .values()
        .map(|r| r.min_margin)
        .fold(f64::INFINITY, f64::min);
    let min_charges = mon.min_charges();
    let completed = min_charges >= u64::from(plan.cycles);
    let robot_steps: u64 = mon.robots.values().map(|r| r.steps).sum();
    let summary = ScenarioSummary {
        scenario: plan.scenario.name.clone(),
        robots: plan.robots.len(),
        delta_t,
        delta_t_cr: plan.delta_t_cr,
        seeds: vec![plan.robots.first().and_then(|r| r.robot.seed).unwrap_or(0)],
        runs: 1,
        runs_completed: usize::from(completed),
        runs_with_voltage_violation: usize::from(min_margin < 0.0),
        min_voltage_margin: min_margin,
        min_separation_error: min_err,
        min_relative_separation_error: min_err.map(|e| e / delta_t),
        separations_below_tolerance: errors.iter().filter(|e| **e < -0.01 * delta_t).count(),
        separation_error_stats: ErrorStats::of(errors.iter().copied()),
        separation_errors: errors.clone(),
        late_pairs: 0,
        late_below_tolerance: 0,
        late_min_relative_error: None,
        station_overlaps: overlaps,
        queueing,
        fallbacks: mon.robots.values().map(|r| r.fallbacks).sum(),
        relaxations: mon.robots.values().map(|r| r.relaxations).sum(),
        mission_relaxed: 0,
        mission_fallbacks: 0,
        cycles: vec![u32::try_from(min_charges).unwrap_or(u32::MAX)],
        min_robot_distance: mon.min_robot_distance,
        robot_steps,
        simulated_seconds: fleet_seconds,
        timing: Timing {
            run_seconds: wall,
            robot_steps_per_second: if wall > 0.0 {
                robot_steps as f64 / wall
            } else {
                f64::NAN
            },
        },
    };
    let tol = plan.tolerance.tol;
    let mut notes = plan.notes.clone();
    notes.push(
        "mission_relaxed and mission_fallbacks are 0: the agents do not report their \
         mission's first QP; min_robot_distance is sampled every 0.25 s wall from the estimates"
            .to_owned(),
    );
    notes.push(
        "separations, overlaps and queueing come from the station's durable log \
         (station-events.log, measured by homeward_common::occupancy::ArrivalTracker); voltages \
         from the agents' estimates"
            .to_owned(),
    );
    Ok(Report {
        demo: DemoSection {
            stopped_by: stopped_by.to_owned(),
            completed,
            cycles_requested: plan.cycles,
            wall_seconds: wall,
            speedup: plan.speedup,
            epoch: plan.epoch,
            control_rate_hz: plan.control_rate,
            gossip_rate_hz: plan.gossip_rate,
            tolerance: plan.tolerance,
            separations_below_tol: errors.iter().filter(|e| **e < -tol).count(),
            separations,
            robots: plan
                .robots
                .iter()
                .map(|p| {
                    let r = mon.robots.get(&p.id).cloned().unwrap_or_default();
                    RobotReport {
                        robot: p.id.to_string(),
                        initial_v_m: p.initial_v_m,
                        charges: r.charges,
                        arrivals: arrivals.get(p.id.as_str()).copied().unwrap_or(0),
                        min_voltage_margin: r.min_margin,
                        control_steps: r.steps,
                        fallbacks: r.fallbacks,
                        relaxations: r.relaxations,
                        rejected: r.rejected,
                    }
                })
                .collect(),
            station_counters: mon.station.as_ref().map(|s| s.counters.clone()),
            exit_codes: procs.exit_codes(),
            children_reaped: procs.running() == 0,
            bad_messages: mon.bad_messages,
            notes,
        },
        summary,
    })
}

// ---------------------------------------------------------------------------------------------
// The run.

/// How the monitoring ended.
enum Stop {
    Cycles,
    Signal,
    Timeout,
    ChildExit(String),
}

impl Stop {
    fn as_str(&self) -> &'static str {
        match self {
            Stop::Cycles => "cycles",
            Stop::Signal => "signal",
            Stop::Timeout => "timeout",
            Stop::ChildExit(_) => "child_exit",
        }
    }
}

struct Signals {
    int: Signal,
    term: Signal,
}

impl Signals {
    fn install() -> anyhow::Result<Self> {
        Ok(Self {
            int: signal(SignalKind::interrupt()).context("installing the SIGINT handler")?,
            term: signal(SignalKind::terminate()).context("installing the SIGTERM handler")?,
        })
    }

    async fn recv(&mut self) {
        tokio::select! {
            _ = self.int.recv() => {}
            _ = self.term.recv() => {}
        }
    }
}

struct Feeds {
    estimates: Subscriber<RingChannelHandler<Sample>>,
    statuses: Subscriber<RingChannelHandler<Sample>>,
    station_status: Subscriber<RingChannelHandler<Sample>>,
    events: Subscriber<FifoChannelHandler<Sample>>,
    alive: Subscriber<FifoChannelHandler<Sample>>,
}

async fn declare_feeds(session: &zenoh::Session, plan: &Plan) -> anyhow::Result<Feeds> {
    let ring = |key: String, n: usize| {
        let session = session.clone();
        async move {
            session
                .declare_subscriber(homeward_transport::keys::pattern(key.clone())?)
                .with(RingChannel::new(n))
                .await
                .map_err(anyhow::Error::from_boxed)
                .with_context(|| format!("subscribing to `{key}`"))
        }
    };
    let events_key = keys::station_events(&plan.fleet, &plan.station);
    let alive_key = format!("{}/alive/**", keys::fleet_root(&plan.fleet));
    Ok(Feeds {
        estimates: ring(keys::estimates_all(&plan.fleet), 4096).await?,
        statuses: ring(keys::agent_status_all(&plan.fleet), 256).await?,
        station_status: ring(keys::station_status(&plan.fleet, &plan.station), 16).await?,
        events: session
            .declare_subscriber(homeward_transport::keys::pattern(events_key.clone())?)
            .with(FifoChannel::new(10_000))
            .await
            .map_err(anyhow::Error::from_boxed)
            .with_context(|| format!("subscribing to `{events_key}`"))?,
        alive: session
            .liveliness()
            .declare_subscriber(homeward_transport::keys::pattern(alive_key.clone())?)
            .history(true)
            .with(FifoChannel::new(1024))
            .await
            .map_err(anyhow::Error::from_boxed)
            .with_context(|| format!("watching `{alive_key}`"))?,
    })
}

fn fleet_now(plan: &Plan) -> f64 {
    plan.speedup * (wall_unix_now() - plan.epoch)
}

struct Ui {
    live: bool,
    tty: bool,
}

impl Ui {
    fn show(&self, text: &str) {
        let mut err = std::io::stderr().lock();
        if self.live && self.tty {
            // Home and clear, then the table.
            let _ = write!(err, "\x1b[H\x1b[2J{text}");
        } else {
            let _ = writeln!(err, "{text}");
        }
        let _ = err.flush();
    }
}

/// Starts the processes, monitors them until a stop condition, and returns why it stopped.
async fn supervise(
    plan: &Plan,
    procs: &mut Procs,
    mon: &mut Monitor,
    signals: &mut Signals,
    ui: &Ui,
    started: Instant,
) -> anyhow::Result<Stop> {
    let (station_cfg, agent_cfgs) = plan.write_configs()?;
    let logs = plan.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let station_cfg_arg = station_cfg.to_string_lossy().into_owned();
    procs.spawn(
        "station",
        &plan.station_bin,
        &["run", "--config", &station_cfg_arg],
        logs.join("station.log"),
    )?;

    // The monitor joins the mesh through the station, like every agent.
    let settings = ZenohSettings {
        mode: ZenohMode::Peer,
        connect: vec![endpoint(plan.station_port)],
        ..ZenohSettings::default()
    };
    let session = homeward_transport::session::open(&settings)
        .await
        .context("opening the monitor's zenoh session")?;
    let feeds = declare_feeds(&session, plan).await?;

    for (r, (agent, robot)) in plan.robots.iter().zip(&agent_cfgs) {
        let agent = agent.to_string_lossy().into_owned();
        procs.spawn(
            r.id.as_str(),
            &plan.agent_bin,
            &["--config", &agent],
            logs.join(format!("{}.log", r.id)),
        )?;
        let robot = robot.to_string_lossy().into_owned();
        procs.spawn(
            &format!("{}.robot", r.id),
            &plan.sim_bin,
            &["robot", "--config", &robot],
            logs.join(format!("{}.robot.log", r.id)),
        )?;
    }
    eprintln!(
        "started the station (tcp/127.0.0.1:{}), {} agents and their simulated robots; outputs in {}",
        plan.station_port,
        plan.robots.len(),
        plan.out.display()
    );
    if let Some(addr) = &plan.dashboard {
        eprintln!("dashboard: http://{addr}/");
    }

    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut ticks: u32 = 0;
    let mut up = false;
    let stop = loop {
        tokio::select! {
            _ = signals.recv() => break Stop::Signal,
            s = feeds.estimates.recv_async() => match s {
                Ok(s) => mon.on_estimate(&s),
                Err(e) => bail!("the estimate subscriber closed: {e}"),
            },
            s = feeds.statuses.recv_async() => match s {
                Ok(s) => mon.on_agent_status(&s),
                Err(e) => bail!("the status subscriber closed: {e}"),
            },
            s = feeds.station_status.recv_async() => match s {
                Ok(s) => mon.on_station_status(&s),
                Err(e) => bail!("the station status subscriber closed: {e}"),
            },
            s = feeds.events.recv_async() => match s {
                Ok(s) => mon.on_event(&s),
                Err(e) => bail!("the events subscriber closed: {e}"),
            },
            s = feeds.alive.recv_async() => match s {
                Ok(s) => mon.on_liveliness(&s),
                Err(e) => bail!("the liveliness watch closed: {e}"),
            },
            _ = tick.tick() => {
                ticks = ticks.wrapping_add(1);
                if let Some((name, status)) = procs.reap().into_iter().next() {
                    eprintln!("{name} exited unexpectedly ({status}); its last lines:\n{}", procs.log_tail(&name, 15));
                    break Stop::ChildExit(name);
                }
                let wall = started.elapsed();
                if !up {
                    if mon.all_alive() {
                        up = true;
                        eprintln!("every process is up after {:.1} s", wall.as_secs_f64());
                    } else if wall > STARTUP_BUDGET {
                        bail!(
                            "the fleet did not come up within {STARTUP_BUDGET:?} (station alive: {}, agents alive: {}/{}); see {}",
                            mon.station_alive,
                            mon.robots.values().filter(|r| r.alive).count(),
                            mon.robots.len(),
                            logs.display()
                        );
                    }
                }
                let now = fleet_now(plan);
                mon.record(now);
                let every = if ui.live && ui.tty { TABLE_TICKS } else { PLAIN_TABLE_TICKS };
                if ticks.is_multiple_of(every) {
                    ui.show(&mon.table(plan, now, wall.as_secs_f64()));
                }
                if mon.min_charges() >= u64::from(plan.cycles) {
                    break Stop::Cycles;
                }
                if wall > plan.max_wall {
                    break Stop::Timeout;
                }
            }
        }
    };
    // Drain what already arrived (the last events especially), then leave the mesh.
    while let Ok(Some(s)) = feeds.events.try_recv() {
        mon.on_event(&s);
    }
    drop(feeds);
    if tokio::time::timeout(Duration::from_secs(2), session.close())
        .await
        .is_err()
    {
        eprintln!("warning: closing the monitor's zenoh session timed out");
    }
    Ok(stop)
}

/// SIGTERM every child, wait up to [`STOP_BUDGET`] (a second signal cuts it short), SIGKILL
/// the rest. Returns whether every child exited by itself.
async fn stop_children(procs: &mut Procs, signals: &mut Signals) -> bool {
    procs.terminate();
    let deadline = tokio::time::Instant::now() + STOP_BUDGET;
    let mut graceful = true;
    while procs.running() > 0 {
        procs.reap();
        if procs.running() == 0 {
            break;
        }
        tokio::select! {
            _ = signals.recv() => {
                eprintln!("second signal: killing every child now");
                graceful = false;
                break;
            }
            _ = tokio::time::sleep(Duration::from_millis(20)) => {}
        }
        if tokio::time::Instant::now() > deadline {
            eprintln!("warning: some children ignored SIGTERM for {STOP_BUDGET:?}; killing them");
            graceful = false;
            break;
        }
    }
    procs.kill_all();
    graceful
}

fn print_summary(r: &Report, plan: &Plan) {
    let s = &r.summary;
    let d = &r.demo;
    let opt = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"));
    println!(
        "demo `{}`: {} robots, stopped by {} after {:.1} s wall ({:.0} s fleet, ×{}), cycles {}/{}",
        s.scenario,
        s.robots,
        d.stopped_by,
        d.wall_seconds,
        s.simulated_seconds,
        plan.speedup,
        s.cycles.first().copied().unwrap_or(0),
        plan.cycles
    );
    println!(
        "  voltage: min V - V_lb {:.4} V, runs with V < V_lb: {}",
        s.min_voltage_margin, s.runs_with_voltage_violation
    );
    println!(
        "  arrivals: {} separations after the first cycle, min error {} s (δ_t {} s, tol {:.2} s, below δ_t - tol: {}), overlaps {}, queueing {}",
        s.separation_errors.len(),
        opt(s.min_separation_error),
        s.delta_t,
        d.tolerance.tol,
        d.separations_below_tol,
        s.station_overlaps,
        s.queueing
    );
    println!(
        "  filter: fallbacks {}, relaxations {}, control steps {}",
        s.fallbacks, s.relaxations, s.robot_steps
    );
    println!("  report: {}", plan.out.join("report.json").display());
}

fn run_demo(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let plan = match Plan::new(args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("homeward-sim demo: {e:#}");
            return Ok(ExitCode::from(EXIT_USAGE));
        }
    };
    std::fs::create_dir_all(&plan.out)
        .with_context(|| format!("creating {}", plan.out.display()))?;
    // A log left by an earlier demo would be replayed by the station: start afresh.
    let log_path = plan.out.join("station-events.log");
    if log_path.exists() {
        std::fs::remove_file(&log_path)
            .with_context(|| format!("removing the old {}", log_path.display()))?;
    }
    let ui = Ui {
        live: !args.quiet,
        tty: std::io::stderr().is_terminal(),
    };
    // The guard outlives the runtime: children are killed even if the runtime panics.
    let mut procs = Procs::default();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let started = Instant::now();
    let mut mon = Monitor::new(&plan);
    let result: anyhow::Result<(Stop, bool, f64)> = runtime.block_on(async {
        let mut signals = Signals::install()?;
        let stop = supervise(&plan, &mut procs, &mut mon, &mut signals, &ui, started).await;
        let wall = started.elapsed().as_secs_f64();
        let graceful = stop_children(&mut procs, &mut signals).await;
        Ok((stop?, graceful, wall))
    });
    runtime.shutdown_timeout(Duration::from_millis(500));
    procs.kill_all();
    let (stop, graceful, wall) = match result {
        Ok(v) => v,
        Err(e) => {
            eprintln!("homeward-sim demo: {e:#}");
            return Ok(ExitCode::from(EXIT_FAILURE));
        }
    };
    if !graceful {
        eprintln!("warning: not every child stopped gracefully (see exit codes in the report)");
    }
    let fleet_seconds = plan.speedup * wall;
    let report = build_report(&plan, &mon, stop.as_str(), wall, fleet_seconds, &procs)?;
    write_json(&plan.out.join("report.json"), &report)?;
    let title = format!(
        "demo: {} ({} robots over Zenoh, delta_t {} s, x{})",
        plan.scenario.name,
        plan.robots.len(),
        plan.scenario.delta_t,
        plan.speedup
    );
    if let Err(e) = plots::sample_run(&mon.series, &title, &plan.out.join("sample_run.svg")) {
        eprintln!("warning: {e}");
    }
    if let Err(e) = plots::separation_boxplot(
        std::slice::from_ref(&report.summary),
        &plan.out.join("separation_errors.svg"),
    ) {
        eprintln!("warning: {e}");
    }
    print_summary(&report, &plan);
    let s = &report.summary;
    let guarantees_hold = s.runs_with_voltage_violation == 0
        && s.station_overlaps == 0
        && report.demo.separations_below_tol == 0;
    if let Stop::ChildExit(name) = &stop {
        eprintln!("homeward-sim demo: {name} exited before the end of the run");
        return Ok(ExitCode::from(EXIT_FAILURE));
    }
    if !guarantees_hold {
        eprintln!("homeward-sim demo: a guarantee failed (see report.json)");
        return Ok(ExitCode::from(EXIT_FAILURE));
    }
    if matches!(stop, Stop::Timeout) {
        eprintln!(
            "homeward-sim demo: timed out before every robot charged {} times",
            plan.cycles
        );
        return Ok(ExitCode::from(EXIT_FAILURE));
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `homeward-sim demo`; returns the process exit code (0 done, 1 a guarantee failed,
/// a child died or the run timed out, 2 invalid arguments).
pub fn run(args: &DemoArgs) -> ExitCode {
    match run_demo(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("homeward-sim demo: {e:#}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tolerance_adds_measurement_and_coordination_lags() {
        let t = Tolerance::new(30.0, 10.0, 30.0);
        assert!((t.gossip_period - 3.0).abs() < 1e-12);
        assert!((t.control_period - 1.0).abs() < 1e-12);
        assert!((t.tol - 8.0).abs() < 1e-12);
    }

    #[test]
    fn initial_v_m_are_distinct_and_admissible() {
        let s = Scenario::built_in("random_walk").expect("built-in");
        let p = s.agent_params().expect("params");
        let v = initial_v_ms(&s).expect("v_m");
        assert_eq!(v.len(), 7);
        for (i, a) in v.iter().enumerate() {
            assert!(*a > p.v_m_floor() && *a < p.v_m_max, "{a}");
            for b in &v[i + 1..] {
                assert!((a - b).abs() > 1e-6, "Remark 4: {a} vs {b}");
            }
        }
    }

    #[test]
    fn scenario_names_and_files_load() {
        assert_eq!(load_scenario("random_walk").expect("built-in").robots, 7);
        assert!(load_scenario("no-such-scenario").is_err());
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("three.toml");
        std::fs::write(&path, "robots = 3\ndelta_t = 200.0\n").expect("write");
        let s = load_scenario(path.to_str().expect("utf-8")).expect("file");
        assert_eq!((s.robots, s.name.as_str()), (3, "three"));
    }
}
