//! The demo's child processes: started in their own process groups, SIGKILLed and reaped on drop.

use super::*;

/// One child process.
pub(super) struct Proc {
    pub(super) name: String,
    pub(super) child: Option<Child>,
    pub(super) log: PathBuf,
    pub(super) status: Option<ExitStatus>,
    /// The demo asked it to stop (an exit is expected).
    pub(super) stopping: bool,
}

/// Every child of the demo; SIGKILLed and reaped on drop (errors and panics included).
#[derive(Default)]
pub(super) struct Procs {
    pub(super) procs: Vec<Proc>,
}

impl Procs {
    pub(super) fn spawn(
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
    pub(super) fn reap(&mut self) -> Vec<(String, ExitStatus)> {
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

    pub(super) fn running(&self) -> usize {
        self.procs.iter().filter(|p| p.child.is_some()).count()
    }

    /// SIGTERM to every running child (`kill -TERM`: std has no safe signal call).
    pub(super) fn terminate(&mut self) {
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
    pub(super) fn kill_all(&mut self) {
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

    pub(super) fn log_tail(&self, name: &str, lines: usize) -> String {
        let Some(p) = self.procs.iter().find(|p| p.name == name) else {
            return String::new();
        };
        let text = std::fs::read_to_string(&p.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }

    pub(super) fn exit_codes(&self) -> BTreeMap<String, Option<i32>> {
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
