//! Multi-process test harness.
//!
//! * **Binaries.** Tests run the real daemons as child processes: `homeward-agent`,
//!   `homeward-station` and `homeward-sim robot` (the simulated robot, on the same robot I/O keys
//!   as a robot stack, so every test drives the agent's production path). Binaries of other
//!   packages are located next to the test executable (`target/<profile>/`, the parent of
//!   `deps/`) by [`agent_bin`], [`station_bin`] and [`sim_bin`]. Cargo does not build other
//!   packages' binaries for a test, so the first call in a test process repeats the build that
//!   made the caller — `cargo test --workspace --no-run` under a test, `cargo build --workspace
//!   --bins` under a benchmark binary; same profile, same target dir — a no-op when it is up to
//!   date, and the guarantee that the binary under test is never a stale one. It must be that
//!   workspace-wide build: `cargo build -p <package>` resolves other features (tokio's
//!   `test-util`, a dev-dependency, drops out), which rebuilt Zenoh and everything under it for
//!   each package. `HOMEWARD_AGENT_BIN`, `HOMEWARD_STATION_BIN` and `HOMEWARD_SIM_BIN` test
//!   other builds.
//! * **Children die with the test.** [`Child`] kills (SIGKILL) and reaps its process on drop,
//!   also while a failing test unwinds; every child's stderr goes to a log file whose tail is
//!   printed when a wait times out.
//! * **Ports** are allocated per test on 127.0.0.1 ([`free_port`]: a port below the kernel's
//!   ephemeral range that binds, released for the child; a process-wide set never hands out one
//!   port twice). Outgoing connections take their source ports from the ephemeral range, so
//!   none can take a port between its probe and the child's bind. Multicast scouting is off everywhere.
//! * **No sleeps to synchronise.** [`wait_until`] polls a condition until a deadline and
//!   panics with a description (and the children's logs) if it never holds.
//! * **Observer.** [`Observer`] is a small Zenoh peer in the test process that records every
//!   agent's latest status and estimate, and can publish as a rogue; [`robot_io::RobotStack`]
//!   plays a robot stack (telemetry and nominal out, commands in).

pub mod bench;
pub mod browser;
pub mod fleet;
pub mod forge;
pub mod observer;
pub mod pki;
pub mod robot_io;
pub mod station;
pub mod swarm;

pub use fleet::{robot_args, Fleet};
pub use forge::forged_estimate;
pub use observer::{robot, status, Observer, Seen};

use homeward_sim::launch::{Launched, Stdout};
use std::future::Future;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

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

/// A port on 127.0.0.1 free for TCP and for UDP (QUIC), never the same twice in this process
/// (the shared launcher's, as the demo picks its ports).
pub fn free_port() -> u16 {
    homeward_sim::launch::free_port().expect("a free port on 127.0.0.1 below the ephemeral range")
}

/// `target/<profile>/`: the parent of the directory holding the running test executable.
pub fn profile_dir() -> PathBuf {
    let (mut dir, under_test) = exe_dir();
    if under_test {
        dir.pop();
    }
    dir
}

