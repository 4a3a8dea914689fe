//! Harness of the swarm tests: one `homeward-station run`, N `homeward-agent` and N simulated
//! robots (`homeward-sim robot`, each a Zenoh client of its agent on the robot I/O keys) over
//! real Zenoh on 127.0.0.1, on a shared scaled clock, and a [`Recorder`] in the test process
//! that measures what the thesis guarantees.
//!
//! Topology: every agent and the station are peers listening on their own per-test ports,
//! multicast off, gossip scouting on, connected to the station's port as their seed; each
//! simulated robot is a peer that joins through its agent's port (kept across restarts).
//! [`Swarm::secure`] runs the same fleet over mutual TLS with the access rules on every node,
//! as a peer mesh or behind a `homeward-station router` (every process its client).
//!
//! Measurements: separations, overlaps and cycles with
//! [`ArrivalTracker`](homeward_common::occupancy::ArrivalTracker) — the very tracker the station
//! and the simulator use — fed with the estimates' stamps and distances, so they do not depend
//! on the station being up; the battery margin `V − V_lb` from every telemetry sample of every
//! robot (the robots' own measurements, which are the truth when the noise is off).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use homeward_common::access::AccessSettings;
use homeward_common::ids::FleetId;
use homeward_common::keys;
use homeward_common::occupancy::{ArrivalTracker, OccupancyConfig, OccupancyEvent, Separation};
use homeward_common::wire::{self, Phase};
use homeward_station::eventlog::LogRecord;
use homeward_transport::{ZenohMode, ZenohSettings};
use zenoh::Session;

use crate::pki::Pki;
use crate::{free_port, robot_args, sim_bin, unique, within, Child, DEADLINE};

pub use crate::station_bin;

/// The fleet's parameters. Battery: Table 5.2 (`V0` 8.1, `k_b` 1.1911, `V_lb` 7.2) with
/// `k_e`.
#[derive(Debug, Clone, Copy)]
pub struct SwarmSpec {
    pub robots: usize,
    /// Fleet seconds per wall second.
    pub speedup: f64,
    /// Hz wall, every agent's control loop.
    pub control_rate_hz: f64,
    /// Hz wall, every agent's estimate rate.
    pub gossip_rate_hz: f64,
    /// s, desired separation `δ_t`.
    pub delta_t: f64,
    /// s, charging time `T_ch`.
    pub t_ch: f64,
    /// 1/s.
    pub k_e: f64,
    /// m, charging radius `δ` (station and agents).
    pub radius: f64,
}

/// V, `V_lb` of every swarm test.
pub const V_LB: f64 = 7.2;

/// Holds the machine for one swarm at a time: the tests of one binary run on parallel threads,
/// and several swarms on 2 cores would test the scheduler, not the fleet.
pub async fn exclusive() -> tokio::sync::MutexGuard<'static, ()> {
    static ONE: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    ONE.lock().await
}

impl SwarmSpec {
    /// The fleet of the 3-robot swarm tests: Table 5.2's battery (`k_e` 0.00195), `δ_t` 200 s
    /// (`δ_t,cr` ≈ 248 s), `T_ch` 25 s, clock ×40, control 100 Hz, gossip 20 Hz: a cycle
    /// (≈ 745 s) takes ≈ 19 s of wall time and `tol = 4.8 s`.
    pub const THREE_ROBOTS_X40: SwarmSpec = SwarmSpec {
        robots: 3,
        speedup: 40.0,
        control_rate_hz: 100.0,
        gossip_rate_hz: 20.0,
        delta_t: 200.0,
        t_ch: 25.0,
        k_e: 0.00195,
        radius: 0.3,
    };

    /// s (fleet), time between two estimates of a robot: `T_g = speedup / gossip_rate`.
    pub fn gossip_period(&self) -> f64 {
        self.speedup / self.gossip_rate_hz
    }

    /// s (fleet), one control step: `T_c = speedup / control_rate`.
    pub fn control_period(&self) -> f64 {
        self.speedup / self.control_rate_hz
    }

