//! `homeward-sim`: Homeward's lab. `robot` runs one simulated robot behind the robot I/O keys;
//! `demo` runs a whole fleet (a station, agents and simulated robots) on this machine;
//! `simulate` and `explore` run the thesis's FW1 and FW2 campaigns in one process;
//! `linear` runs chapter 4's §4.5.1; `drive-study` runs Appendix A's differential-drive robot
//! with motor dynamics, `drive-return` its Figure A.2 (current-limit and voltage barriers).
//!
//! Exit codes: 0 success, [`EXIT_FAILURE`] (1) when the command ran but its answer is "no" (a
//! claim failed, a child died), [`EXIT_USAGE`] (2) for invalid arguments or input files.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

/// The command ran, but the answer is negative (e.g. a claim failed) or output failed.
pub const EXIT_FAILURE: u8 = 1;
/// Invalid arguments, parameters or input files.
pub const EXIT_USAGE: u8 = 2;

/// Homeward's lab: simulated robots, the local swarm demo, the thesis campaigns.
#[derive(Debug, Parser)]
#[command(name = "homeward-sim", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// One simulated robot over Zenoh: publishes robot/<robot>/telemetry and .../nominal, obeys
    /// robot/<robot>/command (stopping when a command expires), docks and swaps its battery.
    Robot(Box<cli::robot::RobotArgs>),
    /// Run a whole fleet on this machine: one station, N agents and N simulated robots over
    /// Zenoh on 127.0.0.1, a live table, then report.json and plots (Ctrl-C stops and reports).
    Demo(Box<cli::demo::DemoArgs>),
    /// Simulate FW1 fleet campaigns (scenarios x seeds): CSV/JSON per run, summary.json, SVG plots.
    Simulate(Box<cli::simulate::SimulateArgs>),
    /// FW2 campaign (thesis section 6.7): ES-CBF vs the threshold baseline in generated mazes;
    /// runs.jsonl, summary.json, area and energy-on-arrival plots.
    Explore(Box<cli::explore::ExploreArgs>),
    /// FW1 with true batteries unlike the model (mismatch, spread, noise, ageing, sag), the
    /// online estimator off and on, side by side.
    BatteryCampaign(Box<cli::battery::BatteryArgs>),
    /// Chapter 4's section 4.5.1: linear battery charging in place, h_s/h_ov and Algorithm 1;
    /// prints E, arrival gaps and overshoots, writes summary.json and linear.svg.
    Linear(Box<cli::linear::LinearArgs>),
    /// Appendix A's differential-drive robot with motor dynamics and a two-capacitor battery
    /// round the rounded square for several handle distances l; current-limit figures.
    DriveStudy(Box<cli::drive::DriveArgs>),
    /// Figure A.2: the same robot patrols under the current-limit and voltage barriers until
    /// they send it home, one run per return speed.
    DriveReturn(Box<cli::drive_return::DriveReturnArgs>),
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
    match cli.command {
        // The robot installs its own subscriber from its configuration (`[log]`).
        Command::Robot(args) => cli::robot::run(*args).into(),
        Command::Demo(args) => {
            homeward_transport::logging::init_tool();
            cli::demo::run(&args)
        }
        Command::Simulate(args) => {
            homeward_transport::logging::init_tool();
            cli::simulate::run(&args)
        }
        Command::Explore(args) => {
            homeward_transport::logging::init_tool();
            cli::explore::run(&args)
        }
        Command::BatteryCampaign(args) => {
            homeward_transport::logging::init_tool();
            cli::battery::run(&args)
        }
        Command::Linear(args) => {
            homeward_transport::logging::init_tool();
            cli::linear::run(&args)
        }
        Command::DriveStudy(args) => {
            homeward_transport::logging::init_tool();
            cli::drive::run(&args)
        }
        Command::DriveReturn(args) => {
            homeward_transport::logging::init_tool();
            cli::drive_return::run(&args)
        }
    }
}
