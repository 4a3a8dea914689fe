//! The plan of a demo: everything decided before a process starts (ports, configurations, the separation tolerance).

use super::*;
use homeward_common::capacity::ExponentialCapacity;

/// One robot to start: its agent and its simulated robot.
#[derive(Debug, Clone)]
pub(super) struct RobotPlan {
    pub(super) id: RobotId,
    pub(super) initial_v_m: f64,
    pub(super) config: AgentConfig,
    pub(super) robot: RobotConfig,
}

/// The resolved demo.
#[derive(Debug, Clone)]
pub(super) struct Plan {
    pub(super) scenario: Scenario,
    pub(super) fleet: FleetId,
    pub(super) station: StationId,
    pub(super) station_config: StationConfig,
    pub(super) robots: Vec<RobotPlan>,
    pub(super) agent_bin: PathBuf,
    pub(super) station_bin: PathBuf,
    pub(super) sim_bin: PathBuf,
    pub(super) out: PathBuf,
    pub(super) cycles: u32,
    pub(super) speedup: f64,
    pub(super) epoch: f64,
    pub(super) control_rate: f64,
    pub(super) gossip_rate: f64,
    pub(super) station_port: u16,
    /// Where the station serves its dashboard.
    pub(super) dashboard: Option<String>,
    pub(super) max_wall: Duration,
    pub(super) delta_t_cr: f64,
    pub(super) tolerance: Tolerance,
    pub(super) notes: Vec<String>,
}

pub(super) fn load_scenario(spec: &str) -> anyhow::Result<Scenario> {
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
pub(super) struct RobotSpec<'a> {
    pub(super) scenario: &'a Scenario,
    pub(super) fleet: &'a FleetId,
    pub(super) id: &'a RobotId,
    pub(super) clock: ClockSettings,
    pub(super) rate_hz: f64,
    pub(super) seed: u64,
    /// The true battery when it differs from the agents' model.
    pub(super) truth: Option<BatterySettings>,
    /// Its agent's port: the robot joins the mesh there.
    pub(super) agent_port: u16,
}