    /// s (fleet), the separation tolerance `tol = 2 (T_g + T_c)`:
    /// * measurement: an arrival is dated by the first estimate from inside the region; the
    ///   plant crossed the edge up to one control step before the step that saw it, and the
    ///   estimate leaves up to one gossip period after that step: each arrival is late by
    ///   `[0, T_g + T_c)`, a difference of two by less than `T_g + T_c`;
    /// * coordination: a peer's `T_a` is aged exactly on use, but what it did with its `η`
    ///   since its last estimate (at most `T_g` old, used at the next step) is unseen, which
    ///   shifts the arrival it is spaced from by at most another `T_g + T_c`.
    pub fn tolerance(&self) -> f64 {
        2.0 * (self.gossip_period() + self.control_period())
    }
}

/// A station and its agents.
pub struct Swarm {
    pub spec: SwarmSpec,
    pub fleet: FleetId,
    /// s, Unix time of the fleet clock's zero.
    pub epoch: f64,
    pub station_port: u16,
    /// The station's durable event log.
    pub log_path: PathBuf,
    pub station: Option<Child>,
    pub agents: BTreeMap<String, Child>,
    /// The simulated robots, by robot id.
    pub robots: BTreeMap<String, Child>,
    /// Each robot's agent port (kept across restarts: its robot joins through it).
    pub agent_ports: BTreeMap<String, u16>,
    /// Extra `--set` assignments of one agent, by robot id.
    pub agent_extra: BTreeMap<String, Vec<String>>,
    /// Extra `--set` assignments of one simulated robot, by robot id.
    pub robot_extra: BTreeMap<String, Vec<String>>,
    /// Extra arguments of the station (`--http …`, `--record …`).
    pub station_extra: Vec<String>,
    /// Extra Zenoh `KEY:VALUE` overrides of the station, every agent and the test's peer
    /// sessions (e.g. the gossip strategy of a large peer mesh).
    pub zenoh_cfg: Vec<String>,
    /// Mutual TLS and access rules on every link ([`Swarm::secure`]).
    pub security: Option<Security>,
    /// Behind a router (every process its client) rather than a peer mesh.
    pub behind_router: bool,
    /// The router of the router topology.
    pub router: Option<Child>,
    pub router_port: u16,
    dir: PathBuf,
}

/// How a secure swarm runs.
#[derive(Debug, Clone)]
pub struct Security {
    /// The fleet CA and every node's certificate.
    pub pki: Pki,
}

/// The dashboards a secure swarm has certificates for: the recorder, an observer, and one the
/// test may use as it likes.
pub const DASHBOARDS: [&str; 3] = ["recorder", "observer", "test"];

impl Swarm {
    /// A swarm with a fresh fleet id, ports and folder; nothing started yet.
    pub fn new(spec: SwarmSpec) -> Self {
        let fleet = FleetId::new(unique("swarm")).expect("valid fleet id");
        let dir = std::env::temp_dir().join(fleet.as_str());
        std::fs::create_dir_all(&dir).expect("swarm folder");
        let agent_ports = (1..=spec.robots)
            .map(|k| (format!("r{k}"), free_port()))
            .collect();
        Self {
            spec,
            log_path: dir.join("station.log"),
            fleet,
            epoch: homeward_transport::clock::wall_unix_now(),
            station_port: free_port(),
            station: None,
            agents: BTreeMap::new(),
            robots: BTreeMap::new(),
            agent_ports,
            agent_extra: BTreeMap::new(),
            robot_extra: BTreeMap::new(),
            station_extra: Vec::new(),
            zenoh_cfg: Vec::new(),
            security: None,
            behind_router: false,
            router: None,
            router_port: free_port(),
            dir,
        }
    }

