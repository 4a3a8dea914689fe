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
use std::io::{IsTerminal, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, ExitStatus};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use clap::Args;
use homeward_agent::config::AgentConfig;
use homeward_common::battery::BatterySettings;
use homeward_common::ids::{FleetId, RobotId, StationId};
use homeward_common::keys;
use homeward_common::occupancy::{ErrorStats, OccupancyEvent, Separation};
use homeward_common::wire::{self, Phase};
use homeward_sim::campaign::{write_json, ScenarioSummary, Timing};
use homeward_sim::demo_report::{DemoSection, Report, RobotReport, Tolerance};
use homeward_sim::fleet::Series;
use homeward_sim::robot::config::RobotConfig;
use homeward_sim::scenario::{Scenario, BUILT_IN};
use homeward_transport::clock::wall_unix_now;
use homeward_transport::{ClockSettings, ZenohMode, ZenohSettings};
use serde::Deserialize;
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

mod monitor;
mod plan;
mod procs;
mod report;
#[cfg(test)]
mod tests;

use monitor::*;
use plan::*;
use procs::*;
use report::*;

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

/// Writes the configurations and starts the station; the logs folder and every robot's two
/// configuration files.
fn start_station(
    plan: &Plan,
    procs: &mut Procs,
) -> anyhow::Result<(PathBuf, Vec<(PathBuf, PathBuf)>)> {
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
    Ok((logs, agent_cfgs))
}

/// Starts every robot's agent and simulated robot.
fn start_robots(
    plan: &Plan,
    procs: &mut Procs,
    agent_cfgs: &[(PathBuf, PathBuf)],
    logs: &Path,
) -> anyhow::Result<()> {
    for (r, (agent, robot)) in plan.robots.iter().zip(agent_cfgs) {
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
    Ok(())
}

/// The supervisor's own state between ticks.
struct Supervision<'a> {
    plan: &'a Plan,
    ui: &'a Ui,
    logs: &'a Path,
    started: Instant,
    ticks: u32,
    /// Every process has been seen alive.
    up: bool,
}

impl Supervision<'_> {
    /// One supervision tick: a child gone, the start-up budget, the table, the stop
    /// conditions.
    fn tick(&mut self, procs: &mut Procs, mon: &mut Monitor) -> anyhow::Result<Option<Stop>> {
        self.ticks = self.ticks.wrapping_add(1);
        if let Some((name, status)) = procs.reap().into_iter().next() {
            eprintln!(
                "{name} exited unexpectedly ({status}); its last lines:\n{}",
                procs.log_tail(&name, 15)
            );
            return Ok(Some(Stop::ChildExit(name)));
        }
        let wall = self.started.elapsed();
        if !self.up {
            if mon.all_alive() {
                self.up = true;
                eprintln!("every process is up after {:.1} s", wall.as_secs_f64());
            } else if wall > STARTUP_BUDGET {
                bail!(
                    "the fleet did not come up within {STARTUP_BUDGET:?} (station alive: {}, agents alive: {}/{}); see {}",
                    mon.station_alive,
                    mon.robots.values().filter(|r| r.alive).count(),
                    mon.robots.len(),
                    self.logs.display()
                );
            }
        }
        let now = fleet_now(self.plan);
        mon.record(now);
        let every = if self.ui.live && self.ui.tty {
            TABLE_TICKS
        } else {
            PLAIN_TABLE_TICKS
        };
        if self.ticks.is_multiple_of(every) {
            self.ui.show(&mon.table(self.plan, now, wall.as_secs_f64()));
        }
        if mon.min_charges() >= u64::from(self.plan.cycles) {
            return Ok(Some(Stop::Cycles));
        }
        if wall > self.plan.max_wall {
            return Ok(Some(Stop::Timeout));
        }
        Ok(None)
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
    let (logs, agent_cfgs) = start_station(plan, procs)?;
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
    start_robots(plan, procs, &agent_cfgs, &logs)?;

    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut watch = Supervision {
        plan,
        ui,
        logs: &logs,
        started,
        ticks: 0,
        up: false,
    };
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
                if let Some(stop) = watch.tick(procs, mon)? {
                    break stop;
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

/// The output directory, without the log of an earlier demo (the station would replay it).
fn prepare_out(plan: &Plan) -> anyhow::Result<()> {
    std::fs::create_dir_all(&plan.out)
        .with_context(|| format!("creating {}", plan.out.display()))?;
    let log_path = plan.out.join("station-events.log");
    if log_path.exists() {
        std::fs::remove_file(&log_path)
            .with_context(|| format!("removing the old {}", log_path.display()))?;
    }
    Ok(())
}

/// The report, the plots and the summary of a finished run, and its exit code.
fn conclude(
    plan: &Plan,
    mon: &Monitor,
    procs: &Procs,
    stop: &Stop,
    wall: f64,
) -> anyhow::Result<ExitCode> {
    let fleet_seconds = plan.speedup * wall;
    let report = build_report(plan, mon, stop.as_str(), wall, fleet_seconds, procs)?;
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
    print_summary(&report, plan);
    let s = &report.summary;
    let guarantees_hold = s.runs_with_voltage_violation == 0
        && s.station_overlaps == 0
        && report.demo.separations_below_tol == 0;
    if let Stop::ChildExit(name) = stop {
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

fn run_demo(args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let plan = match Plan::new(args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("homeward-sim demo: {e:#}");
            return Ok(ExitCode::from(EXIT_USAGE));
        }
    };
    prepare_out(&plan)?;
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
    conclude(&plan, &mon, &procs, &stop, wall)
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
