//! `homeward-sim drive-study`: Appendix A's differential-drive robot round the rounded square
//! for several handle distances, and its current-limit figures; a table, optionally JSON.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use homeward_sim::campaign::write_json;
use homeward_sim::drive::study::{run_study, StudyConfig, StudyReport};
use homeward_sim::drive::DriveError;
use serde::Serialize;

use crate::{EXIT_FAILURE, EXIT_USAGE};

/// Flags of `drive-study`.
#[derive(Debug, Clone, Args)]
pub struct DriveArgs {
    /// m, handle distances l to compare (repeat the flag; default 0.05, 0.1, 0.2).
    #[arg(long = "handle")]
    pub handles: Vec<f64>,
    /// 1/s, tracking gain K_d of u = K_d (x_d − x).
    #[arg(long)]
    pub k_d: Option<f64>,
    /// s, length of each run (default: one lap, 2π/|ω| = 31.4 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// V·s/rad, wheel-speed gain K_p of (A.4) (default 40).
    #[arg(long)]
    pub k_p: Option<f64>,
    /// A, the current limit I_max of the speed bound (A.14).
    #[arg(long)]
    pub i_max: Option<f64>,
    /// Write the whole report (with 0.1 s traces) as JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn config(args: &DriveArgs) -> StudyConfig {
    let mut cfg = StudyConfig::default();
    if !args.handles.is_empty() {
        cfg.handles.clone_from(&args.handles);
    }
    cfg.k_d = args.k_d.unwrap_or(cfg.k_d);
    cfg.duration = args.duration.unwrap_or(cfg.duration);
    cfg.i_max = args.i_max.unwrap_or(cfg.i_max);
    cfg.params.k_p = args.k_p.unwrap_or(cfg.params.k_p);
    cfg
}

fn print(report: &StudyReport) {
    let c = &report.config;
    println!(
        "rounded square (A.8): alpha {} m, beta {}, omega {} rad/s, K_d {} 1/s, K_p {} V s/rad, {:.1} s, dt {:.1e} s",
        c.path.alpha, c.path.beta, c.path.omega, c.k_d, c.params.k_p, c.duration, c.dt
    );
    println!("| l (m) | RMS error (m) | RMS centre error (m) | RMS yaw rate (rad/s) | mean dV_o/dt (mV/s) | V_o drop (mV) | peak I_t (A) | mean I_t (A) | peak |V| (V) |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in &report.runs {
        println!(
            "| {} | {:.4} | {:.4} | {:.3} | {:.4} | {:.3} | {:.3} | {:.3} | {:.1} |",
            r.handle,
            r.rms_error,
            r.rms_centre_error,
            r.rms_yaw_rate,
            1e3 * r.voltage_rate,
            1e3 * r.voltage_drop,
            r.peak_total_current,
            r.mean_total_current,
            r.peak_armature_voltage
        );
    }
    let l = &report.current_limit;
    println!(
        "current limit: I_max {} A, Gamma {:.4} rad/(s A), K_t/nu {:.4} rad/(s A), droop {:.4}; speed bound (A.14) {:.4} m/s",
        l.i_max, l.gamma, l.speed_per_current, l.droop, l.speed_bound
    );
    println!(
        "  straight at the bound: ||I|| {:.6} A, eta/I {:.4} rad/(s A), speed {:.4} m/s, dV_o/dt {:.4} mV/s",
        l.measured_current_norm,
        l.measured_speed_per_current,
        l.measured_speed,
        1e3 * l.measured_voltage_rate
    );
    let m = &report.dominant_mode;
    println!(
        "battery (A.15): lambda {:.4} 1/s, gamma {:.6}, T [[{:.6}, {:.6}], [{:.6}, {:.6}]]",
        m.lambda,
        m.gamma,
        m.transform[0][0],
        m.transform[0][1],
        m.transform[1][0],
        m.transform[1][1]
    );
    println!(
        "  z1 rate at the limit (A.16) {:.4} mV/s; k_e as (A.18) prints it {:.4} mV/(s A); dominant dV_o/dt at the limit {:.4} mV/s",
        1e3 * m.z1_rate_at_limit,
        1e3 * m.k_e_as_printed,
        1e3 * m.output_rate_at_limit
    );
    let claim = match report.smaller_handle_drains_faster {
        Some(true) => "HOLDS",
        Some(false) => "DOES NOT HOLD",
        None => "not tested (fewer than two handles)",
    };
    println!("Figure A.1 claim, the smaller l the faster V_o declines: {claim}");
}

/// The exit code for a run that could not be made: usage for a bad parameter or step.
pub(super) fn refused(e: &DriveError) -> ExitCode {
    eprintln!("error: {e}");
    let usage = matches!(e, DriveError::Parameter(_) | DriveError::Step { .. });
    ExitCode::from(if usage { EXIT_USAGE } else { EXIT_FAILURE })
}

/// Writes `report` as JSON to `path` if one was given.
pub(super) fn write_out(path: Option<&Path>, report: &impl Serialize) -> Result<(), ExitCode> {
    let Some(path) = path else { return Ok(()) };
    write_json(path, report).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(EXIT_FAILURE)
    })
}

/// Run the subcommand.
pub fn run(args: &DriveArgs) -> ExitCode {
    let cfg = config(args);
    let report = match run_study(&cfg) {
        Ok(r) => r,
        Err(e) => return refused(&e),
    };
    print(&report);
    if let Err(code) = write_out(args.out.as_deref(), &report) {
        return code;
    }
    if report.smaller_handle_drains_faster == Some(false) {
        return ExitCode::from(EXIT_FAILURE);
    }
    ExitCode::SUCCESS
}
