//! `homeward-station capacity`: the station-capacity calculator (thesis §5.6, and §4.4.1 for the linear model).
//!
//! Prints the limits of section 5.6 (exponential model) or 4.4.1 (linear model) as an aligned
//! table, or with `--json` the [`CapacityReport`] the station service publishes. A requested
//! `--delta-t` that breaks a limit still prints the report, then says on stderr which limit and
//! by how much, and exits with code 1. Invalid parameters exit with code 2 naming the flag.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use serde::Deserialize;

use homeward_common::battery::{BatteryError, ExponentialBattery, LinearBattery};
use homeward_common::battery::{DischargeOverrides, TABLE_5_1};
use homeward_common::capacity::{
    capacity_report, display_number, CapacityError, CapacityModel, CapacityQuery, CapacityReport,
    FleetDischarge, RobotCapacity, RobotDischarge,
};
use homeward_common::check::ValueError;
use homeward_common::ids::RobotId;
use homeward_common::site::TABLE_5_1_T_CH;

use crate::{EXIT_FAILURE, EXIT_USAGE};

/// Table 5.1 of the thesis (and [`TABLE_5_1`]'s battery): the defaults of the exponential
/// model.
const EXP_T_CH: f64 = TABLE_5_1_T_CH;
const EXP_ROBOTS: u64 = 7;

/// Table 4.1 of the thesis: the defaults of the linear model.
const LIN_K_E: f64 = 0.012;
const LIN_K_CH: f64 = 0.5;
const LIN_E_MAX: f64 = 13.2;
const LIN_E_LB: f64 = 10.0;
const LIN_ROBOTS: u64 = 7;

/// Battery model of the calculation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Model {
    /// Exponential discharge, battery swap or fast charge of `--t-ch` seconds (chapter 5).
    Exponential,
    /// Linear discharge and continuous charging (chapter 4).
    Linear,
}

/// Arguments of `homeward-station capacity`. Missing values default to Table 5.1
/// (exponential) or Table 4.1 (linear) of the thesis.
#[derive(Debug, Clone, Args)]
pub struct CapacityArgs {
    /// Battery model.
    #[arg(long, value_enum, default_value_t = Model::Exponential)]
    pub model: Model,

    /// Discharge rate k_e, 1/s (exponential default 0.0012; linear, energy per second, 0.012).
    #[arg(long = "k-e", value_name = "K_E", allow_negative_numbers = true)]
    pub k_e: Option<f64>,

    /// Exponential: voltage span k_b of the model, V (default 1.1911).
    #[arg(
        long = "k-b",
        value_name = "K_B",
        allow_negative_numbers = true,
        conflicts_with = "fleet"
    )]
    pub k_b: Option<f64>,

    /// Exponential: full voltage V0, V (default 8.1).
    #[arg(
        long,
        value_name = "V0",
        allow_negative_numbers = true,
        conflicts_with = "fleet"
    )]
    pub v0: Option<f64>,

    /// Exponential: lowest voltage on arrival V_lb, V (default 7.2).
    #[arg(
        long = "v-lb",
        value_name = "V_LB",
        allow_negative_numbers = true,
        conflicts_with = "fleet"
    )]
    pub v_lb: Option<f64>,

    /// Exponential: time each robot spends charging T_ch, s (default 25).
    #[arg(
        long = "t-ch",
        value_name = "SECONDS",
        allow_negative_numbers = true,
        conflicts_with = "fleet"
    )]
    pub t_ch: Option<f64>,

    /// Number of robots sharing the station (default 7).
    #[arg(
        long,
        value_name = "N",
        allow_negative_numbers = true,
        conflicts_with = "fleet"
    )]
    pub robots: Option<u64>,

    /// Requested separation between consecutive arrivals delta_t, s: checked against every
    /// limit, and the most robots and the highest V_m it allows are reported.
    #[arg(
        long = "delta-t",
        value_name = "SECONDS",
        allow_negative_numbers = true
    )]
    pub delta_t: Option<f64>,

    /// Linear: charge rate k_ch (default 0.5).
    #[arg(long = "k-ch", value_name = "K_CH", allow_negative_numbers = true)]
    pub k_ch: Option<f64>,

    /// Linear: full charge E_max (default 13.2).
    #[arg(long = "e-max", value_name = "E_MAX", allow_negative_numbers = true)]
    pub e_max: Option<f64>,

    /// Linear: lowest charge on arrival E_lb (default 10).
    #[arg(long = "e-lb", value_name = "E_LB", allow_negative_numbers = true)]
    pub e_lb: Option<f64>,

    /// Exponential, heterogeneous fleet: a TOML file with top-level `v0`, `v_lb`, `t_ch` and
    /// one `[[robot]]` table per robot (`id`, `k_e`, `k_b`, optional `v0`).
    #[arg(long, value_name = "FILE", conflicts_with = "k_e")]
    pub fleet: Option<PathBuf>,

    /// Print the capacity report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// A heterogeneous fleet file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FleetFile {
    /// Common full voltage, V.
    v0: f64,
    /// Common lowest voltage on arrival, V.
    v_lb: f64,
    /// Charging time, s.
    t_ch: f64,
    #[serde(default)]
    robot: Vec<FleetRobot>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FleetRobot {
    id: RobotId,
    k_e: f64,
    k_b: f64,
    /// Must equal the fleet's `v0` when given.
    v0: Option<f64>,
}

