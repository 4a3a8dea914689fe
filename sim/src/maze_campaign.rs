//! The FW2 campaign of thesis §6.7 / Figure 6.12: ES-CBF against the threshold baseline
//! (6.76) at several `τ`, for several return speeds `v_r`, on several mazes × seeds.
//!
//! Output folder: `runs.jsonl` (one [`ExplorationRun`] per line, in job order) and
//! `summary.json` ([`MazeCampaignSummary`]). Every number depends only on the inputs, not on
//! the thread count; `timing` is the only wall-clock field.

use super::campaign::{write_json, CampaignError};
use super::exploration::{run, ExplorationConfig, ExplorationRun, Method};
use super::maze::Maze;
use super::pool;
use serde::{Deserialize, Serialize};
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone)]
pub struct MazeCampaignConfig {
    pub mazes: Vec<Maze>,
    pub seeds: Vec<u64>,
    /// m/s, the return speeds.
    pub return_speeds: Vec<f64>,
    pub methods: Vec<Method>,
    pub exploration: ExplorationConfig,
    pub threads: usize,
    pub out: Option<PathBuf>,
}

/// One method at one return speed, over every maze and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// `"es_cbf"` or `"threshold_<τ>"`.
    pub method: String,
    /// `null` for ES-CBF.
    pub tau: Option<f64>,
    /// m/s.
    pub v_r: f64,
    pub runs: usize,
    /// Runs with an energy on arrival below zero at some return (or stranded).
    pub violations: usize,
    /// J, every energy on arrival.
    pub eoa: Vec<f64>,
    /// J, median energy on arrival.
    pub eoa_median: f64,
    /// Median `|EOA| / E_nom`.
    pub eoa_median_abs_frac: f64,
    /// J, median of the positive energies on arrival (energy brought back unused).
    pub unused_median: f64,
    /// J, the most negative energy on arrival (0 if none).
    pub worst_overdraw: f64,
    /// m², every run's area covered, in job order.
    pub area: Vec<f64>,
    /// Whether each run (same order as `area`) violated the budget.
    pub area_violated: Vec<bool>,
    /// m², median area covered.
    pub area_median: f64,
    /// Sorties cut off by the timeout.
    pub timeouts: u32,
    /// Control steps with the wheel centre inside a wall, summed.
    pub wall_contacts: u64,
    /// Filter fallbacks, summed.
    pub fallbacks: u64,
    /// Paths admitted / extended by SPC / refused while frozen, summed.
    pub admitted: u64,
    pub sequential: u64,
    pub frozen_refusals: u64,
    /// J, least `h_e` over the group.
    pub min_h_e: f64,
    /// Completed returns.
    #[serde(default)]
    pub returns: usize,
    /// Returns whose turning energy exceeded the turning reserve held when they began.
    #[serde(default)]
    pub turning_overruns: usize,
    /// The largest turning energy / turning reserve over the returns (0 if none).
    #[serde(default)]
    pub turning_ratio_max: f64,
    /// Frozen paths replaced by a plan well inside the budget, summed.
    #[serde(default)]
    pub readmitted: u64,
}

/// The claims of §6.7 this campaign checks, measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claims {
    /// ES-CBF had no violation in any run.
    pub es_cbf_no_violation: bool,
    /// ES-CBF's median |EOA| is at most 2 % of `E_nom` at every `v_r`.
    pub es_cbf_eoa_within_2pct: bool,
}

/// Wall-clock figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MazeTiming {
    /// s, wall time of the whole campaign.
    pub wall_seconds: f64,
    /// s, run time summed over runs.
    pub run_seconds: f64,
    /// Control steps per second of run time.
    pub steps_per_second: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MazeCampaignSummary {
    /// J.
    pub e_nom: f64,
    pub mazes: Vec<String>,
    pub seeds: usize,
    pub groups: Vec<MethodSummary>,
    pub claims: Claims,
    pub timing: MazeTiming,
}

/// A campaign's progress, reported as runs finish.
#[derive(Debug, Clone)]
pub struct MazeProgress<'a> {
    pub done: usize,
    pub total: usize,
    pub run: &'a ExplorationRun,
    /// s, this run's wall time.
    pub wall: f64,
}

#[derive(Debug, Clone, Copy)]
struct Job {
    maze: usize,
    v_r: usize,
    method: usize,
    seed: u64,
}

fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Summaries per method and return speed, from runs in job order.
pub fn summarise(
    e_nom: f64,
    runs: &[ExplorationRun],
    methods: &[Method],
    speeds: &[f64],
) -> Vec<MethodSummary> {
    let mut groups = Vec::with_capacity(methods.len() * speeds.len());
    for &v_r in speeds {
        for &method in methods {
            let mine: Vec<&ExplorationRun> = runs
                .iter()
                .filter(|r| r.method == method && r.v_r == v_r)
                .collect();
            let eoa: Vec<f64> = mine.iter().flat_map(|r| r.eoa.iter().copied()).collect();
            let abs: Vec<f64> = eoa.iter().map(|e| e.abs() / e_nom).collect();
            let unused: Vec<f64> = eoa.iter().copied().filter(|e| *e > 0.0).collect();
            let area: Vec<f64> = mine.iter().map(|r| r.area).collect();
            let turning: Vec<(f64, f64)> = mine
                .iter()
                .flat_map(|r| {
                    r.turning_reserved
                        .iter()
                        .copied()
                        .zip(r.turning_used.iter().copied())
                })
                .collect();
            groups.push(MethodSummary {
                method: method.label(),
                tau: match method {
                    Method::EsCbf => None,
                    Method::Threshold { tau } => Some(tau),
                },
                v_r,
                runs: mine.len(),
                violations: mine.iter().filter(|r| r.violated).count(),
                eoa_median: median(&eoa),
                eoa_median_abs_frac: median(&abs),
                unused_median: median(&unused),
                worst_overdraw: eoa.iter().copied().fold(0.0, f64::min),
                eoa,
                area_median: median(&area),
                area_violated: mine.iter().map(|r| r.violated).collect(),
                area,
                timeouts: mine.iter().map(|r| r.timeouts).sum(),
                wall_contacts: mine.iter().map(|r| r.wall_contacts).sum(),
                fallbacks: mine.iter().map(|r| r.fallbacks).sum(),
                admitted: mine.iter().map(|r| r.admitted).sum(),
                sequential: mine.iter().map(|r| r.sequential).sum(),
                frozen_refusals: mine.iter().map(|r| r.frozen_refusals).sum(),
                min_h_e: mine.iter().map(|r| r.min_h_e).fold(f64::INFINITY, f64::min),
                returns: turning.len(),
                turning_overruns: turning.iter().filter(|(r, u)| u > r).count(),
                turning_ratio_max: turning.iter().map(|(r, u)| u / r).fold(0.0, f64::max),
                readmitted: mine.iter().map(|r| r.readmitted).sum(),
            });
        }
    }
    groups
}

