//! `homeward-station log`: print or export the durable event log.
//!
//! Reads the log without modifying it (a running station may be appending), verifies every
//! line's checksum, and prints the good records: a table by default, `--json` the records as
//! JSON lines (without the checksum), `--csv` a CSV file with a header row
//! ([`CSV_HEADER`](crate::eventlog::CSV_HEADER)). Dropped lines are reported on stderr.
//! Exit codes: 0, 1 if output failed, 2 if the file does not exist or cannot be read.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use homeward_common::occupancy::OccupancyEvent;

use crate::eventlog::{csv_row, read_log, LogRecord, CSV_HEADER};
use crate::service::config::default_log_name;
use crate::{EXIT_FAILURE, EXIT_USAGE};

/// Arguments of `homeward-station log`.
#[derive(Debug, Clone, Args)]
pub struct LogArgs {
    /// The log file (default `<state-dir>/homeward-station-<station>.log`).
    #[arg(long, value_name = "FILE")]
    pub path: Option<PathBuf>,
    /// Station id of the default file name.
    #[arg(long, default_value = "station")]
    pub station: String,
    /// Directory of the default file (default the working directory).
    #[arg(long = "state-dir", value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Export as CSV (header row, one row per event).
    #[arg(long, conflicts_with = "json")]
    pub csv: bool,
    /// Print the records as JSON lines.
    #[arg(long)]
    pub json: bool,
}

fn describe(r: &LogRecord) -> (f64, &'static str, &str, String) {
    match &r.event {
        OccupancyEvent::Arrival {
            t,
            robot,
            cycle,
            separation,
        } => (
            *t,
            "arrival",
            robot,
            match separation {
                Some(s) => format!(
                    "cycle {cycle}, {:.3} s after {} (error {:+.3} s{})",
                    s.separation,
                    s.earlier,
                    s.error,
                    if s.first_cycle { ", first cycle" } else { "" }
                ),
                None => format!("cycle {cycle}, first arrival"),
            },
        ),
        OccupancyEvent::Departure {
            t,
            robot,
            time_inside,
            lost,
        } => (
            *t,
            "departure",
            robot,
            format!(
                "after {time_inside:.3} s inside{}",
                if *lost { " (lost from view)" } else { "" }
            ),
        ),
        OccupancyEvent::Overlap { t, robot, inside } => (
            *t,
            "OVERLAP",
            robot,
            format!("entered while {} inside", inside.join(", ")),
        ),
        OccupancyEvent::Queueing {
            t,
            robot,
            waited,
            inside,
        } => (
            *t,
            "QUEUEING",
            robot,
            format!("waited {waited:.3} s while {} inside", inside.join(", ")),
        ),
    }
}

/// Runs the command.
pub fn run(args: &LogArgs) -> ExitCode {
    let path = args.path.clone().unwrap_or_else(|| {
        args.state_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("."))
            .join(default_log_name(&args.station))
    });
    if !path.exists() {
        eprintln!("homeward-station log: `{}` does not exist", path.display());
        return ExitCode::from(EXIT_USAGE);
    }
    let recovered = match read_log(&path) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("homeward-station log: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    if recovered.corrupt_lines > 0 || recovered.torn_tail_bytes > 0 {
        eprintln!(
            "homeward-station log: skipped {} corrupt line(s) and {} byte(s) of torn tail",
            recovered.corrupt_lines, recovered.torn_tail_bytes
        );
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut write = || -> std::io::Result<()> {
        if args.csv {
            writeln!(out, "{CSV_HEADER}")?;
            for r in &recovered.records {
                writeln!(out, "{}", csv_row(r))?;
            }
        } else if args.json {
            for r in &recovered.records {
                writeln!(
                    out,
                    "{}",
                    serde_json::to_string(r).map_err(std::io::Error::other)?
                )?;
            }
        } else {
            writeln!(
                out,
                "{:>6}  {:>12}  {:<9}  {:<16}  details",
                "seq", "t (s)", "kind", "robot"
            )?;
            for r in &recovered.records {
                let (t, kind, robot, details) = describe(r);
                writeln!(
                    out,
                    "{:>6}  {t:>12.3}  {kind:<9}  {robot:<16}  {details}",
                    r.seq
                )?;
            }
        }
        out.flush()
    };
    match write() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("homeward-station log: writing output: {e}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}
