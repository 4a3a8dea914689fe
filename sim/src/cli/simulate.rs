//! `homeward-sim simulate`: run simulation campaigns (scenarios × seeds) of the FW1 fleet,
//! write per-run CSV/JSON and per-scenario `summary.json`, draw the plots, print the summary.
//!
//! Flags override the scenario (built-in or TOML file); the capacity check ((5.38)–(5.40)) runs
//! before anything starts and refuses `δ_t > δ_t,cr` unless `--allow-infeasible`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use homeward_common::capacity::display_number;
use homeward_sim::campaign::{
    run_campaign, scenario_dir, CampaignConfig, CampaignResult, Progress, ScenarioSummary,
};
use homeward_sim::scenario::{Scenario, BUILT_IN};

use crate::{EXIT_FAILURE, EXIT_USAGE};
use homeward_sim::plots;

/// Flags of `simulate`.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// A built-in scenario (coverage, random_walk, random_walk_obstacles, waypoint) or a TOML
    /// scenario file; repeat the flag to run several scenarios in one campaign.
    #[arg(long = "scenario", value_name = "NAME|FILE.toml", required = true)]
    pub scenarios: Vec<String>,
    /// Number of robots N (default: the scenario's; built-ins 7, waypoint 3).
    #[arg(long)]
    pub robots: Option<usize>,
    /// Number of seeds per scenario.
    #[arg(long, default_value_t = 30)]
    pub seeds: u64,
    /// First seed (seeds are first-seed .. first-seed + seeds).
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// Charging cycles every robot must complete (default: the scenario's, 5).
    #[arg(long)]
    pub cycles: Option<u32>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Desired separation delta_t, s (default: the scenario's).
    #[arg(long, conflicts_with = "delta_t_frac")]
    pub delta_t: Option<f64>,
    /// Desired separation as a fraction of delta_t,cr (5.38), e.g. 0.98.
    #[arg(long)]
    pub delta_t_frac: Option<f64>,
    /// True k_e relative to the model: 0.05 makes the real battery drain 5 % faster.
    #[arg(long)]
    pub mismatch: Option<f64>,
    /// Standard deviation of the voltage-measurement noise, V.
    #[arg(long)]
    pub noise: Option<f64>,
    /// Margin above V_lb of the lowest targeted V_m (agent `v_lb_margin`), V.
    #[arg(long)]
    pub margin: Option<f64>,
    /// Worker threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Run even if delta_t exceeds delta_t,cr (to study the infeasible case).
    #[arg(long)]
    pub allow_infeasible: bool,
    /// Do not write the per-run CSV time series.
    #[arg(long)]
    pub no_csv: bool,
    /// Do not draw the SVG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Exit with 1 when a thesis claim fails (V < V_lb, two robots inside, or an arrival
    /// separation below delta_t − 1 % after the first cycle).
    #[arg(long)]
    pub check: bool,
}

fn load(spec: &str) -> Result<Scenario, String> {
    if BUILT_IN.contains(&spec) {
        return Scenario::built_in(spec).map_err(|e| e.to_string());
    }
    let path = Path::new(spec);
    if !path.exists() {
        return Err(format!(
            "`{spec}` is neither a built-in scenario ({}) nor a file",
            BUILT_IN.join(", ")
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read `{spec}`: {e}"))?;
    let mut s: Scenario = toml::from_str(&text).map_err(|e| format!("`{spec}`: {e}"))?;
    if s.name == Scenario::default().name {
        if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
            s.name = stem.to_string();
        }
    }
    Ok(s)
}

/// Apply the flags to a scenario (flags win over the file).
fn resolve(args: &SimulateArgs, mut s: Scenario) -> Result<Scenario, String> {
    if let Some(n) = args.robots {
        s.robots = n;
    }
    if let Some(c) = args.cycles {
        s.cycles = c;
    }
    if let Some(m) = args.mismatch {
        s.truth.k_e_mismatch = m;
    }
    if let Some(v) = args.noise {
        s.truth.noise_std = v;
    }
    if let Some(m) = args.margin {
        s.agent.v_lb_margin = m;
    }
    if let Some(d) = args.delta_t {
        s.delta_t = d;
    }
    if let Some(f) = args.delta_t_frac {
        if !(f.is_finite() && f > 0.0) {
            return Err(format!("`--delta-t-frac` = {f} must be positive"));
        }
        let cr = s.capacity().map_err(|e| e.to_string())?.delta_t_cr();
        s.delta_t = f * cr;
    }
    s.validate()
        .map_err(|e| format!("scenario `{}`: {e}", s.name))?;
    Ok(s)
}

fn print_summary(s: &ScenarioSummary) {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), display_number);
    println!("scenario {}", s.scenario);
    println!(
        "  robots {}  delta_t {} s  delta_t,cr {} s  runs {} (completed {})",
        s.robots,
        display_number(s.delta_t),
        display_number(s.delta_t_cr),
        s.runs,
        s.runs_completed
    );
    println!(
        "  runs with V < V_lb: {}   min V - V_lb: {} V",
        s.runs_with_voltage_violation,
        display_number(s.min_voltage_margin)
    );
    println!(
        "  station overlaps: {}   queueing: {}",
        s.station_overlaps, s.queueing
    );
    println!(
        "  separation errors after the first cycle: {} pairs, min {} s ({} % of delta_t), median {} s, below -1 %: {}",
        s.separation_error_stats.count,
        opt(s.min_separation_error),
        opt(s.min_relative_separation_error.map(|r| 100.0 * r)),
        opt(s.separation_error_stats.median),
        s.separations_below_tolerance
    );
    println!(
        "  filter fallbacks {}  relaxations {}  mission-QP relaxations {} fallbacks {}",
        s.fallbacks, s.relaxations, s.mission_relaxed, s.mission_fallbacks
    );
    println!(
        "  cycles per run: min {}  robot-steps {}  run time {} s  ({} robot-steps/s per thread)",
        s.cycles.iter().min().copied().unwrap_or(0),
        s.robot_steps,
        display_number(s.timing.run_seconds),
        display_number(s.timing.robot_steps_per_second)
    );
    println!(
        "  thesis claims (no V < V_lb, no overlap, separations >= delta_t - 1 %): {}",
        if s.claims_hold() { "HOLD" } else { "FAIL" }
    );
}

