//! `homeward-sim drive-return`: Figure A.2, the differential-drive robot patrolling the rounded
//! square under the current-limit and voltage barriers until they send it home, one run per
//! return speed; a table, optionally JSON.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use homeward_sim::drive::patrol::{run_patrols, PatrolConfig, PatrolReport};

use super::drive::{refused, write_out};
use crate::EXIT_FAILURE;

/// Flags of `drive-return`.
#[derive(Debug, Clone, Args)]
pub struct DriveReturnArgs {
    /// m/s, return speeds v_r of (A.18) (repeat the flag; default 0.8 and 1.5, Figure A.2's).
    #[arg(long = "v-r")]
    pub return_speeds: Vec<f64>,
    /// V, both capacitors at the start (default 8.1; V_min is 7.6).
    #[arg(long)]
    pub initial_voltage: Option<f64>,
    /// A, the current limit I_max of (A.10).
    #[arg(long)]
    pub i_max: Option<f64>,
    /// s, a run that has not come home by then is stopped (default 4000).
    #[arg(long)]
    pub max_duration: Option<f64>,
    /// Write the whole report (with 1 s traces) as JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn config(args: &DriveReturnArgs) -> PatrolConfig {
    let mut cfg = PatrolConfig::default();
    if !args.return_speeds.is_empty() {
        cfg.return_speeds.clone_from(&args.return_speeds);
    }
    cfg.initial_voltage = args.initial_voltage.unwrap_or(cfg.initial_voltage);
    cfg.guard.i_max = args.i_max.unwrap_or(cfg.guard.i_max);
    cfg.max_duration = args.max_duration.unwrap_or(cfg.max_duration);
    cfg
}

fn print(report: &PatrolReport) {
    let c = &report.config;
    let g = &c.guard;
    println!(
        "patrol (A.8) then home: l {} m, V0 {} V, V_min {} V, delta {} m, I_max {} A (speed bound (A.14) {:.4} m/s), p_I {} 1/s, p_s {} 1/s, guard every {} s",
        c.handle, c.initial_voltage, g.v_min, g.delta, g.i_max, report.speed_bound, g.p_i, g.p_s, c.guard_period
    );
    println!("| v_r (m/s) | home | return at (s) | end (s) | mean return speed (m/s) | dV_o/dt home (mV/s) | k_e (mV/s) | V_o - V_min at end (mV) | least h_s (mV) | max ||I|| (A) | steps > 1.01 I_max | sent home |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let opt =
        |v: Option<f64>, scale: f64| v.map_or("-".to_owned(), |v| format!("{:.3}", scale * v));
    for r in &report.runs {
        println!(
            "| {} | {} | {} | {:.1} | {} | {} | {:.4} | {:.3} | {:.3} | {:.4} | {} of {} | {} |",
            r.v_r,
            if r.arrived { "yes" } else { "NO" },
            opt(r.return_start, 1.0),
            r.end,
            opt(r.return_speed, 1.0),
            opt(r.return_voltage_rate, 1e3),
            1e3 * r.k_e,
            1e3 * r.margin_at_end,
            1e3 * r.min_h_s,
            r.max_current_norm,
            r.steps_over_limit,
            r.steps,
            r.sent_home
        );
    }
}

/// Run the subcommand: exit 1 when a robot did not come home or came home below `V_min`.
pub fn run(args: &DriveReturnArgs) -> ExitCode {
    let cfg = config(args);
    let report = match run_patrols(&cfg) {
        Ok(r) => r,
        Err(e) => return refused(&e),
    };
    print(&report);
    if let Err(code) = write_out(args.out.as_deref(), &report) {
        return code;
    }
    let kept = report
        .runs
        .iter()
        .all(|r| r.arrived && r.margin_at_end >= 0.0 && r.min_margin >= 0.0);
    if kept {
        ExitCode::SUCCESS
    } else {
        eprintln!("a robot came home below V_min or not at all (see the table)");
        ExitCode::from(EXIT_FAILURE)
    }
}
