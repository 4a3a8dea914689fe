//! `homeward-station log`: print or export the durable event log.
//!
//! Reads the log without modifying it (a running station may be appending), verifies every
//! line's checksum, and prints the good records: a table by default, `--json` the records as
//! JSON lines (without the checksum), `--csv` a CSV file with a header row
//! ([`CSV_HEADER`](crate::eventlog::CSV_HEADER)). What is wrong with the file is reported on
//! stderr.
//!
//! `--check` verifies instead of printing: every line's checksum, the order of `seq`, gaps,
//! repeats and a bad tail ([`Finding`]), and lists the quarantine file's entries. It prints one
//! line per finding (`--json`: one JSON object per finding) and a summary, and exits 1 if it
//! found anything.
//!
//! Exit codes: 0, 1 if output failed or `--check` found a problem, 2 if the file does not
//! exist or cannot be read.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use homeward_common::occupancy::OccupancyEvent;

use crate::eventlog::{
    csv_row, quarantine_path, read_log, read_quarantine, Finding, LogRecord, Quarantined,
    Recovered, CSV_HEADER,
};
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
    /// Print the records (with `--check`: the findings) as JSON lines.
    #[arg(long)]
    pub json: bool,
    /// Verify the log (checksums, order, gaps, repeats, tail) and exit 1 on any finding.
    #[arg(long, conflicts_with = "csv")]
    pub check: bool,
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
    let (recovered, quarantined) =
        match read_log(&path).and_then(|r| Ok((r, read_quarantine(&path)?))) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("homeward-station log: {e}");
                return ExitCode::from(EXIT_USAGE);
            }
        };
    if args.check {
        return check(&path, &recovered, &quarantined, args.json);
    }
    for f in &recovered.findings {
        eprintln!("homeward-station log: {f}");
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

/// `--check`: one line per finding and per quarantine entry, a summary, exit 1 on a finding.
fn check(
    path: &std::path::Path,
    recovered: &Recovered,
    quarantined: &Quarantined,
    json: bool,
) -> ExitCode {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut findings: Vec<Finding> = recovered.findings.clone();
    // Records quarantined after the last one the log holds are lost too.
    let high = recovered
        .high_water
        .max(recovered.records.last().map_or(0, |r| r.seq));
    if quarantined.high_water() > high {
        findings.push(Finding::Gap {
            from: high + 1,
            to: quarantined.high_water(),
        });
    }
    let lost: u64 = findings.iter().map(Finding::lost_records).sum();
    let mut write = || -> std::io::Result<()> {
        for f in &findings {
            if json {
                writeln!(
                    out,
                    "{}",
                    serde_json::to_string(f).map_err(std::io::Error::other)?
                )?;
            } else {
                writeln!(out, "{}: {f}", path.display())?;
            }
        }
        if !json {
            for q in &quarantined.entries {
                writeln!(
                    out,
                    "{}: quarantined at wall {:.3}: {} record(s) after seq {} (offset {})",
                    quarantine_path(path).display(),
                    q.wall,
                    q.records,
                    q.after_seq,
                    q.offset
                )?;
            }
            let last = recovered.records.last().map_or(0, |r| r.seq);
            writeln!(
                out,
                "{}: {} record(s) good, last seq {last}; {} finding(s): {} lost record(s), {} \
                 corrupt line(s), {} refused record(s), {} byte(s) of bad tail; {} quarantine \
                 entr{}",
                path.display(),
                recovered.records.len(),
                findings.len(),
                lost,
                recovered.corrupt_lines(),
                recovered.refused_records(),
                recovered.torn_tail_bytes(),
                quarantined.entries.len(),
                if quarantined.entries.len() == 1 {
                    "y"
                } else {
                    "ies"
                },
            )?;
        }
        out.flush()
    };
    match write() {
        Ok(()) if findings.is_empty() && quarantined.unreadable_lines == 0 => ExitCode::SUCCESS,
        Ok(()) => ExitCode::from(EXIT_FAILURE),
        Err(e) => {
            eprintln!("homeward-station log: writing output: {e}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}
