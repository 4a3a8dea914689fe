//! `homeward-sim explore`: the FW2 campaign of thesis §6.7 — ES-CBF against the threshold
//! baseline (6.76) in generated mazes — writing `runs.jsonl`, `summary.json` and the plots of
//! Figure 6.12, and printing the comparison.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use homeward_sim::drive::settings::DriveSettings;
use homeward_sim::exploration::{ExplorationConfig, Method, DRIVE_IDLE_CURRENT};
use homeward_sim::maze::Maze;
use homeward_sim::maze_campaign::{
    run_maze_campaign, MazeCampaignConfig, MazeCampaignSummary, MazeProgress,
};

use crate::{EXIT_FAILURE, EXIT_USAGE};
use homeward_sim::plots;

/// Flags of `explore`.
#[derive(Debug, Clone, Args)]
pub struct ExploreArgs {
    /// Output folder.
    #[arg(long, default_value = "runs/explore")]
    pub out: PathBuf,
    /// Seeds per maze, method and return speed.
    #[arg(long, default_value_t = 50)]
    pub seeds: u64,
    /// First seed (seeds are first-seed .. first-seed + seeds).
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    /// A built-in maze (corridors, rooms, cave); repeat for several. Default: all three.
    #[arg(long = "maze", value_name = "NAME")]
    pub mazes: Vec<String>,
    /// Return speed v_r, m/s; repeat for several. Default: 0.1 and 0.5 (thesis §6.7).
    #[arg(long = "v-r", value_name = "M/S")]
    pub return_speeds: Vec<f64>,
    /// Baseline threshold tau (return once the remaining energy share falls to it); repeat.
    /// Default: 0.3, 0.5 and 0.6.
    #[arg(long = "tau")]
    pub taus: Vec<f64>,
    /// Run ES-CBF alone, no baseline.
    #[arg(long, conflicts_with = "taus")]
    pub no_baselines: bool,
    /// Returns to the station per run (default: the config's, 2; with --duration, unlimited).
    #[arg(long)]
    pub sorties: Option<u32>,
    /// s, end every run at this simulated time instead of after its sorties: a fixed-duration
    /// comparison (the return under way at the end is cut off and not counted).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Energy budget E_nom, J (default: the config's, 12000).
    #[arg(long)]
    pub e_nom: Option<f64>,
    /// A TOML file with the run parameters (`ExplorationConfig`; see the README); flags win.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Run on Appendix A's differential drive (1 A idle current), the filter's model its
    /// steady power surface (docs/drive.md), in place of the Scout Mini unicycle.
    #[arg(long)]
    pub drive: bool,
    /// Worker threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Skip the SVG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Print only the summary table, not a line per run.
    #[arg(long)]
    pub quiet: bool,
}

fn usage(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("homeward-sim explore: {message}");
    ExitCode::from(EXIT_USAGE)
}

/// The run parameters: the config file's (or the defaults), the flags over them.
fn exploration_config(args: &ExploreArgs) -> Result<ExplorationConfig, String> {
    let mut exploration = match &args.config {
        None => ExplorationConfig::default(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
            toml::from_str::<ExplorationConfig>(&text)
                .map_err(|e| format!("`{}`: {e}", path.display()))?
        }
    };
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(format!(
                "--duration {d}: must be a positive number of seconds"
            ));
        }
        exploration.duration = Some(d);
        exploration.sorties = u32::MAX;
    }
    if let Some(n) = args.sorties {
        if n == 0 {
            return Err("--sorties must be at least 1".to_owned());
        }
        exploration.sorties = n;
    }
    if let Some(e) = args.e_nom {
        exploration.homing.e_nom = e;
    }
    if args.drive {
        let plant = DriveSettings {
            idle_current: DRIVE_IDLE_CURRENT,
            ..DriveSettings::APPENDIX_A
        };
        exploration = exploration
            .on_the_drive(plant)
            .map_err(|e| format!("--drive: {e}"))?;
    }
    Ok(exploration)
}

/// The built-in mazes the flags name (all three by default).
fn chosen_mazes(args: &ExploreArgs) -> Result<Vec<Maze>, String> {
    let builtin = Maze::builtin();
    if args.mazes.is_empty() {
        return Ok(builtin);
    }
    args.mazes
        .iter()
        .map(|name| {
            builtin
                .iter()
                .find(|m| &m.name == name)
                .cloned()
                .ok_or_else(|| {
                    let names: Vec<&str> = builtin.iter().map(|m| m.name.as_str()).collect();
                    format!("unknown maze `{name}` (built-in: {})", names.join(", "))
                })
        })
        .collect()
}