    /// A swarm over mutual TLS with the access rules, a peer mesh or (`router`) behind a
    /// router; certificates for every node and for [`DASHBOARDS`].
    pub fn secure(spec: SwarmSpec, router: bool) -> Self {
        let mut swarm = Self::new(spec);
        let mut names: Vec<String> = Vec::new();
        for r in swarm.robot_ids() {
            names.push(format!("agent.{r}"));
            names.push(format!("robot.{r}"));
        }
        names.push("station.dock".into());
        names.push("router.core".into());
        names.extend(DASHBOARDS.iter().map(|d| format!("dashboard.{d}")));
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let pki = Pki::new(&swarm.dir.join("pki"), &refs);
        swarm.security = Some(Security { pki });
        swarm.behind_router = router;
        swarm
    }

    /// `quic` (mutual TLS) for a secure swarm, else `tcp`.
    pub fn scheme(&self) -> &'static str {
        if self.security.is_some() {
            homeward_transport::security::SECURE_PROTOCOL
        } else {
            "tcp"
        }
    }

    /// Every process's seed: the station's endpoint, or the router's.
    pub fn seed(&self) -> String {
        let port = if self.behind_router {
            self.router_port
        } else {
            self.station_port
        };
        format!("{}/127.0.0.1:{port}", self.scheme())
    }

    /// The fleet's members, as every secure node's `[access]` names them.
    pub fn access(&self) -> AccessSettings {
        AccessSettings {
            robots: self.robot_ids(),
            stations: vec!["dock".into()],
            dashboards: DASHBOARDS.iter().map(|d| (*d).to_owned()).collect(),
            routers: if self.behind_router {
                vec!["core".into()]
            } else {
                Vec::new()
            },
        }
    }

    /// `--set` assignments of a secure node with certificate `cn`: its certificate and the
    /// access rules.
    fn security_sets(&self, cn: &str) -> Vec<String> {
        let Some(sec) = &self.security else {
            return Vec::new();
        };
        let list = |v: &[String]| {
            v.iter()
                .map(|x| format!("\"{x}\""))
                .collect::<Vec<_>>()
                .join(",")
        };
        let a = self.access();
        let mut sets = sec.pki.sets(cn);
        sets.extend([
            format!("access.robots=[{}]", list(&a.robots)),
            format!("access.stations=[{}]", list(&a.stations)),
            format!("access.dashboards=[{}]", list(&a.dashboards)),
            format!("access.routers=[{}]", list(&a.routers)),
        ]);
        sets
    }

    /// `--set` assignments of node `cn`: its security ([`Swarm::security_sets`]) and, behind a
    /// router, client mode without listening.
    fn node_sets(&self, cn: &str) -> Vec<String> {
        let mut sets = self.security_sets(cn);
        if self.behind_router && !cn.starts_with("router.") {
            sets.push("zenoh.mode=\"client\"".into());
            sets.push("zenoh.listen=[]".into());
            // A client gives up at once if its router is not listening yet.
            sets.push(
                "zenoh.overrides=[\"listen/exit_on_failure:false\",\"connect/timeout_ms:15000\"]"
                    .into(),
            );
        }
        sets
    }

    /// Settings for a session of the test process as dashboard `name` (one of [`DASHBOARDS`]
    /// for a secure swarm): the seed, and for a secure swarm its certificate and the rules.
    pub fn session_settings(&self, name: &str) -> ZenohSettings {
        let mut z = ZenohSettings {
            listen: vec![format!("{}/127.0.0.1:{}", self.scheme(), free_port())],
            connect: vec![self.seed()],
            overrides: std::iter::once("listen/exit_on_failure:false".to_owned())
                .chain(self.zenoh_cfg.iter().cloned())
                .collect(),
            ..ZenohSettings::default()
        };
        if let Some(sec) = &self.security {
            z.tls = Some(sec.pki.tls(&format!("dashboard.{name}")));
            z.access_control = Some(
                self.access()
                    .access_control(&self.fleet)
                    .expect("valid access settings"),
            );
        }
        if self.behind_router {
            z.mode = ZenohMode::Client;
            z.listen.clear();
            z.overrides.push("connect/timeout_ms:15000".into());
        }
        z
    }

    /// Starts the router of the router topology on its port.
    pub fn start_router(&mut self) {
        let mut args: Vec<String> = vec![
            "router".into(),
            "--fleet".into(),
            self.fleet.as_str().into(),
            "--listen".into(),
            self.seed(),
        ];
        for set in self.security_sets("router.core") {
            args.extend(["--set".to_owned(), set]);
        }
        self.router = Some(Child::spawn("router", &station_bin(), &args, &[]));
    }

    /// Robot ids `r1..rN`.
    pub fn robot_ids(&self) -> Vec<String> {
        (1..=self.spec.robots).map(|k| format!("r{k}")).collect()
    }

    /// Starts (or restarts) the station on its port, appending to its log.
    pub fn start_station(&mut self) {
        let s = &self.spec;
        let args: Vec<String> = [
            "run",
            "--fleet",
            self.fleet.as_str(),
            "--station",
            "dock",
            "--listen",
            &format!("{}/127.0.0.1:{}", self.scheme(), self.station_port),
            "--zenoh-cfg",
            "listen/exit_on_failure:false",
            "--radius",
            &s.radius.to_string(),
            "--t-ch",
            &s.t_ch.to_string(),
            "--delta-t",
            &s.delta_t.to_string(),
            "--speedup",
            &s.speedup.to_string(),
            "--epoch",
            &self.epoch.to_string(),
            "--status-rate",
            "4",
            "--stale-after",
            &(10.0 * s.gossip_period()).max(10.0).to_string(),
            "--gossip-rate",
            &s.gossip_rate_hz.to_string(),
            "--log-path",
            &self.log_path.to_string_lossy(),
        ]
        .iter()
        .map(|a| (*a).to_owned())
        .collect();
        let mut args = args;
        for o in &self.zenoh_cfg {
            args.extend(["--zenoh-cfg".to_owned(), o.clone()]);
        }
        if self.behind_router {
            args.extend(["--connect".to_owned(), self.seed()]);
        }
        for set in self.node_sets("station.dock") {
            args.extend(["--set".to_owned(), set]);
        }
        args.extend(self.station_extra.iter().cloned());
        self.station = Some(Child::spawn("station", &station_bin(), &args, &[]));
    }

    /// Starts (or restarts, with a new incarnation) agent `r{k+1}` on its port.
    pub fn start_agent(&mut self, k: usize) {
        let s = self.spec;
        let robot = format!("r{}", k + 1);
        let members = format!(
            "peers.members=[{}]",
            self.robot_ids()
                .iter()
                .map(|r| format!("\"{r}\""))
                .collect::<Vec<_>>()
                .join(",")
        );
        let mut sets = vec![
            format!("control.rate_hz={}", s.control_rate_hz),
            format!("gossip.rate_hz={}", s.gossip_rate_hz),
            "status.rate_hz=4".to_owned(),
            format!("model.battery.k_e={}", s.k_e),
            format!("model.v_lb={V_LB}"),
            format!("model.delta_t={}", s.delta_t),
            format!("model.fleet_index={k}"),
            format!("model.fleet_size={}", s.robots),
            format!("station.radius={}", s.radius),
            format!("station.t_ch={}", s.t_ch),
            // 4 fleet s at ×40: how far a robot drives on its last command once its agent stops.
            "control.command_ttl_s=0.1".to_owned(),
            members,
        ];
        sets.extend(self.node_sets(&format!("agent.{robot}")));
        sets.extend(self.agent_extra.get(&robot).cloned().unwrap_or_default());
        let port = self.agent_ports[&robot];
        let mut args: Vec<String> = [
            "--fleet",
            self.fleet.as_str(),
            "--robot",
            &robot,
            "--speedup",
            &s.speedup.to_string(),
            "--epoch",
            &self.epoch.to_string(),
            "--listen",
            &format!("{}/127.0.0.1:{port}", self.scheme()),
            "--connect",
            &self.seed(),
            "--zenoh-cfg",
            "listen/exit_on_failure:false",
        ]
        .iter()
        .map(|a| (*a).to_owned())
        .collect();
        for o in &self.zenoh_cfg {
            args.extend(["--zenoh-cfg".to_owned(), o.clone()]);
        }
        for set in sets {
            args.extend(["--set".to_owned(), set]);
        }
        let child = Child::spawn(&robot, &crate::agent_bin(), &args, &[]);
        self.agents.insert(robot, child);
    }

    /// Starts the simulated robot of `r{k+1}`: the swarm's battery, station and rate.
    pub fn start_robot(&mut self, k: usize) {
        let s = self.spec;
        let robot = format!("r{}", k + 1);
        let mut sets = vec![
            format!("battery.k_e={}", s.k_e),
            format!("station.radius={}", s.radius),
            format!("station.t_ch={}", s.t_ch),
            format!("seed={k}"),
        ];
        sets.extend(self.node_sets(&format!("robot.{robot}")));
        sets.extend(self.robot_extra.get(&robot).cloned().unwrap_or_default());
        let connect = if self.behind_router {
            self.seed()
        } else {
            format!("{}/127.0.0.1:{}", self.scheme(), self.agent_ports[&robot])
        };
        let args = robot_args(
            &self.fleet,
            &robot,
            s.speedup,
            self.epoch,
            &connect,
            s.control_rate_hz,
            &sets,
        );
        let child = Child::spawn(&format!("{robot}.robot"), &sim_bin(), &args, &[]);
        self.robots.insert(robot, child);
    }

    /// Starts the station, every agent and every simulated robot.
    pub fn start_all(&mut self) {
        if self.behind_router {
            self.start_router();
        }
        self.start_station();
        for k in 0..self.spec.robots {
            self.start_agent(k);
            self.start_robot(k);
        }
    }

    /// The agent process of `robot`.
    pub fn agent(&mut self, robot: &str) -> &mut Child {
        self.agents
            .get_mut(robot)
            .unwrap_or_else(|| panic!("no agent `{robot}`"))
    }

    /// SIGKILLs agent `robot` and forgets it (it no longer counts in
    /// [`Swarm::assert_running`]); [`Swarm::start_agent`] starts it again.
    pub fn kill_agent(&mut self, robot: &str) {
        let mut child = self
            .agents
            .remove(robot)
            .unwrap_or_else(|| panic!("no agent `{robot}`"));
        child.kill();
    }

    /// Every running child's thread stacks, written beside its log (see
    /// [`Child::dump_stacks`]): the files written.
    pub fn dump_stacks(&mut self) -> Vec<PathBuf> {
        self.router
            .iter_mut()
            .chain(self.station.iter_mut())
            .chain(self.agents.values_mut())
            .chain(self.robots.values_mut())
            .filter_map(Child::dump_stacks)
            .collect()
    }

    /// Every child's log tail, for failure messages.
    pub fn logs(&self) -> String {
        self.router
            .iter()
            .chain(self.station.iter())
            .chain(self.agents.values())
            .chain(self.robots.values())
            .map(|c| format!("--- {} ---\n{}", c.name(), c.log_tail(20)))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// The children that have exited, each as `name: status`.
    pub fn exited(&mut self) -> Vec<String> {
        let mut dead = Vec::new();
        for c in self
            .router
            .iter_mut()
            .chain(self.station.iter_mut())
            .chain(self.agents.values_mut())
            .chain(self.robots.values_mut())
        {
            if let Some(s) = c.try_status() {
                dead.push(format!("{}: {s}", c.name()));
            }
        }
        dead
    }

    /// Panics (with logs) if a child has exited.
    pub fn assert_running(&mut self) {
        let dead = self.exited();
        assert!(
            dead.is_empty(),
            "children exited: {dead:?}\n{}",
            self.logs()
        );
    }

    /// The swarm's scratch folder (removed on drop unless a test failed).
    pub fn dir(&self) -> &std::path::Path {
        &self.dir
    }

    /// The station's durable log, one JSON value per good line.
    pub fn log_records(&self) -> Vec<LogRecord> {
        crate::station::read_log(&self.log_path)
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        // Children first (their own Drop kills them), then the folder.
        self.robots.clear();
        self.agents.clear();
        self.station = None;
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        } else {
            eprintln!("--- swarm folder kept at {}", self.dir.display());
        }
    }
}

