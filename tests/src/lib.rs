//! Multi-process test harness.
//!
//! * **Binaries.** Tests run the real daemons as child processes. A test may use
//!   `CARGO_BIN_EXE_*` only for binaries of this package (`gossip-bench`); binaries of other
//!   packages are located next to the test executable (`target/<profile>/`, the parent of
//!   `deps/`) by [`agent_bin`]. `homeward-agent` is a dependency of this package, but cargo does
//!   not build a dependency's binaries, so [`agent_bin`] runs
//!   `cargo build -p homeward-agent --bin homeward-agent` (same profile, same target dir) once
//!   per test process — a no-op when it is up to date, and the guarantee that the binary under
//!   test is never a stale one. Set `HOMEWARD_AGENT_BIN` to test another build.
//! * **Children die with the test.** [`Child`] kills (SIGKILL) and reaps its process on drop,
//!   also while a failing test unwinds; every child's stderr goes to a log file whose tail is
//!   printed when a wait times out.
//! * **Ports** are allocated per test on 127.0.0.1 ([`free_port`]: bind port 0, read, release;
//!   a process-wide set never hands out one port twice). Multicast scouting is off everywhere.
//! * **No sleeps to synchronise.** [`wait_until`] polls a condition until a deadline and
//!   panics with a description (and the children's logs) if it never holds.
//! * **Observer.** [`Observer`] is a small Zenoh peer in the test process that records every
//!   agent's latest status JSON and estimate, and can publish as a rogue.

pub mod station;
pub mod swarm;

use std::collections::{BTreeMap, HashSet};
use std::future::Future;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use homeward_common::ids::{FleetId, RobotId};
use homeward_common::keys;
use homeward_common::wire::{self, Estimate};
use homeward_transport::session::ZenohSettings;
use serde_json::Value;
use zenoh::Session;

/// Generous default deadline for a condition on a loaded 2-core machine.
pub const DEADLINE: Duration = Duration::from_secs(20);

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A name unique to this process and call (`<prefix>-<pid>-<n>`), e.g. a fleet id per test.
pub fn unique(prefix: &str) -> String {
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

/// A free TCP port on 127.0.0.1, never the same twice in this process.
pub fn free_port() -> u16 {
    static GIVEN: OnceLock<Mutex<HashSet<u16>>> = OnceLock::new();
    let given = GIVEN.get_or_init(|| Mutex::new(HashSet::new()));
    loop {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("bind an ephemeral port on 127.0.0.1");
        let mut g = given.lock().unwrap_or_else(|e| e.into_inner());
        if g.insert(port) {
            return port;
        }
    }
}

/// `target/<profile>/`: the parent of the directory holding the running test executable.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let mut dir = exe.parent().expect("executable directory").to_path_buf();
    if dir.file_name().is_some_and(|n| n == "deps") {
        dir.pop();
    }
    dir
}

/// The `homeward-agent` binary, built if needed (see the [crate docs](crate)).
/// `HOMEWARD_AGENT_BIN` overrides.
pub fn agent_bin() -> PathBuf {
    workspace_bin("homeward-agent", "HOMEWARD_AGENT_BIN")
}

/// The `homeward-station` binary, built if needed like [`agent_bin`].
/// `HOMEWARD_STATION_BIN` overrides.
pub fn station_bin() -> PathBuf {
    workspace_bin("homeward-station", "HOMEWARD_STATION_BIN")
}

/// The binary `name` of the workspace package of the same name: `$env_override` if set, else
/// built (once per test process, a no-op when up to date) into `target/<profile>/`, because
/// cargo does not build other packages' binaries for a test.
fn workspace_bin(name: &str, env_override: &str) -> PathBuf {
    static BINS: OnceLock<Mutex<BTreeMap<String, PathBuf>>> = OnceLock::new();
    let bins = BINS.get_or_init(|| Mutex::new(BTreeMap::new()));
    let mut bins = bins.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(bin) = bins.get(name) {
        return bin.clone();
    }
    let bin = if let Some(p) = std::env::var_os(env_override) {
        PathBuf::from(p)
    } else {
        let dir = profile_dir();
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--quiet", "-p", name, "--bin", name]);
        if dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        if let Some(target) = dir.parent() {
            cmd.env("CARGO_TARGET_DIR", target);
        }
        let status = cmd
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .unwrap_or_else(|e| panic!("run cargo build for {name}: {e}"));
        assert!(status.success(), "building {name} failed: {status}");
        let bin = dir.join(name);
        assert!(bin.exists(), "{} is missing after the build", bin.display());
        bin
    };
    bins.insert(name.to_string(), bin.clone());
    bin
}

/// A child process, killed and reaped on drop. Its stderr goes to a log file.
pub struct Child {
    name: String,
    child: std::process::Child,
    log: PathBuf,
    status: Option<ExitStatus>,
}

