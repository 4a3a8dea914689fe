//! Starting fleet processes on this machine: the one launcher of the demo and of the test
//! harness. A [`Launched`] process writes to its own log file, is signalled by name, and is
//! SIGKILLed and reaped when dropped (errors and panics included), so no run leaves children
//! behind. [`free_port`] hands out loopback ports for their endpoints.

use std::collections::HashSet;
use std::fs::File;
use std::io;
use std::net::{TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// A port on 127.0.0.1 free for TCP and for UDP (QUIC) when asked, never the same twice in
/// this process (two endpoints picked back to back must not collide).
///
/// Ports come from below the kernel's ephemeral range: a port from inside it, released until
/// the child binds it, can meanwhile become the source port of any outgoing connection on the
/// machine (a child then fails with "address in use"). Below the range only a listener can
/// take it, and the probe bind sees those.
pub fn free_port() -> io::Result<u16> {
    static GIVEN: OnceLock<Mutex<HashSet<u16>>> = OnceLock::new();
    let given = GIVEN.get_or_init(|| Mutex::new(HashSet::new()));
    let range = listening_ports(ephemeral_floor());
    let span = u32::from(range.end - range.start);
    // Processes that run side by side (test binaries, a demo) start at different places.
    let start = std::process::id() % span;
    let mut g = given.lock().unwrap_or_else(|e| e.into_inner());
    for k in 0..span {
        let port = range.start + ((start + k) % span) as u16;
        if !g.contains(&port) && is_free(port) {
            g.insert(port);
            return Ok(port);
        }
    }
    Err(io::Error::new(
        io::ErrorKind::AddrNotAvailable,
        format!("no free port on 127.0.0.1 in {range:?}"),
    ))
}

/// The first port the kernel hands out to outgoing connections (Linux; 32768, its default,
/// where the setting cannot be read).
fn ephemeral_floor() -> u16 {
    std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(32768)
}

/// Unprivileged ports below `floor`, clear of the registered low ones; if the ephemeral range
/// was moved down so far that little is left, the range above it.
fn listening_ports(floor: u16) -> std::ops::Range<u16> {
    const LOW: u16 = 20000;
    if floor >= LOW + 1000 {
        LOW..floor
    } else {
        floor.max(1024)..u16::MAX
    }
}

fn is_free(port: u16) -> bool {
    TcpListener::bind(("127.0.0.1", port)).is_ok() && UdpSocket::bind(("127.0.0.1", port)).is_ok()
}

/// Where a launched process's standard output goes; its standard error always goes to the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stdout {
    /// Into the log too (the demo keeps everything a child says).
    Log,
    /// Discarded (the daemons log on stderr; the tests read only that).
    Discard,
}

/// A running (or ended) child process with its log file.
#[derive(Debug)]
pub struct Launched {
    name: String,
    child: Child,
    log: PathBuf,
    status: Option<ExitStatus>,
}

impl Launched {
    /// Spawns `cmd` (arguments, environment and process group already set by the caller) with
    /// no stdin and its stderr (and, per `stdout`, its stdout) appended to a new file `log`.
    pub fn spawn(name: &str, mut cmd: Command, log: PathBuf, stdout: Stdout) -> io::Result<Self> {
        let err = File::create(&log)?;
        let out = match stdout {
            Stdout::Log => Stdio::from(err.try_clone()?),
            Stdout::Discard => Stdio::null(),
        };
        let child = cmd.stdin(Stdio::null()).stdout(out).stderr(err).spawn()?;
        Ok(Self {
            name: name.to_owned(),
            child,
            log,
            status: None,
        })
    }

    /// The name it was launched under.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The OS process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Its log file.
    pub fn log_path(&self) -> &Path {
        &self.log
    }

    /// Sends a signal by name (`TERM`, `INT`, `STOP`, `CONT`) with `kill(1)` (std has no safe
    /// signal call); `Ok(false)` when `kill` refused (e.g. the process is gone).
    pub fn signal(&self, sig: &str) -> io::Result<bool> {
        let status = Command::new("kill")
            .args([format!("-{sig}"), self.pid().to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()?;
        Ok(status.success())
    }

    /// SIGKILL and reap (a no-op once it has ended).
    pub fn kill(&mut self) {
        if self.try_status().is_some() {
            return;
        }
        let _ = self.child.kill();
        if let Ok(s) = self.child.wait() {
            self.status = Some(s);
        }
    }

    /// The exit status if the process has ended (reaping it).
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    /// The exit status last seen by [`Self::try_status`], [`Self::kill`] or
    /// [`Self::wait_timeout`] (does not poll).
    pub fn exited(&self) -> Option<ExitStatus> {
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

    /// What it has logged so far (empty if the log cannot be read).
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

impl Drop for Launched {
    fn drop(&mut self) {
        self.kill();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("homeward-launch-{}-{name}.log", std::process::id()))
    }

    #[test]
    fn ports_are_never_handed_out_twice() {
        let ports: HashSet<u16> = (0..20).map(|_| free_port().expect("a port")).collect();
        assert_eq!(ports.len(), 20);
    }

    #[test]
    fn ports_lie_below_the_ephemeral_range() {
        let floor = ephemeral_floor();
        let port = free_port().expect("a port");
        if floor >= 21000 {
            assert!((20000..floor).contains(&port), "{port} not below {floor}");
        }
        assert!(is_free(port), "{port} handed out but taken");
        assert_eq!(listening_ports(40000), 20000..40000);
        assert_eq!(listening_ports(20500), 20500..u16::MAX);
        assert_eq!(listening_ports(80), 1024..u16::MAX);
    }

    #[test]
    fn a_dropped_child_is_killed_and_reaped() {
        let mut cmd = Command::new("sleep");
        cmd.arg("600");
        let child = Launched::spawn("sleeper", cmd, scratch("sleeper"), Stdout::Discard)
            .expect("spawn sleep");
        let pid = child.pid();
        drop(child);
        // Reaped: no process (not even a zombie) has the pid any more.
        assert!(!Path::new(&format!("/proc/{pid}")).exists());
        let _ = std::fs::remove_file(scratch("sleeper"));
    }

    #[test]
    fn output_reaches_the_log_and_signals_end_the_child() {
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "echo out; echo err >&2; exec sleep 600"]);
        let log = scratch("talker");
        let mut child = Launched::spawn("talker", cmd, log.clone(), Stdout::Log).expect("spawn");
        let end = Instant::now() + Duration::from_secs(10);
        while !(child.log().contains("out") && child.log().contains("err")) {
            assert!(Instant::now() < end, "log: {:?}", child.log());
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(child.signal("TERM").expect("kill runs"));
        let status = child.wait_timeout(Duration::from_secs(10)).expect("ended");
        assert!(!status.success());
        assert_eq!(child.log_tail(1), "err");
        let _ = std::fs::remove_file(log);
    }
}
