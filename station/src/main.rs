//! `homeward-station`: the Homeward charging-station service and operator tools.
//!
//! One subcommand per module; each returns the process [`ExitCode`]:
//! 0 success, [`EXIT_FAILURE`] (1) when the command ran but its answer is "no" (for example an
//! infeasible schedule), [`EXIT_USAGE`] (2) for invalid arguments or input files.
//!
//! Subcommands: `capacity` (the station-capacity calculator, SPEC §1.7).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod capacity_cli;
mod demo;
mod eventlog;
mod explore;
mod log_cli;
mod plots;
mod run_cli;
mod service;
mod simulate;

/// The command ran, but the answer is negative (e.g. a limit is violated) or output failed.
pub const EXIT_FAILURE: u8 = 1;
/// Invalid arguments, parameters or input files.
pub const EXIT_USAGE: u8 = 2;

/// Homeward charging-station service and operator tools.
#[derive(Debug, Parser)]
#[command(name = "homeward-station", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// How many robots a station serves: delta_t,cr, T_ch,cr, V_m,bar and the feasibility of a
    /// requested separation (thesis section 5.6; linear model section 4.4.1).
    Capacity(capacity_cli::CapacityArgs),
    /// Run the charging-station service: occupancy, arrival statistics, durable event log,
    /// status/events feeds, capacity queryable (SIGINT/SIGTERM to stop).
    Run(Box<run_cli::RunArgs>),
    /// Print or export (--csv) the station's durable event log.
    Log(log_cli::LogArgs),
    /// Simulate FW1 fleet campaigns (scenarios x seeds): CSV/JSON per run, summary.json, SVG plots.
    Simulate(Box<simulate::SimulateArgs>),
    /// FW2 campaign (thesis section 6.7): ES-CBF vs the threshold baseline in generated mazes;
    /// runs.jsonl, summary.json, area and energy-on-arrival plots.
    Explore(Box<explore::ExploreArgs>),
    /// Run a whole fleet on this machine: one station and N `homeward-agent --sim` over Zenoh
    /// on 127.0.0.1, a live table, then report.json and plots (Ctrl-C stops and reports).
    Demo(Box<demo::DemoArgs>),
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    // Logs go to stderr so that stdout stays machine-readable (`--json`).
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(err) => {
            // `--help` and `--version` land here too, with exit code 0.
            let _ = err.print();
            return ExitCode::from(u8::try_from(err.exit_code()).unwrap_or(EXIT_USAGE));
        }
    };
    // `run` installs its own subscriber from its configuration (`[log]`).
    if let Command::Run(args) = &cli.command {
        return run_cli::run(args);
    }
    init_tracing();
    match cli.command {
        Command::Capacity(args) => capacity_cli::run(&args),
        Command::Run(args) => run_cli::run(&args),
        Command::Log(args) => log_cli::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Explore(args) => explore::run(&args),
    }
}