impl Child {
    /// Spawns `bin args…`, stdout discarded, stderr to `<tmp>/<name>.log`.
    pub fn spawn(name: &str, bin: &Path, args: &[String], env: &[(&str, &str)]) -> Self {
        let log = std::env::temp_dir().join(format!("{}.log", unique(name)));
        let file = std::fs::File::create(&log).expect("create child log");
        let mut cmd = Command::new(bin);
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(file);
        // The children must see only what the test gives them.
        for (k, _) in std::env::vars() {
            if k.starts_with("HOMEWARD_") {
                cmd.env_remove(k);
            }
        }
        cmd.env("RUST_LOG", "info,zenoh=warn");
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {}: {e}", bin.display()));
        Self {
            name: name.to_owned(),
            child,
            log,
            status: None,
        }
    }

    /// The child's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The OS process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends a signal by name (`TERM`, `INT`, `STOP`, `CONT`) with `kill(1)`.
    pub fn signal(&self, sig: &str) {
        let ok = Command::new("kill")
            .args([format!("-{sig}"), self.pid().to_string()])
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(ok, "kill -{sig} {} failed", self.pid());
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        if let Ok(s) = self.child.wait() {
            self.status = Some(s);
        }
    }

    /// The exit status if the process has ended.
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    /// Waits (polling) up to `timeout` for the exit; `None` if still running.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self.try_status() {
                return Some(s);
            }
            if Instant::now() >= end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The child's stderr so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// The last `n` lines of the log.
    pub fn log_tail(&self, n: usize) -> String {
        let log = self.log();
        let lines: Vec<&str> = log.lines().collect();
        lines[lines.len().saturating_sub(n)..].join("\n")
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        if self.try_status().is_none() {
            self.kill();
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(&self.log);
        } else {
            eprintln!("--- {} log kept at {}", self.name, self.log.display());
        }
    }
}

