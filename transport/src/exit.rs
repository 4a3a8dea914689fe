//! Process exit codes shared by the daemons, so that systemd units and launchers can tell a
//! configuration mistake (do not restart) from a runtime failure (restart).

/// How a daemon ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Exit {
    /// 0: clean shutdown (signal, or the end of a bounded run).
    Ok = 0,
    /// 1: runtime failure after a valid start (Zenoh session lost, declaration failed, ...).
    Runtime = 1,
    /// 2: invalid configuration or command line, detected before anything started. Same code
    /// as clap's usage errors. Restarting will not help (systemd: `RestartPreventExitStatus=2`).
    Config = 2,
    /// 130: a second SIGINT/SIGTERM arrived during the graceful shutdown; exited at once.
    Interrupted = 130,
}

impl Exit {
    /// The numeric code.
    pub fn code(self) -> i32 {
        self as i32
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(e: Exit) -> Self {
        std::process::ExitCode::from(e as u8)
    }
}