/// The simulated robot of one agent: the scenario's plant and mission, on the agent's port.
pub(super) fn robot_config(r: RobotSpec<'_>) -> RobotConfig {
    let s = r.scenario;
    RobotConfig {
        fleet: r.fleet.clone(),
        robot: r.id.clone(),
        clock: r.clock,
        rate_hz: r.rate_hz,
        status_rate_hz: 2.0,
        seed: Some(r.seed),
        battery: r.truth.unwrap_or(s.battery.settings()),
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
pub(super) fn find_bin(name: &str, flag: &str, explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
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

/// A free port on 127.0.0.1 (the shared launcher's).
pub(super) fn free_port() -> anyhow::Result<u16> {
    homeward_sim::launch::free_port().context("finding a free port on 127.0.0.1")
}

pub(super) fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// V, the initial `V_m` of every robot: the scenario's (Remark 4: distinct, the schedule or
/// the spread of `initial_v_m`), moved strictly inside the agent's admissible open interval
/// `(V_lb + margin, v_m_max)`.
pub(super) fn initial_v_ms(s: &Scenario) -> anyhow::Result<Vec<f64>> {
    let p = s.agent_params()?;
    let (lo, hi) = (p.v_m_floor(), p.v_m_max);
    let inset = 1e-4 * (hi - lo);
    let v = s.initial_v_ms()?;
    Ok(v.into_iter()
        .map(|v| v.clamp(lo + inset, hi - inset))
        .collect())
}

/// The scenario the flags name, with their robots and cycles, validated.
fn demo_scenario(args: &DemoArgs) -> anyhow::Result<Scenario> {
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
    Ok(scenario)
}

/// The speed-up and the control and gossip rates (Hz, wall), checked.
fn demo_rates(args: &DemoArgs) -> anyhow::Result<(f64, f64, f64)> {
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
    Ok((speedup, control_rate, gossip_rate))
}

/// The scenario's capacity; refuses (or, with `--allow-infeasible`, warns about) a fleet that
/// cannot keep its `δ_t`.
fn checked_capacity(scenario: &Scenario, args: &DemoArgs) -> anyhow::Result<ExponentialCapacity> {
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
    Ok(capacity)
}

/// What the demo does not simulate of the scenario, said up front.
fn demo_notes(scenario: &Scenario, speedup: f64, control_rate: f64) -> Vec<String> {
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
    notes
}

/// A daemon's Zenoh session: a peer listening on `listen`, connecting to `connect`.
fn peer_session(listen: u16, connect: Option<u16>) -> ZenohSettings {
    ZenohSettings {
        mode: ZenohMode::Peer,
        listen: vec![endpoint(listen)],
        connect: connect.map(endpoint).into_iter().collect(),
        overrides: vec!["listen/exit_on_failure:false".to_owned()],
        ..ZenohSettings::default()
    }
}

/// What the station of a demo runs with.
struct StationSpec<'a> {
    scenario: &'a Scenario,
    fleet: &'a FleetId,
    station: &'a StationId,
    clock: ClockSettings,
    gossip_period: f64,
    port: u16,
    dashboard: Option<String>,
    args: &'a DemoArgs,
}

fn station_config(s: StationSpec<'_>) -> StationConfig {
    let scenario = s.scenario;
    StationConfig {
        fleet: s.fleet.as_str().to_owned(),
        station: s.station.as_str().to_owned(),
        position: scenario.station.center,
        radius: scenario.station.radius,
        t_ch: scenario.station.t_ch,
        delta_t: scenario.delta_t,
        // Forget a silent robot only after 10 missed estimates.
        stale_after: (10.0 * s.gossip_period).max(10.0),
        status_rate_hz: 2.0,
        log_path: Some(s.args.out.join("station-events.log")),
        capacity_discharge: Some(scenario.battery),
        zenoh: peer_session(s.port, None),
        clock: s.clock,
        dashboard: DashboardSettings {
            listen: s.dashboard,
            record: s.args.record.clone(),
            ..DashboardSettings::default()
        },
        ..StationConfig::default()
    }
}

/// The agent of robot `k` of the scenario (`ids` the whole fleet), listening on `port`.
struct AgentSpec<'a> {
    scenario: &'a Scenario,
    fleet: &'a FleetId,
    ids: &'a [RobotId],
    k: usize,
    initial_v_m: f64,
    clock: ClockSettings,
    control_rate: f64,
    gossip_rate: f64,
    port: u16,
    station_port: u16,
}

fn agent_config(a: AgentSpec<'_>) -> AgentConfig {
    let scenario = a.scenario;
    let mut c = AgentConfig {
        fleet: a.fleet.clone(),
        robot: a.ids[a.k].clone(),
        clock: a.clock,
        ..AgentConfig::default()
    };
    c.control.rate_hz = a.control_rate;
    // The expiry is wall time: at the speed-up, 0.1 s lets a robot whose agent stopped
    // drive 2.5 fleet s (×25) on its last command, not 12.5.
    c.control.command_ttl_s = 0.1;
    c.gossip.rate_hz = a.gossip_rate;
    c.status.rate_hz = 2.0;
    c.peers.members = a.ids.to_vec();
    let (b, g) = (scenario.battery, scenario.agent);
    c.model.battery = b.settings();
    c.model.v_lb = b.v_lb;
    c.model.v_lb_margin = g.v_lb_margin;
    c.model.v_m_max = g.v_m_max;
    c.model.delta_t = scenario.delta_t;
    c.model.v_r = g.v_r;
    c.model.u_max = Some(g.u_max);
    c.model.gains = g.gains;
    c.model.tie_floor = g.tie_floor;
    c.model.charged_tolerance = g.charged_tolerance;
    c.model.initial_v_m = Some(a.initial_v_m);
    c.model.fleet_index = a.k;
    c.model.fleet_size = a.ids.len();
    c.station = scenario.station;
    c.zenoh = peer_session(a.port, Some(a.station_port));
    c
}

impl Plan {
    pub(super) fn new(args: &DemoArgs) -> anyhow::Result<Self> {
        let scenario = demo_scenario(args)?;
        let (speedup, control_rate, gossip_rate) = demo_rates(args)?;
        let capacity = checked_capacity(&scenario, args)?;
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
        let cycle_s = capacity.t_a_full() + capacity.t_ch();
        let max_wall = args.max_wall.unwrap_or(
            f64::from(args.cycles + 2) * cycle_s / speedup + STARTUP_BUDGET.as_secs_f64(),
        );
        if !(max_wall.is_finite() && max_wall > 0.0) {
            bail!("--max-wall must be positive, got {max_wall}");
        }
        let notes = demo_notes(&scenario, speedup, control_rate);
        let station_config = station_config(StationSpec {
            scenario: &scenario,
            fleet: &fleet,
            station: &station,
            clock,
            gossip_period: speedup / gossip_rate,
            port: station_port,
            dashboard: dashboard.clone(),
            args,
        });
        let robots = Self::robots(
            args,
            &scenario,
            &fleet,
            clock,
            station_port,
            (control_rate, gossip_rate),
        )?;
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

    /// Every robot's agent and simulated robot, each agent on a port of its own.
    fn robots(
        args: &DemoArgs,
        scenario: &Scenario,
        fleet: &FleetId,
        clock: ClockSettings,
        station_port: u16,
        (control_rate, gossip_rate): (f64, f64),
    ) -> anyhow::Result<Vec<RobotPlan>> {
        let n = scenario.robots;
        let ids = (1..=n)
            .map(|k| RobotId::new(format!("r{k}")).map_err(anyhow::Error::from))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let v_ms = initial_v_ms(scenario)?;
        let truth = scenario.truth()?;
        let mismatch = scenario.truth.k_e_mismatch != 0.0 || scenario.truth.k_b_mismatch != 0.0;
        let mut robots = Vec::with_capacity(n);
        for (k, (id, v_m)) in ids.iter().zip(&v_ms).enumerate() {
            let agent_port = free_port()?;
            let config = agent_config(AgentSpec {
                scenario,
                fleet,
                ids: &ids,
                k,
                initial_v_m: *v_m,
                clock,
                control_rate,
                gossip_rate,
                port: agent_port,
                station_port,
            });
            let robot = robot_config(RobotSpec {
                scenario,
                fleet,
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
                config,
                robot,
            });
        }
        Ok(robots)
    }

    pub(super) fn write_configs(&self) -> anyhow::Result<(PathBuf, Vec<(PathBuf, PathBuf)>)> {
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