/// A refused invocation: the message names the flag or file at fault.
#[derive(Debug)]
struct UsageError(String);

/// Run the subcommand: 0 when feasible, 1 when a limit is violated, 2 on invalid input.
pub fn run(args: &CapacityArgs) -> ExitCode {
    let report = match build_query(args).and_then(|q| compute(args, &q)) {
        Ok(report) => report,
        Err(UsageError(message)) => {
            eprintln!("homeward-station capacity: {message}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let out = if args.json {
        match serde_json::to_string_pretty(&report) {
            Ok(json) => json + "\n",
            Err(err) => {
                eprintln!("homeward-station capacity: cannot serialise the report: {err}");
                return ExitCode::from(EXIT_FAILURE);
            }
        }
    } else {
        render_table(&report)
    };
    if let Err(err) = std::io::stdout().lock().write_all(out.as_bytes()) {
        if err.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("homeward-station capacity: cannot write the report: {err}");
            return ExitCode::from(EXIT_FAILURE);
        }
    }
    if report.feasible {
        ExitCode::SUCCESS
    } else {
        let mut msg = String::from("homeward-station capacity: infeasible schedule:\n");
        for v in &report.violations {
            msg.push_str(&format!("  {v}\n"));
        }
        eprint!("{msg}");
        ExitCode::from(EXIT_FAILURE)
    }
}

/// Flags that belong to one model only.
fn check_model_flags(args: &CapacityArgs) -> Result<(), UsageError> {
    let (given, other): (Vec<(&str, bool)>, &str) = match args.model {
        Model::Exponential => (
            vec![
                ("--k-ch", args.k_ch.is_some()),
                ("--e-max", args.e_max.is_some()),
                ("--e-lb", args.e_lb.is_some()),
            ],
            "linear",
        ),
        Model::Linear => (
            vec![
                ("--k-b", args.k_b.is_some()),
                ("--v0", args.v0.is_some()),
                ("--v-lb", args.v_lb.is_some()),
                ("--t-ch", args.t_ch.is_some()),
                ("--fleet", args.fleet.is_some()),
            ],
            "exponential",
        ),
    };
    match given.iter().find(|(_, set)| *set) {
        Some((flag, _)) => Err(UsageError(format!(
            "{flag} applies only to --model {other}"
        ))),
        None => Ok(()),
    }
}

fn build_query(args: &CapacityArgs) -> Result<CapacityQuery, UsageError> {
    check_model_flags(args)?;
    match args.model {
        Model::Linear => {
            let battery = LinearBattery::new(
                args.k_e.unwrap_or(LIN_K_E),
                args.k_ch.unwrap_or(LIN_K_CH),
                args.e_max.unwrap_or(LIN_E_MAX),
                args.e_lb.unwrap_or(LIN_E_LB),
            )
            .map_err(|e| flag_error(&CapacityError::Battery(e)))?;
            Ok(CapacityQuery::Linear {
                battery,
                robots: args.robots.unwrap_or(LIN_ROBOTS),
                delta_t: args.delta_t,
            })
        }
        Model::Exponential => match &args.fleet {
            None => {
                let given = DischargeOverrides {
                    v0: args.v0,
                    k_b: args.k_b,
                    k_e: args.k_e,
                    v_lb: args.v_lb,
                };
                let d = given.over(TABLE_5_1);
                let battery = d
                    .build()
                    .map_err(|e| flag_error(&CapacityError::Battery(e)))?;
                Ok(CapacityQuery::Exponential {
                    fleet: FleetDischarge::Homogeneous {
                        battery,
                        robots: args.robots.unwrap_or(EXP_ROBOTS),
                    },
                    v_lb: d.v_lb,
                    t_ch: args.t_ch.unwrap_or(EXP_T_CH),
                    delta_t: args.delta_t,
                })
            }
            Some(path) => fleet_query(path, args.delta_t),
        },
    }
}

fn fleet_query(path: &Path, delta_t: Option<f64>) -> Result<CapacityQuery, UsageError> {
    let file_error =
        |what: String| UsageError(format!("invalid --fleet {}: {what}", path.display()));
    let text = std::fs::read_to_string(path)
        .map_err(|e| UsageError(format!("cannot read --fleet {}: {e}", path.display())))?;
    let file: FleetFile = toml::from_str(&text).map_err(|e| file_error(e.to_string()))?;
    let robots = file
        .robot
        .into_iter()
        .map(|r| {
            ExponentialBattery::new(r.v0.unwrap_or(file.v0), r.k_b, r.k_e)
                .map(|battery| RobotDischarge {
                    id: r.id.clone(),
                    battery,
                })
                .map_err(|source| file_error(CapacityError::Robot { id: r.id, source }.to_string()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(CapacityQuery::Exponential {
        fleet: FleetDischarge::Heterogeneous {
            v0: file.v0,
            robots,
        },
        v_lb: file.v_lb,
        t_ch: file.t_ch,
        delta_t,
    })
}

fn compute(args: &CapacityArgs, query: &CapacityQuery) -> Result<CapacityReport, UsageError> {
    capacity_report(query).map_err(|err| match (&args.fleet, &err) {
        (Some(path), CapacityError::Robots { .. }) => UsageError(format!(
            "invalid --fleet {}: it lists no [[robot]] (`robots` must be at least 1)",
            path.display()
        )),
        // Everything but the separation comes from the fleet file.
        (Some(path), e) if !matches!(e, CapacityError::Separation { .. }) => {
            UsageError(format!("invalid --fleet {}: {err}", path.display()))
        }
        _ => flag_error(&err),
    })
}

/// "invalid --k-e: `k_e` = -1: must be finite and > 0".
fn flag_error(err: &CapacityError) -> UsageError {
    let flag = match err {
        CapacityError::Battery(b) => match b {
            BatteryError::Value(ValueError { name, .. })
            | BatteryError::VoltageBelowFloor { name, .. } => {
                format!("--{}", name.replace('_', "-"))
            }
            BatteryError::LowerBoundBelowFloor { .. }
            | BatteryError::LowerBoundAboveFull { .. } => "--v-lb".to_owned(),
            BatteryError::LinearBoundsInverted { .. } => "--e-lb".to_owned(),
        },
        CapacityError::Robots { .. } => "--robots".to_owned(),
        CapacityError::ChargingTime { .. } => "--t-ch".to_owned(),
        CapacityError::Separation { .. } => "--delta-t".to_owned(),
        CapacityError::Robot { .. }
        | CapacityError::V0Mismatch { .. }
        | CapacityError::DuplicateRobot { .. } => "--fleet".to_owned(),
    };
    UsageError(format!("invalid {flag}: {err}"))
}

// ---------------------------------------------------------------------------------------------
// The table
// ---------------------------------------------------------------------------------------------

/// One row: quantity, value, unit, equation.
struct Row(String, String, &'static str, &'static str);

fn row(quantity: impl Into<String>, value: String, unit: &'static str, eq: &'static str) -> Row {
    Row(quantity.into(), value, unit, eq)
}

/// An input, printed exactly as given.
fn input(x: f64) -> String {
    format!("{x}")
}

fn opt(x: Option<f64>, none: &str) -> String {
    x.map(display_number).unwrap_or_else(|| none.to_owned())
}

fn render_rows(rows: &[Row], header: [&str; 4]) -> String {
    let w = |f: fn(&Row) -> usize, h: &str| rows.iter().map(f).max().unwrap_or(0).max(h.len());
    let w0 = w(|r| r.0.chars().count(), header[0]);
    let w1 = w(|r| r.1.chars().count(), header[1]);
    let w2 = w(|r| r.2.chars().count(), header[2]);
    let mut out = String::new();
    let line = |a: &str, b: &str, c: &str, d: &str| {
        format!("  {a:<w0$}  {b:>w1$}  {c:<w2$}  {d}")
            .trim_end()
            .to_owned()
            + "\n"
    };
    out.push_str(&line(header[0], header[1], header[2], header[3]));
    out.push_str(&line(
        &"-".repeat(w0),
        &"-".repeat(w1),
        &"-".repeat(w2),
        &"-".repeat(header[3].len().max(8)),
    ));
    for r in rows {
        out.push_str(&line(&r.0, &r.1, r.2, r.3));
    }
    out
}

fn render_table(report: &CapacityReport) -> String {
    let mut out = String::new();
    let rows = match report.model {
        CapacityModel::Exponential => exponential_rows(report, &mut out),
        CapacityModel::Linear => linear_rows(report, &mut out),
    };
    out.push_str(&render_rows(
        &rows,
        ["quantity", "value", "unit", "equation"],
    ));
    if let Some(per_robot) = &report.per_robot {
        out.push('\n');
        out.push_str(&per_robot_table(report, per_robot));
    }
    out.push('\n');
    out.push_str(&verdict_lines(report));
    out
}

/// The full discharge and the separation it allows: of the neediest robot for a
/// heterogeneous fleet (Remark 9, (5.41)), of every robot otherwise ((5.38)).
fn discharge_rows(report: &CapacityReport, heterogeneous: bool) -> Vec<Row> {
    let mut rows = Vec::new();
    if heterogeneous {
        let id = |x: &Option<RobotId>| x.as_ref().map(|i| i.to_string()).unwrap_or_default();
        rows.push(row(
            "neediest robot A (fastest discharger)",
            id(&report.neediest),
            "",
            "Remark 9",
        ));
        rows.push(row("slowest robot Z", id(&report.slowest), "", "Remark 9"));
        rows.push(row(
            "full discharge T_a,full of A",
            display_number(report.t_a_full),
            "s",
            "(5.19)",
        ));
        rows.push(row(
            "max separation delta_t,cr = (T_a,full,A + T_ch)/N",
            display_number(report.delta_t_cr),
            "s",
            "(5.41)",
        ));
    } else {
        rows.push(row(
            "full discharge T_a,full = T(V0, V_lb)",
            display_number(report.t_a_full),
            "s",
            "(5.19)",
        ));
        rows.push(row(
            "max separation delta_t,cr = (T_a,full + T_ch)/N",
            display_number(report.delta_t_cr),
            "s",
            "(5.38)",
        ));
    }
    rows
}

/// The exponential model's title (into `out`) and rows.
fn exponential_rows(report: &CapacityReport, out: &mut String) -> Vec<Row> {
    let mut rows = Vec::new();
    let heterogeneous = report.per_robot.is_some();
    out.push_str(&format!(
        "Station capacity: exponential battery model (thesis section 5.6), {} {}\n\n",
        report.robots,
        match (heterogeneous, report.robots) {
            (true, _) => "robots with their own k_e, k_b (Remark 9)",
            (false, 1) => "robot",
            (false, _) => "identical robots",
        }
    ));
    rows.push(row("robots N", report.robots.to_string(), "", ""));
    if let Some(v) = report.k_e {
        rows.push(row("discharge rate k_e", input(v), "1/s", "(5.6)"));
    }
    if let Some(v) = report.k_b {
        rows.push(row("model span k_b", input(v), "V", "(5.6)"));
    }
    rows.push(row("full voltage V0", opt(report.v0, "-"), "V", "(5.6)"));
    rows.push(row(
        "lowest arrival voltage V_lb",
        opt(report.v_lb, "-"),
        "V",
        "(5.28)",
    ));
    rows.push(row(
        "charging time T_ch",
        display_number(report.t_ch),
        "s",
        "",
    ));
    rows.extend(discharge_rows(report, heterogeneous));
    rows.push(row(
        if heterogeneous {
            "max charging time T_ch,cr = T_a,full,A/(N-1)"
        } else {
            "max charging time T_ch,cr = T_a,full/(N-1)"
        },
        opt(report.t_ch_cr, "none (N = 1)"),
        "s",
        "(5.40)",
    ));
    if let Some(d) = report.delta_t {
        rows.push(row("requested separation delta_t", input(d), "s", ""));
        rows.push(row(
            if heterogeneous {
                "highest V_m needed V_m,bar (max over robots)"
            } else {
                "highest V_m needed V_m,bar"
            },
            opt(report.v_m_bar, "-"),
            "V",
            "(5.37)",
        ));
        rows.push(row(
            "most robots at delta_t",
            report.max_robots.map(|n| n.to_string()).unwrap_or_default(),
            "",
            "(5.39)",
        ));
    }
    rows
}

/// The linear model's title (into `out`) and rows.
fn linear_rows(report: &CapacityReport, out: &mut String) -> Vec<Row> {
    let mut rows = Vec::new();
    out.push_str(&format!(
        "Station capacity: linear battery model (thesis section 4.4.1), {} {}\n\n",
        report.robots,
        if report.robots == 1 {
            "robot"
        } else {
            "identical robots"
        }
    ));
    rows.push(row("robots n", report.robots.to_string(), "", ""));
    rows.push(row(
        "discharge rate k_e",
        opt(report.k_e, "-"),
        "E/s",
        "(4.6)",
    ));
    rows.push(row(
        "charge rate k_ch",
        opt(report.k_ch, "-"),
        "E/s",
        "(4.6)",
    ));
    rows.push(row("full charge E_max", opt(report.e_max, "-"), "E", ""));
    rows.push(row(
        "lowest arrival charge E_lb",
        opt(report.e_lb, "-"),
        "E",
        "(4.24)",
    ));
    rows.push(row(
        "full discharge (E_max - E_lb)/k_e",
        display_number(report.t_a_full),
        "s",
        "(4.12)",
    ));
    rows.push(row(
        "recharge time (E_max - E_lb)/k_ch",
        display_number(report.t_ch),
        "s",
        "(4.39)",
    ));
    rows.push(row(
        "max separation delta_t,cr",
        display_number(report.delta_t_cr),
        "s",
        "(4.32)",
    ));
    rows.push(row(
        "feasible window for delta_t",
        format!(
            "{} .. {}",
            display_number(report.t_ch),
            display_number(report.delta_t_cr)
        ),
        "s",
        "(4.39)",
    ));
    if let Some(d) = report.delta_t {
        rows.push(row("requested separation delta_t", input(d), "s", ""));
        rows.push(row(
            "highest E_min needed E_m,bar",
            opt(report.e_m_bar, "-"),
            "E",
            "(4.28)",
        ));
        rows.push(row(
            "most robots at delta_t",
            report.max_robots.map(|n| n.to_string()).unwrap_or_default(),
            "",
            "(4.39)",
        ));
    }
    rows
}

/// The per-robot table of a heterogeneous fleet.
fn per_robot_table(report: &CapacityReport, per_robot: &[RobotCapacity]) -> String {
    let mut out = String::new();
    out.push('\n');
    let header = [
        "robot",
        "k_e (1/s)",
        "k_b (V)",
        "T_a,full (s)",
        "V_m,bar (V)",
        "",
    ];
    let cells: Vec<[String; 6]> = per_robot
        .iter()
        .map(|r| {
            let role = if Some(&r.id) == report.neediest.as_ref() {
                "A (neediest)"
            } else if Some(&r.id) == report.slowest.as_ref() {
                "Z (slowest)"
            } else {
                ""
            };
            [
                r.id.to_string(),
                input(r.k_e),
                input(r.k_b),
                display_number(r.t_a_full),
                opt(r.v_m_bar, "-"),
                role.to_owned(),
            ]
        })
        .collect();
    let mut widths = header.map(str::len);
    for c in &cells {
        for (w, cell) in widths.iter_mut().zip(c) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |c: [&str; 6]| {
        format!(
            "  {:<w0$}  {:>w1$}  {:>w2$}  {:>w3$}  {:>w4$}  {}",
            c[0],
            c[1],
            c[2],
            c[3],
            c[4],
            c[5],
            w0 = widths[0],
            w1 = widths[1],
            w2 = widths[2],
            w3 = widths[3],
            w4 = widths[4],
        )
        .trim_end()
        .to_owned()
            + "\n"
    };
    out.push_str(&line(header));
    for c in &cells {
        out.push_str(&line([&c[0], &c[1], &c[2], &c[3], &c[4], &c[5]]));
    }
    out
}

/// The verdict: feasible, or every violated limit.
fn verdict_lines(report: &CapacityReport) -> String {
    let mut out = String::new();
    if report.feasible {
        out.push_str(match report.delta_t {
            Some(_) => "feasible: yes, every limit holds at the requested delta_t\n",
            None => "feasible: yes, the charging-time limits hold (no delta_t requested)\n",
        });
    } else {
        out.push_str("feasible: NO\n");
        for v in &report.violations {
            out.push_str(&format!("  - {v}\n"));
        }
    }
    out
}