/// Polls `cond` every 25 ms until it returns `Some`, or panics after `deadline` with `what`.
pub async fn wait_until<T>(
    deadline: Duration,
    what: &str,
    mut cond: impl FnMut() -> Option<T>,
) -> T {
    let end = Instant::now() + deadline;
    loop {
        if let Some(v) = cond() {
            return v;
        }
        if Instant::now() >= end {
            panic!("timed out after {deadline:?} waiting for: {what}");
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
}

/// Awaits `fut` with a deadline, panicking with `what`.
pub async fn within<F: Future>(deadline: Duration, what: &str, fut: F) -> F::Output {
    tokio::time::timeout(deadline, fut)
        .await
        .unwrap_or_else(|_| panic!("timed out after {deadline:?}: {what}"))
}

/// A fleet of `homeward-agent --sim` processes on loopback: the first (the seed) listens on a
/// port chosen by the harness, the others listen on `tcp/127.0.0.1:0` and connect to it.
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
    /// Extra `--set` assignments given to every agent.
    pub extra: Vec<String>,
}

impl Fleet {
    /// A fleet with a fresh id and seed port; no agent started yet.
    pub fn new(speedup: f64) -> Self {
        let fleet = FleetId::new(unique("t")).expect("valid fleet id");
        Self {
            fleet,
            seed: format!("tcp/127.0.0.1:{}", free_port()),
            epoch: homeward_transport::clock::wall_unix_now().floor(),
            speedup,
            agents: BTreeMap::new(),
            extra: Vec::new(),
        }
    }

    /// The command line of agent `robot` (index `k` of `n`).
    pub fn args(&self, robot: &str, k: usize, n: usize) -> Vec<String> {
        let mut a: Vec<String> = vec![
            "--sim".into(),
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
            "--set".into(),
            format!("model.fleet_index={k}"),
            "--set".into(),
            format!("model.fleet_size={n}"),
            "--set".into(),
            "status.rate_hz=4".into(),
        ];
        if k == 0 {
            a.extend(["--listen".into(), self.seed.clone()]);
        } else {
            a.extend([
                "--listen".into(),
                "tcp/127.0.0.1:0".into(),
                "--connect".into(),
                self.seed.clone(),
            ]);
        }
        for s in &self.extra {
            a.extend(["--set".into(), s.clone()]);
        }
        a
    }

    /// Starts agents `robots` (the first one is the seed if none runs yet).
    pub fn start(&mut self, robots: &[&str]) {
        let bin = agent_bin();
        let n = robots.len().max(self.agents.len() + robots.len());
        for r in robots {
            let k = self.agents.len();
            let args = self.args(r, k, n);
            let child = Child::spawn(r, &bin, &args, &[]);
            self.agents.insert((*r).to_owned(), child);
        }
    }

    /// The agent process of `robot`.
    pub fn agent(&mut self, robot: &str) -> &mut Child {
        self.agents
            .get_mut(robot)
            .unwrap_or_else(|| panic!("no agent `{robot}`"))
    }

    /// Every agent's log tail, for failure messages.
    pub fn logs(&self) -> String {
        self.agents
            .values()
            .map(|c| format!("--- {} ---\n{}", c.name(), c.log_tail(30)))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Panics (with logs) if an agent has exited.
    pub fn assert_running(&mut self) {
        let mut dead = Vec::new();
        for (r, c) in self.agents.iter_mut() {
            if let Some(s) = c.try_status() {
                dead.push(format!("{r}: {s}"));
            }
        }
        if !dead.is_empty() {
            panic!("agents exited: {dead:?}\n{}", self.logs());
        }
    }
}

/// What the observer has seen.
#[derive(Debug, Default)]
pub struct Seen {
    /// Latest status JSON per robot.
    pub status: BTreeMap<String, Value>,
    /// Latest valid estimate per robot.
    pub estimates: BTreeMap<String, Estimate>,
    /// Estimates decoded per robot.
    pub estimate_count: BTreeMap<String, u64>,
}

/// A Zenoh peer in the test process observing a fleet.
pub struct Observer {
    /// The session (also usable to publish as a rogue).
    pub session: Session,
    seen: Arc<Mutex<Seen>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Observer {
    /// Connects to `seed` (multicast off) and subscribes to the fleet's status and estimates.
    pub async fn connect(fleet: &FleetId, seed: &str) -> Self {
        let settings = ZenohSettings {
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec![seed.to_owned()],
            ..ZenohSettings::default()
        };
        let session = within(
            DEADLINE,
            "observer session",
            homeward_transport::session::open(&settings),
        )
        .await
        .expect("observer session");
        let seen = Arc::new(Mutex::new(Seen::default()));
        let s1 = seen.clone();
        let f1 = fleet.clone();
        let status = session
            .declare_subscriber(keys::agent_status_all(fleet))
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_owned();
                let Some(robot) = keys::parse_robot_from_agent_status_key(&f1, &key) else {
                    return;
                };
                if let Ok(v) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) {
                    s1.lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .status
                        .insert(robot.to_string(), v);
                }
            })
            .await
            .expect("status subscriber");
        let s2 = seen.clone();
        let estimates = session
            .declare_subscriber(keys::estimates_all(fleet))
            .callback(move |sample| {
                if let Ok(e) = wire::decode(&sample.payload().to_bytes()) {
                    let mut g = s2.lock().unwrap_or_else(|e| e.into_inner());
                    *g.estimate_count.entry(e.robot.to_string()).or_insert(0) += 1;
                    g.estimates.insert(e.robot.to_string(), e);
                }
            })
            .await
            .expect("estimate subscriber");
        Self {
            session,
            seen,
            _subs: vec![status, estimates],
        }
    }

    /// Runs `f` on what was seen so far.
    pub fn with<T>(&self, f: impl FnOnce(&Seen) -> T) -> T {
        f(&self.seen.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// The latest status of `robot`.
    pub fn status(&self, robot: &str) -> Option<Value> {
        self.with(|s| s.status.get(robot).cloned())
    }

    /// Clears the recorded statuses (to wait for fresh ones).
    pub fn forget_status(&self) {
        self.seen
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .status
            .clear();
    }
}

/// Helpers over an agent's status JSON.
pub mod status {
    use serde_json::Value;

    /// The peer entry for `peer` in `status`.
    pub fn peer<'a>(status: &'a Value, peer: &str) -> Option<&'a Value> {
        status["peers"]["entries"]
            .as_array()?
            .iter()
            .find(|e| e["robot"] == peer)
    }

    /// Whether `peer` is in the view of the agent that sent `status`.
    pub fn in_view(status: &Value, peer: &str) -> bool {
        self::peer(status, peer).is_some_and(|e| e["in_view"] == true)
    }

    /// The estimate refusal counter `reason`.
    pub fn rejected(status: &Value, reason: &str) -> u64 {
        status["rejected"]["estimate"][reason].as_u64().unwrap_or(0)
    }

    /// Control ticks run.
    pub fn ticks(status: &Value) -> u64 {
        status["control"]["ticks"].as_u64().unwrap_or(0)
    }
}

/// The robot id `s` (panics on an invalid one: test code).
pub fn robot(s: &str) -> RobotId {
    RobotId::new(s).expect("valid robot id")
}

impl Observer {
    /// Waits until the latest status of `robot` satisfies `pred`; on timeout the panic shows
    /// the last status seen.
    pub async fn wait_status(
        &self,
        robot: &str,
        what: &str,
        mut pred: impl FnMut(&Value) -> bool,
    ) -> Value {
        let end = Instant::now() + DEADLINE;
        loop {
            let last = self.status(robot);
            if let Some(s) = last.as_ref().filter(|s| pred(s)) {
                return s.clone();
            }
            if Instant::now() >= end {
                panic!(
                    "timed out after {DEADLINE:?} waiting for {robot}: {what}; last status: {}",
                    last.map_or_else(|| "none".to_owned(), |s| s.to_string())
                );
            }
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }
}
