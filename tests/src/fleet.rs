//! [`Fleet`]: agents on loopback, each with its simulated robot (`homeward-sim robot`, on the
//! robot I/O keys of its agent) — or none, when the test itself plays the robot stack
//! ([`crate::robot_io::RobotStack`]).
//!
//! Topology: the first agent (the seed) listens on a port chosen by the harness, the others
//! listen on their own ports and connect to it; gossip builds the mesh; multicast is off.

use std::collections::BTreeMap;

use homeward_common::ids::FleetId;

use crate::{agent_bin, free_port, sim_bin, unique, Child};

/// The command line of `homeward-sim robot` for `robot`, stepping `rate_hz` times per wall
/// second on the shared clock: a peer that joins the mesh through `connect` (its agent's
/// endpoint, so that its ground truth stays observable while its agent is down), listening on
/// a free loopback port of the same protocol.
pub fn robot_args(
    fleet: &FleetId,
    robot: &str,
    speedup: f64,
    epoch: f64,
    connect: &str,
    rate_hz: f64,
    extra: &[String],
) -> Vec<String> {
    let scheme = connect.split('/').next().unwrap_or("tcp");
    let listen = format!("{scheme}/127.0.0.1:0");
    let mut a: Vec<String> = [
        "robot",
        "--fleet",
        fleet.as_str(),
        "--robot",
        robot,
        "--speedup",
        &speedup.to_string(),
        "--epoch",
        &epoch.to_string(),
        "--listen",
        &listen,
        "--connect",
        connect,
        "--set",
        &format!("rate_hz={rate_hz}"),
        "--set",
        "status_rate_hz=4",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    for s in extra {
        a.extend(["--set".to_owned(), s.clone()]);
    }
    a
}

/// Agents and their simulated robots.
pub struct Fleet {
    /// The fleet id (unique per test).
    pub fleet: FleetId,
    /// The seed's endpoint.
    pub seed: String,
    /// s, Unix time of the fleet clock's zero.
    pub epoch: f64,
    /// The clock's speed-up.
    pub speedup: f64,
    /// The running agents, by robot id.
    pub agents: BTreeMap<String, Child>,
    /// The running simulated robots, by robot id.
    pub robots: BTreeMap<String, Child>,
    /// Each agent's listen port.
    pub ports: BTreeMap<String, u16>,
    /// Extra `--set` assignments given to every agent.
    pub extra: Vec<String>,
    /// Extra `--set` assignments given to every simulated robot.
    pub robot_extra: Vec<String>,
    /// Hz wall, the simulated robots' telemetry rate (each sample is an agent step).
    pub robot_rate_hz: f64,
    seed_port: u16,
}

impl Fleet {
    /// A fleet with a fresh id and seed port; nothing started yet.
    pub fn new(speedup: f64) -> Self {
        let fleet = FleetId::new(unique("t")).expect("valid fleet id");
        let seed_port = free_port();
        Self {
            fleet,
            seed: format!("tcp/127.0.0.1:{seed_port}"),
            epoch: homeward_transport::clock::wall_unix_now().floor(),
            speedup,
            agents: BTreeMap::new(),
            robots: BTreeMap::new(),
            ports: BTreeMap::new(),
            extra: Vec::new(),
            robot_extra: Vec::new(),
            robot_rate_hz: 10.0,
            seed_port,
        }
    }

    /// The command line of agent `robot` (index `k` of `n`) listening on `port`.
    pub fn args(&self, robot: &str, k: usize, n: usize, port: u16) -> Vec<String> {
        let mut a: Vec<String> = vec![
            "--fleet".into(),
            self.fleet.to_string(),
            "--robot".into(),
            robot.into(),
            "--speedup".into(),
            self.speedup.to_string(),
            "--epoch".into(),
            self.epoch.to_string(),
            "--zenoh-cfg".into(),
            "scouting/multicast/enabled:false".into(),
            "--listen".into(),
            format!("tcp/127.0.0.1:{port}"),
            "--set".into(),
            format!("model.fleet_index={k}"),
            "--set".into(),
            format!("model.fleet_size={n}"),
            "--set".into(),
            "status.rate_hz=4".into(),
        ];
        if port != self.seed_port {
            a.extend(["--connect".into(), self.seed.clone()]);
        }
        for s in &self.extra {
            a.extend(["--set".into(), s.clone()]);
        }
        a
    }

    /// Starts agents `robots` (the first one is the seed if none runs yet), without robots.
    pub fn start_agents(&mut self, robots: &[&str]) {
        let bin = agent_bin();
        let n = robots.len().max(self.agents.len() + robots.len());
        for r in robots {
            let k = self.agents.len();
            let port = if self.agents.is_empty() {
                self.seed_port
            } else {
                free_port()
            };
            let args = self.args(r, k, n, port);
            self.agents
                .insert((*r).to_owned(), Child::spawn(r, &bin, &args, &[]));
            self.ports.insert((*r).to_owned(), port);
        }
    }

    /// Starts the simulated robot of the (started) agent `robot`.
    pub fn start_robot(&mut self, robot: &str) {
        let port = *self
            .ports
            .get(robot)
            .unwrap_or_else(|| panic!("no agent `{robot}` to drive"));
        let args = robot_args(
            &self.fleet,
            robot,
            self.speedup,
            self.epoch,
            &format!("tcp/127.0.0.1:{port}"),
            self.robot_rate_hz,
            &self.robot_extra,
        );
        let name = format!("{robot}.robot");
        self.robots.insert(
            robot.to_owned(),
            Child::spawn(&name, &sim_bin(), &args, &[]),
        );
    }

    /// Starts agents `robots` and their simulated robots.
    pub fn start(&mut self, robots: &[&str]) {
        self.start_agents(robots);
        for r in robots {
            self.start_robot(r);
        }
    }

    /// The agent process of `robot`.
    pub fn agent(&mut self, robot: &str) -> &mut Child {
        self.agents
            .get_mut(robot)
            .unwrap_or_else(|| panic!("no agent `{robot}`"))
    }

    /// The simulated robot process of `robot`.
    pub fn robot(&mut self, robot: &str) -> &mut Child {
        self.robots
            .get_mut(robot)
            .unwrap_or_else(|| panic!("no simulated robot `{robot}`"))
    }

    /// The endpoint agent `robot` listens on (a robot stack connects there).
    pub fn endpoint(&self, robot: &str) -> String {
        format!("tcp/127.0.0.1:{}", self.ports[robot])
    }

    /// Every child's log tail, for failure messages.
    pub fn logs(&self) -> String {
        self.agents
            .values()
            .chain(self.robots.values())
            .map(|c| format!("--- {} ---\n{}", c.name(), c.log_tail(30)))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Panics (with logs) if a child has exited.
    pub fn assert_running(&mut self) {
        let mut dead = Vec::new();
        for (r, c) in self.agents.iter_mut().chain(self.robots.iter_mut()) {
            if let Some(s) = c.try_status() {
                dead.push(format!("{r}: {s}"));
            }
        }
        if !dead.is_empty() {
            panic!("children exited: {dead:?}\n{}", self.logs());
        }
    }
}
