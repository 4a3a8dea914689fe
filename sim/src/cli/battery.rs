//! `homeward-sim battery-campaign`: the fleet with true batteries that differ from the model
//! (mismatch, spread, noise, ageing, sag), the online estimator off and on, side by side.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use homeward_sim::battery_campaign::{cell, select, Condition, CONDITIONS};
use homeward_sim::campaign::{run_campaign, write_json, CampaignConfig, Progress, ScenarioSummary};
use homeward_sim::scenario::Scenario;

use crate::{EXIT_FAILURE, EXIT_USAGE};

/// Flags of `battery-campaign`.
#[derive(Debug, Clone, Args)]
pub struct BatteryArgs {
    /// Built-in scenarios to run (repeat the flag).
    #[arg(long = "scenario", default_values_t = ["coverage".to_string(), "random_walk".to_string()])]
    pub scenarios: Vec<String>,
    /// Seeds per cell.
    #[arg(long, default_value_t = 20)]
    pub seeds: u64,
    /// Charges every robot completes.
    #[arg(long, default_value_t = 5)]
    pub cycles: u32,
    /// `δ_t` as a share of the true fleet's `δ_t,cr`.
    #[arg(long, default_value_t = 0.95)]
    pub share: f64,
    /// Only these conditions (repeat; default: all).
    #[arg(long = "condition")]
    pub conditions: Vec<String>,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Output folder (`summary.json` per cell and `battery.json`).
    #[arg(long, default_value = "runs/battery")]
    pub out: PathBuf,
}

/// One line of the report: a cell's figures.
fn line(s: &ScenarioSummary) -> String {
    let pct = |n: usize, d: usize| {
        if d == 0 {
            "-".to_string()
        } else {
            format!("{:.1} %", 100.0 * n as f64 / d as f64)
        }
    };
    format!(
        "{}/{} | {:.2} mV | {} of {} ({}) | {}",
        s.runs_with_voltage_violation,
        s.runs,
        1e3 * s.min_voltage_margin,
        s.late_below_tolerance,
        s.late_pairs,
        pct(s.late_below_tolerance, s.late_pairs),
        s.late_min_relative_error
            .map_or("-".to_string(), |e| format!("{:+.2} %", 100.0 * e)),
    )
}

/// Every cell of the campaign: each scenario under each condition, the estimator off then on.
fn cells(args: &BatteryArgs, conditions: &[&Condition]) -> Result<Vec<Scenario>, String> {
    let mut scenarios = Vec::new();
    for name in &args.scenarios {
        let base = Scenario::built_in(name).map_err(|e| format!("--scenario {name}: {e}"))?;
        for c in conditions {
            for on in [false, true] {
                let s = cell(&base, c, on, args.share, args.cycles)
                    .map_err(|e| format!("{name} under {}: {e}", c.name))?;
                scenarios.push(s);
            }
        }
    }
    Ok(scenarios)
}

/// Prints the off/on table of the summaries (in cell order); whether every cell with the
/// estimator on keeps the claims.
fn print_table(summaries: &[ScenarioSummary]) -> bool {
    println!(
        "| scenario | condition | off: runs V<V_lb | least V−V_lb | pairs after cycle 2 below δ_t − 1 % | least | on: runs V<V_lb | least V−V_lb | pairs below | least |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut ok = true;
    for pair in summaries.chunks(2) {
        let [off, on] = pair else { continue };
        let mut parts = on.scenario.splitn(3, '.');
        let (scenario, condition) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
        let claimed = CONDITIONS
            .iter()
            .find(|c| c.name == condition)
            .is_none_or(|c| c.spacing_claimed);
        let mark = if claimed { "" } else { " (energy only)" };
        println!(
            "| {scenario} | {condition}{mark} | {} | {} |",
            line(off),
            line(on)
        );
        ok &= on.runs_with_voltage_violation == 0
            && on.runs_completed == on.runs
            && (!claimed || on.late_below_tolerance as f64 <= 0.01 * on.late_pairs as f64);
    }
    ok
}

/// Run the subcommand.
pub fn run(args: &BatteryArgs) -> ExitCode {
    if args.seeds == 0 || args.threads == 0 || !(args.share > 0.0 && args.share <= 1.0) {
        eprintln!("error: `--seeds` and `--threads` must be at least 1, `--share` in (0, 1]");
        return ExitCode::from(EXIT_USAGE);
    }
    let conditions = select(&args.conditions);
    if conditions.is_empty() {
        let known: Vec<_> = CONDITIONS.iter().map(|c| c.name).collect();
        eprintln!("error: no such condition (known: {})", known.join(", "));
        return ExitCode::from(EXIT_USAGE);
    }
    let scenarios = match cells(args, &conditions) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let cfg = CampaignConfig {
        scenarios,
        seeds: (0..args.seeds).collect(),
        out: Some(args.out.clone()),
        threads: args.threads,
        csv: false,
    };
    let total = cfg.scenarios.len() * cfg.seeds.len();
    eprintln!(
        "battery campaign: {total} runs on {} thread(s) into {}",
        args.threads,
        args.out.display()
    );
    let progress = |p: Progress<'_>| {
        if p.done.is_multiple_of(20) || p.done == p.total {
            eprintln!(
                "[{}/{}] last: {} seed {}",
                p.done, p.total, p.run.scenario, p.run.seed
            );
        }
    };
    let result = match run_campaign(&cfg, &progress) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    let ok = print_table(&result.summaries);
    println!(
        "estimator on: no V < V_lb, and >= 99 % of the pairs after the second cycle within delta_t - 1 % (conditions not marked energy only): {}",
        if ok { "HOLD" } else { "FAIL" }
    );
    println!("campaign wall time {:.1} s", result.wall_seconds);
    if let Err(e) = write_json(&args.out.join("battery.json"), &result.summaries) {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILURE);
    }
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_FAILURE)
    }
}