/// What the recorder measured.
#[derive(Debug)]
pub struct Measured {
    pub tracker: ArrivalTracker,
    pub events: Vec<OccupancyEvent>,
    /// V, least `V − V_lb` per robot over every telemetry sample.
    pub min_margin: BTreeMap<String, f64>,
    /// Telemetry samples seen per robot.
    pub samples: BTreeMap<String, u64>,
    /// Estimates decoded per robot.
    pub estimates: BTreeMap<String, u64>,
    /// Latest (stamp, phase) per robot.
    pub latest: BTreeMap<String, (f64, Phase)>,
}

impl Measured {
    /// Arrivals (charging cycles) of `robot`.
    pub fn cycles(&self, robot: &str) -> u32 {
        self.tracker.cycles_of(robot)
    }

    /// Every consecutive-arrival pair.
    pub fn separations(&self) -> &[Separation] {
        self.tracker.separations()
    }

    /// The least margin over every robot.
    pub fn min_margin(&self) -> f64 {
        self.min_margin
            .values()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }
}

/// A peer in the test process that measures the guarantees from every estimate.
pub struct Recorder {
    pub session: Session,
    measured: Arc<Mutex<Measured>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Recorder {
    /// Joins the swarm through its seed and starts measuring.
    pub async fn connect(swarm: &Swarm) -> Self {
        Self::connect_ignoring(swarm, &[]).await
    }

    /// As [`Recorder::connect`], ignoring estimates of the incarnations `ignore` (a rogue's
    /// forgeries of real robot ids: the instrument must not be fooled by them).
    pub async fn connect_ignoring(swarm: &Swarm, ignore: &[u64]) -> Self {
        let ignore = ignore.to_vec();
        let settings = swarm.session_settings("recorder");
        let session = within(
            DEADLINE,
            "recorder session",
            homeward_transport::session::open(&settings),
        )
        .await
        .expect("recorder session");
        let measured = Arc::new(Mutex::new(Measured {
            tracker: ArrivalTracker::new(OccupancyConfig::new(
                swarm.spec.radius,
                swarm.spec.delta_t,
            )),
            events: Vec::new(),
            min_margin: BTreeMap::new(),
            samples: BTreeMap::new(),
            estimates: BTreeMap::new(),
            latest: BTreeMap::new(),
        }));
        let m = measured.clone();
        let fleet = swarm.fleet.clone();
        let sub = session
            .declare_subscriber(keys::estimates_all(&swarm.fleet))
            .callback(move |sample| {
                let Some(robot) =
                    keys::parse_robot_from_estimate_key(&fleet, sample.key_expr().as_str())
                else {
                    return;
                };
                let Ok(e) = wire::decode(&sample.payload().to_bytes()) else {
                    return;
                };
                // Only the robot's own, well-formed estimates (a rogue may publish others).
                if e.robot != robot || !e.voltage.is_finite() || ignore.contains(&e.incarnation) {
                    return;
                }
                let mut g = m.lock().unwrap_or_else(|p| p.into_inner());
                let id = robot.to_string();
                if g.latest.get(&id).is_some_and(|(t, _)| e.stamp < *t) {
                    return;
                }
                let d = e.position[0].hypot(e.position[1]);
                let Measured {
                    tracker, events, ..
                } = &mut *g;
                tracker.observe(e.stamp, &id, d, events);
                *g.estimates.entry(id.clone()).or_insert(0) += 1;
                g.latest.insert(id, (e.stamp, e.phase));
            })
            .await
            .expect("estimate subscriber");
        let m = measured.clone();
        let fleet = swarm.fleet.clone();
        let telemetry = session
            .declare_subscriber(keys::telemetry_all(&swarm.fleet))
            .callback(move |sample| {
                let Some(robot) =
                    keys::parse_robot_from_telemetry_key(&fleet, sample.key_expr().as_str())
                else {
                    return;
                };
                let Ok(t) = wire::decode_json::<wire::Telemetry>(&sample.payload().to_bytes())
                else {
                    return;
                };
                let Some(v) = t.voltage else { return };
                let mut g = m.lock().unwrap_or_else(|p| p.into_inner());
                let id = robot.to_string();
                let margin = g.min_margin.entry(id.clone()).or_insert(f64::INFINITY);
                *margin = margin.min(v - V_LB);
                *g.samples.entry(id).or_insert(0) += 1;
            })
            .await
            .expect("telemetry subscriber");
        Self {
            session,
            measured,
            _subs: vec![sub, telemetry],
        }
    }

    /// Runs `f` on the measurements so far.
    pub fn with<T>(&self, f: impl FnOnce(&Measured) -> T) -> T {
        f(&self.measured.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// Waits (polling, with `deadline`) until every robot in `robots` has arrived at least
    /// `cycles` times, checking that the swarm's children stay up.
    pub async fn wait_cycles(
        &self,
        swarm: &mut Swarm,
        robots: &[String],
        cycles: u32,
        deadline: Duration,
    ) {
        let end = std::time::Instant::now() + deadline;
        loop {
            swarm.assert_running();
            let done = self.with(|m| robots.iter().all(|r| m.cycles(r) >= cycles));
            if done {
                return;
            }
            let now = std::time::Instant::now();
            if now >= end {
                let stacks = swarm.dump_stacks();
                panic!(
                    "timed out after {deadline:?} waiting for {cycles} cycles of {robots:?}; cycles so far: {:?}\n{}\nstacks: {stacks:?}",
                    self.with(|m| robots.iter().map(|r| (r.clone(), m.cycles(r))).collect::<Vec<_>>()),
                    swarm.logs()
                );
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Waits until `robot` has charged once more and is out on its mission again (full: the
    /// moment to fault it without making its own battery the question).
    pub async fn wait_left_after_charge(&self, robot: &str, deadline: Duration) {
        let cycles = self.with(|m| m.cycles(robot));
        crate::wait_until(
            deadline,
            &format!("{robot} leaves the station after a charge"),
            || {
                self.with(|m| {
                    m.cycles(robot) > cycles
                        && m.latest
                            .get(robot)
                            .is_some_and(|(_, p)| *p == Phase::Mission)
                })
                .then_some(())
            },
        )
        .await;
    }

    /// Asserts the three guarantees on everything measured: no `V < V_lb`, never two robots
    /// inside, and every separation whose later arrival is not `exempt` (a robot's first
    /// arrival, or pairs the caller excuses) at least `δ_t − tol`.
    pub fn assert_guarantees(&self, spec: &SwarmSpec, exempt: impl Fn(&Separation) -> bool) {
        let tol = spec.tolerance();
        self.with(|m| {
            let margin = m.min_margin();
            assert!(
                margin >= 0.0,
                "a battery fell below V_lb: least V - V_lb = {margin} V (per robot {:?})",
                m.min_margin
            );
            assert_eq!(
                m.tracker.overlaps(),
                0,
                "two robots were inside at once: {:?}",
                m.events
                    .iter()
                    .filter(|e| matches!(e, OccupancyEvent::Overlap { .. }))
                    .collect::<Vec<_>>()
            );
            let bad: Vec<&Separation> = m
                .separations()
                .iter()
                .filter(|s| !s.first_cycle && !exempt(s))
                .filter(|s| s.separation < spec.delta_t - tol)
                .collect();
            assert!(
                bad.is_empty(),
                "consecutive arrivals closer than δ_t − tol = {} − {tol:.2} s (tol = 2 (T_g + T_c), \
                 T_g = {:.2} s, T_c = {:.2} s on the fleet clock): {bad:?}",
                spec.delta_t,
                spec.gossip_period(),
                spec.control_period()
            );
        });
    }
}
