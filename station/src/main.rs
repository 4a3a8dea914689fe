//! `homeward-station`: the charging-station service and operator tools (see the library docs).

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use homeward_station::{capacity_cli, log_cli, router_cli, run_cli, EXIT_USAGE};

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
    /// Print or export (--csv) the station's durable event log, or verify it (--check).
    Log(log_cli::LogArgs),
    /// Run a Zenoh router for a large fleet (robots and stations connect as clients); with
    /// [zenoh.tls] and [access] it enforces who may say what.
    Router(Box<router_cli::RouterArgs>),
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
    if let Command::Router(args) = &cli.command {
        return router_cli::run(args);
    }
    homeward_transport::logging::init_tool();
    match cli.command {
        Command::Capacity(args) => capacity_cli::run(&args),
        Command::Run(args) => run_cli::run(&args),
        Command::Log(args) => log_cli::run(&args),
        Command::Router(args) => router_cli::run(&args),
    }
}
