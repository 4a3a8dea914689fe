//! `homeward-sim linear`: chapter 4's §4.5.1 (linear battery, charging in place, Algorithm 1)
//! for one seed and one plant: prints the measured guarantees, writes `summary.json` and the
//! Figure 4.2-style plot `linear.svg`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use homeward_sim::linear_fleet::{simulate, LinearRun, LinearSummary};
use homeward_sim::plant::Kinematics;
use homeward_sim::plots;

use crate::{EXIT_FAILURE, EXIT_USAGE};

/// The robot body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Plant {
    /// `ẋ = u`, the chapter's model.
    Single,
    /// A unicycle whose handle point follows `u` (5.44).
    Unicycle,
    /// Appendix A's differential drive with motor dynamics (its position only; the battery
    /// stays the linear model).
    Drive,
}

/// Flags of `linear`.
#[derive(Debug, Clone, Args)]
pub struct LinearArgs {
    /// The robot body.
    #[arg(long, value_enum, default_value_t = Plant::Single)]
    pub plant: Plant,
    /// m, handle distance of the unicycle or differential drive.
    #[arg(long, default_value_t = 0.05)]
    pub handle: f64,
    /// s, simulated time.
    #[arg(long, default_value_t = 2000.0)]
    pub duration: f64,
    /// s, control period.
    #[arg(long, default_value_t = 0.05)]
    pub dt: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// s, the separation of arrivals (§4.5.1: 20).
    #[arg(long)]
    pub delta_t: Option<f64>,
    /// Output folder (summary.json, linear.svg).
    #[arg(long)]
    pub out: PathBuf,
    /// s, gaps below `δ_t` minus this after the first `--warmup` s fail `--check`.
    #[arg(long, default_value_t = 0.5)]
    pub tolerance: f64,
    /// s, arrivals before this are left out of `--check`'s gap test (E_min converging).
    #[arg(long, default_value_t = 300.0)]
    pub warmup: f64,
    /// Exit with 1 when E < E_lb, two robots share the region, or a gap after the warm-up is
    /// below δ_t − tolerance.
    #[arg(long)]
    pub check: bool,
}

pub fn run(args: &LinearArgs) -> ExitCode {
    let kinematics = match args.plant {
        Plant::Single => Kinematics::SingleIntegrator,
        Plant::Unicycle => Kinematics::Unicycle {
            handle: args.handle,
        },
        Plant::Drive => Kinematics::differential_drive(args.handle),
    };
    let mut run = LinearRun::section_4_5_1(kinematics, args.duration, args.seed);
    run.dt = args.dt;
    if let Some(d) = args.delta_t {
        run.params.delta_t = d;
    }
    if !(args.dt > 0.0 && args.duration > 0.0 && args.handle > 0.0) {
        eprintln!("error: --dt, --duration and --handle must be positive");
        return ExitCode::from(EXIT_USAGE);
    }
    let (summary, series) = match simulate(&run) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    print_summary(args, &summary);
    if let Err(e) = write(args, &summary, &series) {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_FAILURE);
    }
    let failed = late_gap_shortfall(&summary, args.warmup, args.tolerance).is_some()
        || summary.min_e < summary.e_lb
        || summary.overlap_steps > 0;
    if args.check && failed {
        eprintln!("check failed");
        return ExitCode::from(EXIT_FAILURE);
    }
    ExitCode::SUCCESS
}

/// The least gap between arrivals after `warmup` s when it is below `δ_t − tolerance`.
pub fn late_gap_shortfall(s: &LinearSummary, warmup: f64, tolerance: f64) -> Option<f64> {
    s.visits
        .windows(2)
        .filter(|w| w[0].arrived >= warmup)
        .map(|w| w[1].arrived - w[0].arrived)
        .reduce(f64::min)
        .filter(|g| *g < s.delta_t - tolerance)
}

fn late_gaps(s: &LinearSummary, warmup: f64) -> Vec<f64> {
    s.visits
        .windows(2)
        .filter(|w| w[0].arrived >= warmup)
        .map(|w| w[1].arrived - w[0].arrived)
        .collect()
}

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.3}"))
}

fn print_summary(args: &LinearArgs, s: &LinearSummary) {
    let late = late_gaps(s, args.warmup);
    let late_min = late.iter().copied().reduce(f64::min);
    let late_median = homeward_sim::linear_fleet::median(&late);
    println!(
        "plant {:?}, {} robots, {} s, delta_t {} s (delta_t,cr {:.2} s), seed {}",
        args.plant, s.robots, s.duration, s.delta_t, s.delta_t_cr, args.seed
    );
    println!(
        "E: min {:.4} V (E_lb {}), max {:.4} V (E_max {}), overshoot {:.4} V in {} of {} visits",
        s.min_e,
        s.e_lb,
        s.max_e,
        s.e_max,
        s.overshoot,
        s.overshooting_visits,
        s.visits.len()
    );
    println!("E_min: min {:.4} V", s.min_e_min);
    println!(
        "arrival gaps: all min {} s median {} s; after {} s min {} s median {} s ({} gaps)",
        fmt(s.min_gap),
        fmt(s.median_gap),
        args.warmup,
        fmt(late_min),
        fmt(late_median),
        late.len()
    );
    let stay = s.stay.map_or_else(
        || "-".into(),
        |[lo, mid, hi]| format!("min {lo:.2} median {mid:.2} max {hi:.2} s"),
    );
    println!(
        "time inside per visit: {stay} ((E_max - E_lb)/k_ch = {:.2} s)",
        s.recharge_time
    );
    let charged: Vec<f64> = s
        .visits
        .iter()
        .filter(|v| v.e_out.is_finite())
        .map(|v| v.e_out - v.e_in)
        .collect();
    println!(
        "charge per visit: median {} V; steps with two robots inside: {}; fallbacks: {}",
        fmt(homeward_sim::linear_fleet::median(&charged)),
        s.overlap_steps,
        s.fallbacks
    );
}

fn write(
    args: &LinearArgs,
    s: &LinearSummary,
    series: &homeward_sim::fleet::Series,
) -> Result<(), String> {
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let json = serde_json::to_string_pretty(s).map_err(|e| e.to_string())?;
    let path = args.out.join("summary.json");
    std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    let title = format!(
        "Chapter 4, section 4.5.1: {:?} plant, {} robots, delta_t {} s",
        args.plant, s.robots, s.delta_t
    );
    plots::linear_run(series, s.e_max, &title, &args.out.join("linear.svg"))
        .map_err(|e| e.to_string())
}
