//! # homeward-station
//!
//! The charging-station service (`run`: occupancy, the durable arrival log, conflicts,
//! capacity, feeds for dashboards), its log tool (`log`) and the capacity calculator
//! (`capacity`). The library holds what other programs share: the service's configuration,
//! its status and event types, and the event log's format.
//!
//! Exit codes of every subcommand: 0 success, [`EXIT_FAILURE`] (1) when the command ran but
//! its answer is "no" (for example an infeasible schedule), [`EXIT_USAGE`] (2) for invalid
//! arguments or input files.

pub mod capacity_cli;
pub mod dashboard;
pub mod eventlog;
pub mod log_cli;
pub mod router_cli;
pub mod run_cli;
pub mod service;

/// The command ran, but the answer is negative (e.g. a limit is violated) or output failed.
pub const EXIT_FAILURE: u8 = 1;
/// Invalid arguments, parameters or input files.
pub const EXIT_USAGE: u8 = 2;