/// Every run of the campaign, in the order of its results.
fn jobs(config: &MazeCampaignConfig) -> Vec<Job> {
    let mut jobs = Vec::new();
    for maze in 0..config.mazes.len() {
        for v_r in 0..config.return_speeds.len() {
            for method in 0..config.methods.len() {
                for &seed in &config.seeds {
                    jobs.push(Job {
                        maze,
                        v_r,
                        method,
                        seed,
                    });
                }
            }
        }
    }
    jobs
}

/// Runs `jobs` on the configured threads; the runs in job order and the seconds they took
/// in all. The first failure stops the workers.
fn run_jobs(
    config: &MazeCampaignConfig,
    jobs: &[Job],
    progress: impl Fn(&MazeProgress) + Sync,
) -> Result<(Vec<ExplorationRun>, f64), CampaignError> {
    let total = jobs.len();
    let one = |job: &Job| {
        let maze = &config.mazes[job.maze];
        let mut exploration = config.exploration.clone();
        exploration.homing.v_r = config.return_speeds[job.v_r];
        let t0 = Instant::now();
        run(&exploration, maze, config.methods[job.method], job.seed)
            .map(|r| (r, t0.elapsed().as_secs_f64()))
            .map_err(|source| CampaignError::Exploration {
                maze: maze.name.clone(),
                seed: job.seed,
                source,
            })
    };
    let results = pool::run_all(jobs, config.threads, one, |done, (r, wall)| {
        progress(&MazeProgress {
            done,
            total,
            run: r,
            wall: *wall,
        })
    })
    .map_err(CampaignError::from)?;
    let run_seconds = results.iter().map(|(_, wall)| wall).sum();
    Ok((results.into_iter().map(|(r, _)| r).collect(), run_seconds))
}

/// `runs.jsonl` (one run per line) and `summary.json` into `out`.
fn write_outputs(
    out: &std::path::Path,
    runs: &[ExplorationRun],
    summary: &MazeCampaignSummary,
) -> Result<(), CampaignError> {
    std::fs::create_dir_all(out).map_err(|source| CampaignError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let path = out.join("runs.jsonl");
    let io = |source| CampaignError::Io {
        path: path.clone(),
        source,
    };
    let file = std::fs::File::create(&path).map_err(io)?;
    let mut w = BufWriter::new(file);
    for r in runs {
        let line = serde_json::to_string(r).map_err(|source| CampaignError::Json {
            path: path.clone(),
            source,
        })?;
        writeln!(w, "{line}").map_err(io)?;
    }
    w.flush().map_err(io)?;
    write_json(&out.join("summary.json"), summary)
}

/// Run the campaign, calling `progress` as each run finishes.
pub fn run_maze_campaign(
    config: &MazeCampaignConfig,
    progress: impl Fn(&MazeProgress) + Sync,
) -> Result<MazeCampaignSummary, CampaignError> {
    if config.mazes.is_empty()
        || config.seeds.is_empty()
        || config.return_speeds.is_empty()
        || config.methods.is_empty()
    {
        return Err(CampaignError::Empty);
    }
    let started = Instant::now();
    let (runs, run_seconds) = run_jobs(config, &jobs(config), progress)?;
    let e_nom = config.exploration.homing.e_nom;
    let groups = summarise(e_nom, &runs, &config.methods, &config.return_speeds);
    let es: Vec<&MethodSummary> = groups.iter().filter(|g| g.tau.is_none()).collect();
    let claims = Claims {
        es_cbf_no_violation: !es.is_empty() && es.iter().all(|g| g.violations == 0),
        es_cbf_eoa_within_2pct: !es.is_empty() && es.iter().all(|g| g.eoa_median_abs_frac <= 0.02),
    };
    let steps: u64 = runs.iter().map(|r| r.steps).sum();
    let summary = MazeCampaignSummary {
        e_nom,
        mazes: config.mazes.iter().map(|m| m.name.clone()).collect(),
        seeds: config.seeds.len(),
        groups,
        claims,
        timing: MazeTiming {
            wall_seconds: started.elapsed().as_secs_f64(),
            run_seconds,
            steps_per_second: if run_seconds > 0.0 {
                steps as f64 / run_seconds
            } else {
                0.0
            },
        },
    };
    if let Some(out) = &config.out {
        write_outputs(out, &runs, &summary)?;
    }
    Ok(summary)
}