/// The scenarios the flags name, each once, with the flags applied.
fn scenarios_of(args: &SimulateArgs) -> Result<Vec<Scenario>, String> {
    let scenarios = args
        .scenarios
        .iter()
        .map(|spec| load(spec).and_then(|s| resolve(args, s)))
        .collect::<Result<Vec<_>, _>>()?;
    if args.seeds == 0 || args.threads == 0 {
        return Err("`--seeds` and `--threads` must be at least 1".to_owned());
    }
    let mut names: Vec<&str> = scenarios.iter().map(|s| s.name.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    if names.len() != scenarios.len() {
        return Err("two scenarios share a name; give each file a distinct `name`".to_owned());
    }
    Ok(scenarios)
}

/// The capacity check before anything starts ((5.38)–(5.40)): whether a scenario is refused
/// (an infeasible one without `--allow-infeasible`); each violation is said.
fn capacity_refused(args: &SimulateArgs, scenarios: &[Scenario]) -> Result<bool, String> {
    let mut refused = false;
    for s in scenarios {
        let verdict = s
            .capacity_verdict()
            .map_err(|e| format!("scenario `{}`: {e}", s.name))?;
        for v in &verdict.violations {
            let what = if args.allow_infeasible {
                "warning (--allow-infeasible)"
            } else {
                "refused"
            };
            eprintln!(
                "{what}: scenario `{}` with {} robots is infeasible: {} (limit {} s, excess {} s)",
                s.name,
                s.robots,
                v.message,
                display_number(v.bound),
                display_number(v.excess)
            );
        }
        refused |= !verdict.is_feasible() && !args.allow_infeasible;
    }
    Ok(refused)
}

fn print_progress(p: Progress<'_>) {
    let r = p.run;
    eprintln!(
        "[{}/{}] {} seed {}: {:.0} s simulated, {} cycles, min V-V_lb {:.4} V, min sep. error {} s, overlaps {} ({:.1} s)",
        p.done,
        p.total,
        r.scenario,
        r.seed,
        r.duration,
        r.cycles,
        r.min_voltage_margin,
        r.min_separation_error
            .map_or("-".to_string(), |e| format!("{e:.2}")),
        r.station_overlaps,
        p.wall
    );
}

/// A sample run per scenario and the separation errors' box plot; a plot that fails is a
/// warning.
fn write_plots(args: &SimulateArgs, result: &CampaignResult, several: bool) {
    for (run, series) in &result.samples {
        let dir = scenario_dir(&args.out, &run.scenario, several);
        let path = dir.join("sample_run.svg");
        let title = format!(
            "{} (seed {}, {} robots, delta_t {} s)",
            run.scenario,
            run.seed,
            run.robots,
            display_number(run.delta_t)
        );
        if let Err(e) = plots::sample_run(series, &title, &path) {
            eprintln!("warning: {e}");
        }
    }
    let path = args.out.join("separation_errors.svg");
    if let Err(e) = plots::separation_boxplot(&result.summaries, &path) {
        eprintln!("warning: {e}");
    }
}

/// Run the subcommand.
pub fn run(args: &SimulateArgs) -> ExitCode {
    let scenarios = match scenarios_of(args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    match capacity_refused(args, &scenarios) {
        Ok(false) => {}
        Ok(true) => return ExitCode::from(EXIT_FAILURE),
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    }
    let cfg = CampaignConfig {
        scenarios,
        seeds: (args.first_seed..args.first_seed + args.seeds).collect(),
        out: Some(args.out.clone()),
        threads: args.threads,
        csv: !args.no_csv,
    };
    eprintln!(
        "simulating {} run(s) on {} thread(s) into {}",
        cfg.scenarios.len() * cfg.seeds.len(),
        args.threads,
        args.out.display()
    );
    let result = match run_campaign(&cfg, &print_progress) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    if !args.no_plots {
        write_plots(args, &result, cfg.scenarios.len() > 1);
    }
    for s in &result.summaries {
        print_summary(s);
    }
    println!(
        "campaign wall time {} s; outputs in {}",
        display_number(result.wall_seconds),
        args.out.display()
    );
    if args.check && result.summaries.iter().any(|s| !s.claims_hold()) {
        return ExitCode::from(EXIT_FAILURE);
    }
    ExitCode::SUCCESS
}