/// The running executable's directory, and whether it is `deps/`: a test or bench executable
/// lives there (its build was `cargo test` or bench, with dev-dependencies), a binary run by
/// `cargo run` beside it (a plain build).
fn exe_dir() -> (PathBuf, bool) {
    let exe = std::env::current_exe().expect("running executable path");
    let dir = exe.parent().expect("executable directory").to_path_buf();
    let under_test = dir.file_name().is_some_and(|n| n == "deps");
    (dir, under_test)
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

/// The `homeward-sim` binary (simulated robots, the demo), built if needed like [`agent_bin`].
/// `HOMEWARD_SIM_BIN` overrides.
pub fn sim_bin() -> PathBuf {
    workspace_bin("homeward-sim", "HOMEWARD_SIM_BIN")
}

/// The binary `name` of the workspace package of the same name: `$env_override` if set, else
/// `target/<profile>/name`, after the workspace build of the crate docs (once per test process).
fn workspace_bin(name: &str, env_override: &str) -> PathBuf {
    if let Some(p) = std::env::var_os(env_override) {
        return PathBuf::from(p);
    }
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let dir = BUILT.get_or_init(build_workspace_bins);
    let bin = dir.join(name);
    assert!(bin.exists(), "{} is missing after the build", bin.display());
    bin
}

/// Builds the workspace's binaries into [`profile_dir`] the way the running build made it.
fn build_workspace_bins() -> PathBuf {
    let dir = profile_dir();
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(cargo);
    // Build them the way this executable was built, so the build is a no-op.
    if exe_dir().1 {
        cmd.args(["test", "--quiet", "--workspace", "--no-run"]);
    } else {
        cmd.args(["build", "--quiet", "--workspace", "--bins"]);
    }
    if dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    if let Some(target) = dir.parent() {
        cmd.env("CARGO_TARGET_DIR", target);
    }
    // What cargo sets for this test process only: a build script that watches one of these
    // (ring watches CARGO_MANIFEST_DIR) would otherwise rebuild on every alternation between
    // this build and the developer's own.
    for (k, _) in std::env::vars_os() {
        let k = k.to_string_lossy().into_owned();
        let test_only = [
            "CARGO_MANIFEST_",
            "CARGO_PKG_",
            "CARGO_BIN_",
            "CARGO_CRATE_",
        ]
        .iter()
        .any(|p| k.starts_with(p))
            || [
                "CARGO_PRIMARY_PACKAGE",
                "CARGO_TARGET_TMPDIR",
                "CARGO_RUSTC_CURRENT_DIR",
            ]
            .contains(&k.as_str());
        if test_only {
            cmd.env_remove(&k);
        }
    }
    let status = cmd
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .status()
        .unwrap_or_else(|e| panic!("run {cmd:?}: {e}"));
    assert!(status.success(), "{cmd:?} failed: {status}");
    dir
}

/// A child process of a test, launched by the shared launcher: killed and reaped on drop, its
/// stderr in a log file that is removed unless the test panicked.
pub struct Child {
    launched: Launched,
}

impl Child {
    /// Spawns `bin args…`, stdout discarded, stderr to `<tmp>/<name>.log`.
    pub fn spawn(name: &str, bin: &Path, args: &[String], env: &[(&str, &str)]) -> Self {
        let log = std::env::temp_dir().join(format!("{}.log", unique(name)));
        let mut cmd = Command::new(bin);
        cmd.args(args);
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
        let launched = Launched::spawn(name, cmd, log, Stdout::Discard)
            .unwrap_or_else(|e| panic!("spawn {}: {e}", bin.display()));
        Self { launched }
    }

    /// The child's name.
    pub fn name(&self) -> &str {
        self.launched.name()
    }

    /// The OS process id.
    pub fn pid(&self) -> u32 {
        self.launched.pid()
    }

    /// Sends a signal by name (`TERM`, `INT`, `STOP`, `CONT`) with `kill(1)`.
    pub fn signal(&self, sig: &str) {
        let ok = self.launched.signal(sig).unwrap_or(false);
        assert!(ok, "kill -{sig} {} failed", self.pid());
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        self.launched.kill();
    }

    /// The exit status if the process has ended.
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        self.launched.try_status()
    }

    /// Waits (polling) up to `timeout` for the exit; `None` if still running.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        self.launched.wait_timeout(timeout)
    }

    /// Writes every thread's stack of the running child next to its log (with `gdb`, if the
    /// machine has it) and returns where: what a stalled daemon was waiting for.
    pub fn dump_stacks(&mut self) -> Option<PathBuf> {
        if self.try_status().is_some() {
            return None;
        }
        let out = self.launched.log_path().with_extension("stacks.txt");
        let pid = self.pid().to_string();
        let dump = Command::new("timeout")
            .args([
                "60",
                "gdb",
                "-p",
                &pid,
                "-batch",
                "-ex",
                "thread apply all bt 40",
            ])
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&out).ok()?)
            .stderr(Stdio::null())
            .status()
            .ok()?;
        dump.success().then_some(out)
    }

    /// The child's stderr so far.
    pub fn log(&self) -> String {
        self.launched.log()
    }

    /// The last `n` lines of the log.
    pub fn log_tail(&self, n: usize) -> String {
        self.launched.log_tail(n)
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        self.launched.kill();
        let log = self.launched.log_path();
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(log);
        } else {
            eprintln!("--- {} log kept at {}", self.name(), log.display());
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
