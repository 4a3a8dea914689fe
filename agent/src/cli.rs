//! The command line: the flags every Homeward process shares, turned into configuration
//! overrides (the last layer), and the process entry point with its exit codes.

use clap::Parser;
use homeward_transport::flags::{self, CommonFlags};
use homeward_transport::Exit;

use crate::config::{AgentConfig, ENV_PREFIX};

/// Flags of `homeward-agent`. Each sets a configuration field (docs/reference.md); flags win
/// over `HOMEWARD_*` environment variables, which win over the `--config` file.
#[derive(Debug, Parser)]
#[command(
    name = "homeward-agent",
    version,
    about = "Homeward per-robot daemon: energy-sufficiency safety filter between the robot's \
             mission and its motors, arrival-time gossip over Zenoh"
)]
pub struct Cli {
    #[command(flatten)]
    pub common: CommonFlags,
}

impl Cli {
    /// The merged, validated configuration.
    pub fn load(&self) -> Result<AgentConfig, homeward_transport::ConfigError> {
        self.common.load(ENV_PREFIX, Vec::new())
    }
}

/// The process: parse, load, log, run; returns the exit code.
pub fn main() -> Exit {
    let cli = Cli::parse();
    flags::run(
        "homeward-agent",
        cli.load(),
        cli.common.print_config,
        crate::daemon::run,
    )
}
