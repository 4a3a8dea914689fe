//! The demo's child processes: started in their own process groups through the shared
//! launcher ([`homeward_sim::launch`]), SIGKILLed and reaped on drop.

use super::*;
use homeward_sim::launch::{Launched, Stdout};

/// One child process.
pub(super) struct Proc {
    launched: Launched,
    /// The demo asked it to stop (an exit is expected).
    stopping: bool,
}

/// Every child of the demo; each is SIGKILLed and reaped when dropped (errors and panics
/// included).
#[derive(Default)]
pub(super) struct Procs {
    procs: Vec<Proc>,
}

impl Procs {
    pub(super) fn spawn(
        &mut self,
        name: &str,
        program: &Path,
        args: &[&str],
        log: PathBuf,
    ) -> anyhow::Result<()> {
        let mut cmd = Command::new(program);
        cmd.args(args)
            .env_remove("RUST_LOG")
            // Its own process group: a terminal's Ctrl-C reaches the demo only, which stops
            // the children in order.
            .process_group(0);
        let launched = Launched::spawn(name, cmd, log, Stdout::Log)
            .with_context(|| format!("starting {name} (`{}`)", program.display()))?;
        self.procs.push(Proc {
            launched,
            stopping: false,
        });
        Ok(())
    }

    /// Reaps children that exited; returns those that exited unexpectedly.
    pub(super) fn reap(&mut self) -> Vec<(String, ExitStatus)> {
        let mut gone = Vec::new();
        for p in &mut self.procs {
            if let Some(status) = p.launched.try_status() {
                if !p.stopping {
                    // Reported once: from now on its exit is known.
                    p.stopping = true;
                    gone.push((p.launched.name().to_owned(), status));
                }
            }
        }
        gone
    }

    /// Children not seen to exit (by [`Self::reap`] or [`Self::kill_all`]).
    pub(super) fn running(&self) -> usize {
        self.procs
            .iter()
            .filter(|p| p.launched.exited().is_none())
            .count()
    }

    /// SIGTERM to every running child.
    pub(super) fn terminate(&mut self) {
        for p in &mut self.procs {
            if p.launched.exited().is_none() {
                p.stopping = true;
                let _ = p.launched.signal("TERM");
            }
        }
    }

    /// SIGKILL and reap every running child.
    pub(super) fn kill_all(&mut self) {
        for p in &mut self.procs {
            p.stopping = true;
            p.launched.kill();
        }
    }

    pub(super) fn log_tail(&self, name: &str, lines: usize) -> String {
        self.procs
            .iter()
            .find(|p| p.launched.name() == name)
            .map(|p| p.launched.log_tail(lines))
            .unwrap_or_default()
    }

    pub(super) fn exit_codes(&self) -> BTreeMap<String, Option<i32>> {
        self.procs
            .iter()
            .map(|p| {
                let code = p.launched.exited().and_then(|s| s.code());
                (p.launched.name().to_owned(), code)
            })
            .collect()
    }
}