/// The whole campaign, every combination validated before the first run: an unstable `v_r`
/// or a bad `τ` is a usage error naming the value, not a failure an hour in.
fn campaign_config(args: &ExploreArgs) -> Result<MazeCampaignConfig, String> {
    let exploration = exploration_config(args)?;
    let mazes = chosen_mazes(args)?;
    let return_speeds = if args.return_speeds.is_empty() {
        vec![0.1, 0.5]
    } else {
        args.return_speeds.clone()
    };
    let taus = if args.no_baselines {
        Vec::new()
    } else if args.taus.is_empty() {
        vec![0.3, 0.5, 0.6]
    } else {
        args.taus.clone()
    };
    let mut methods = vec![Method::EsCbf];
    methods.extend(taus.iter().map(|&tau| Method::Threshold { tau }));
    if args.seeds == 0 {
        return Err("--seeds must be at least 1".to_owned());
    }
    for &v_r in &return_speeds {
        let mut cfg = exploration.clone();
        cfg.homing.v_r = v_r;
        let st = cfg
            .homing_params(mazes[0].station)
            .validate()
            .map_err(|e| format!("--v-r {v_r}: {e}"))?;
        eprintln!(
            "v_r {v_r} m/s: Lemma 12 holds (v_r <= sqrt(m0/m2) = {:.3} <= u_max = {}); \
             power disturbance margin Delta_p* (6.28) = {:.1} W; return priced at {:.1} J/m",
            st.v_star, st.u_max, st.disturbance_margin, st.per_metre
        );
    }
    for m in &methods {
        m.policy().validate().map_err(|e| format!("--tau: {e}"))?;
    }
    Ok(MazeCampaignConfig {
        mazes,
        seeds: (args.first_seed..args.first_seed + args.seeds).collect(),
        return_speeds,
        methods,
        exploration,
        threads: args.threads.max(1),
        out: Some(args.out.clone()),
    })
}

/// One line per run (or every 50 runs with `quiet`).
fn print_progress(quiet: bool, p: &MazeProgress) {
    let r = p.run;
    if quiet {
        if p.done.is_multiple_of(50) || p.done == p.total {
            eprintln!("[{}/{}]", p.done, p.total);
        }
        return;
    }
    let eoa: Vec<String> = r.eoa.iter().map(|e| format!("{e:.0}")).collect();
    eprintln!(
        "[{}/{}] {:<9} {:<14} v_r {:.2} seed {:>3}: EOA [{}] J{} area {:.0} m2 ({:.1} s)",
        p.done,
        p.total,
        r.maze,
        r.method.label(),
        r.v_r,
        r.seed,
        eoa.join(", "),
        if r.violated { " VIOLATED" } else { "" },
        r.area,
        p.wall
    );
}

/// Figure 6.12's plots into the output folder.
fn write_plots(summary: &MazeCampaignSummary, out: &std::path::Path) -> Result<(), String> {
    for (name, result) in [
        (
            "area.svg",
            plots::area_boxplot(summary, &out.join("area.svg")),
        ),
        (
            "eoa.svg",
            plots::eoa_histograms(summary, &out.join("eoa.svg")),
        ),
    ] {
        result.map_err(|e| format!("plot {name}: {e}"))?;
    }
    Ok(())
}

/// Run the campaign; exit 0 when ES-CBF's claims hold, 1 when they do not.
pub fn run(args: &ExploreArgs) -> ExitCode {
    let config = match campaign_config(args) {
        Ok(c) => c,
        Err(message) => return usage(message),
    };
    let total =
        config.mazes.len() * config.seeds.len() * config.return_speeds.len() * config.methods.len();
    eprintln!(
        "explore: {} maze(s) x {} seed(s) x {} v_r x {} method(s) = {total} runs on {} thread(s) -> {}",
        config.mazes.len(),
        config.seeds.len(),
        config.return_speeds.len(),
        config.methods.len(),
        config.threads,
        args.out.display()
    );
    let summary = match run_maze_campaign(&config, |p: &MazeProgress| print_progress(args.quiet, p))
    {
        Ok(s) => s,
        Err(e) => {
            eprintln!("homeward-sim explore: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    print_summary(&summary);
    if !args.no_plots {
        if let Err(e) = write_plots(&summary, &args.out) {
            eprintln!("homeward-sim explore: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    }
    println!(
        "wrote {}/summary.json, runs.jsonl{}",
        args.out.display(),
        if args.no_plots {
            ""
        } else {
            ", area.svg, eoa.svg"
        }
    );
    if summary.claims.es_cbf_no_violation && summary.claims.es_cbf_eoa_within_2pct {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_FAILURE)
    }
}

fn print_summary(s: &MazeCampaignSummary) {
    println!(
        "E_nom {:.0} J, mazes {}, {} seed(s); EOA = E_nom - E on arrival",
        s.e_nom,
        s.mazes.join(", "),
        s.seeds
    );
    println!(
        "{:<14} {:>5} {:>5} {:>10} {:>12} {:>13} {:>13} {:>13} {:>10} {:>10} {:>9} {:>11}",
        "method",
        "v_r",
        "runs",
        "violations",
        "|EOA|/E_nom",
        "median EOA J",
        "unused J",
        "worst EOA J",
        "area m2",
        "min h_e J",
        "returns",
        "turn>res"
    );
    for g in &s.groups {
        println!(
            "{:<14} {:>5.2} {:>5} {:>10} {:>11.2}% {:>13.0} {:>13.0} {:>13.0} {:>10.0} {:>10.1} {:>9} {:>11}",
            g.method,
            g.v_r,
            g.runs,
            g.violations,
            100.0 * g.eoa_median_abs_frac,
            g.eoa_median,
            g.unused_median,
            g.worst_overdraw,
            g.area_median,
            g.min_h_e,
            g.returns,
            g.turning_overruns
        );
    }
    println!(
        "claims: ES-CBF no violation: {}; ES-CBF median |EOA| <= 2 % of E_nom: {}",
        s.claims.es_cbf_no_violation, s.claims.es_cbf_eoa_within_2pct
    );
    println!(
        "timing: {:.1} s wall, {:.0} control steps/s per thread",
        s.timing.wall_seconds, s.timing.steps_per_second
    );
}
