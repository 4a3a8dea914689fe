//! Campaigns: scenarios × seeds, run on a few threads, each run writing its CSV time series
//! and `run.json`, each scenario a `summary.json`.
//!
//! Layout of the output folder `out`:
//! * one scenario: `out/seed-000/run.csv`, `out/seed-000/run.json`, …, `out/summary.json`;
//! * several: the same under `out/<scenario>/`, and `out/summary.json` listing them all
//!   (`{"scenarios": [...]}`).
//!
//! Runs are independent and every number in `run.json` depends only on the scenario and the
//! seed, so results do not depend on the thread count. Wall times (in `summary.json`'s
//! `timing`) are the only non-deterministic outputs.

use super::fleet::{Fleet, RunSummary, Series, SimError};
use super::pool::{self, PoolError};
use super::scenario::Scenario;
use homeward_common::occupancy::ErrorStats;
use serde::{Deserialize, Serialize};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a campaign failed.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("scenario `{scenario}`, seed {seed}: {source}")]
    Run {
        scenario: String,
        seed: u64,
        #[source]
        source: SimError,
    },
    #[error("maze `{maze}`, seed {seed}: {source}")]
    Exploration {
        maze: String,
        seed: u64,
        #[source]
        source: super::exploration::ExplorationError,
    },
    #[error("cannot write `{path}`: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode `{path}`: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("a campaign needs at least one scenario and one seed")]
    Empty,
    #[error("a worker thread panicked")]
    Worker,
}

impl From<PoolError<CampaignError>> for CampaignError {
    fn from(e: PoolError<CampaignError>) -> Self {
        match e {
            PoolError::Job(e) => e,
            PoolError::Worker => CampaignError::Worker,
        }
    }
}

/// What to run and where to write it.
#[derive(Debug, Clone)]
pub struct CampaignConfig {
    pub scenarios: Vec<Scenario>,
    /// The seeds, e.g. `0..30`.
    pub seeds: Vec<u64>,
    /// Output folder (`None`: run without writing anything).
    pub out: Option<PathBuf>,
    /// Worker threads (at least 1).
    pub threads: usize,
    /// Write the per-run CSV time series.
    pub csv: bool,
}

/// A campaign's progress, reported as runs finish.
#[derive(Debug, Clone)]
pub struct Progress<'a> {
    pub done: usize,
    pub total: usize,
    pub run: &'a RunSummary,
    /// s, wall time of this run.
    pub wall: f64,
}

/// Wall-clock figures (the only non-deterministic part of a summary).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// s, wall time of the scenario's runs (sum over runs, i.e. CPU-seconds of simulation).
    pub run_seconds: f64,
    /// Robot-steps per second of run time (per thread).
    pub robot_steps_per_second: f64,
}

/// The campaign summary of one scenario (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSummary {
    pub scenario: String,
    pub robots: usize,
    /// s.
    pub delta_t: f64,
    /// s, `δ_t,cr` (5.38).
    pub delta_t_cr: f64,
    pub seeds: Vec<u64>,
    pub runs: usize,
    /// Runs in which every robot completed the scenario's cycles.
    pub runs_completed: usize,
    pub runs_with_voltage_violation: usize,
    /// V, least `V − V_lb` seen in any run.
    pub min_voltage_margin: f64,
    /// s, least `ΔT − δ_t` over consecutive arrivals after the first cycle, any run.
    pub min_separation_error: Option<f64>,
    /// `min_separation_error / δ_t`.
    pub min_relative_separation_error: Option<f64>,
    /// Pairs with `ΔT < δ_t − 1 %` (the thesis's claim says none).
    pub separations_below_tolerance: usize,
    /// Every such error, s, run by run (for Figure 5.9).
    pub separation_errors: Vec<f64>,
    pub separation_error_stats: ErrorStats,
    /// Pairs whose later arrival is that robot's third or later, and those of them more than
    /// 1 % of the run's own `δ_t` short.
    #[serde(default)]
    pub late_pairs: usize,
    #[serde(default)]
    pub late_below_tolerance: usize,
    /// Least `(ΔT − δ_t)/δ_t` over those pairs, any run.
    #[serde(default)]
    pub late_min_relative_error: Option<f64>,
    /// Times two robots were inside at once, summed over runs.
    pub station_overlaps: u64,
    pub queueing: u64,
    /// Agent-filter fallbacks and relaxations, summed over runs.
    pub fallbacks: u64,
    pub relaxations: u64,
    /// First-QP (mission) relaxations and fallbacks, summed over runs.
    pub mission_relaxed: u64,
    pub mission_fallbacks: u64,
    /// Charging cycles completed per run (fewest over robots).
    pub cycles: Vec<u32>,
    /// m, least distance between two robots outside the station, any run.
    pub min_robot_distance: f64,
    pub robot_steps: u64,
    /// s, simulated time summed over runs.
    pub simulated_seconds: f64,
    pub timing: Timing,
}

impl ScenarioSummary {
    fn of(scenario: &Scenario, runs: &[(RunSummary, f64)]) -> Self {
        let errors: Vec<f64> = runs
            .iter()
            .flat_map(|(r, _)| r.separation_errors.iter().copied())
            .collect();
        let min_err = errors.iter().copied().min_by(f64::total_cmp);
        let tol = -0.01 * scenario.delta_t;
        let robot_steps: u64 = runs.iter().map(|(r, _)| r.robot_steps).sum();
        let wall: f64 = runs.iter().map(|(_, w)| w).sum();
        let delta_t_cr = runs.first().map_or(f64::NAN, |(r, _)| r.delta_t_cr);
        let late: Vec<f64> = runs
            .iter()
            .flat_map(|(r, _)| r.late_separation_errors.iter().map(|e| e / r.delta_t))
            .collect();
        Self {
            scenario: scenario.name.clone(),
            robots: scenario.robots,
            delta_t: scenario.delta_t,
            delta_t_cr,
            seeds: runs.iter().map(|(r, _)| r.seed).collect(),
            runs: runs.len(),
            runs_completed: runs.iter().filter(|(r, _)| r.completed).count(),
            runs_with_voltage_violation: runs.iter().filter(|(r, _)| r.voltage_violation).count(),
            min_voltage_margin: runs
                .iter()
                .map(|(r, _)| r.min_voltage_margin)
                .fold(f64::INFINITY, f64::min),
            min_separation_error: min_err,
            min_relative_separation_error: min_err.map(|e| e / scenario.delta_t),
            separations_below_tolerance: errors.iter().filter(|e| **e < tol).count(),
            separation_error_stats: ErrorStats::of(errors.iter().copied()),
            separation_errors: errors,
            late_pairs: late.len(),
            late_below_tolerance: late.iter().filter(|e| **e < -0.01).count(),
            late_min_relative_error: late.iter().copied().min_by(f64::total_cmp),
            station_overlaps: runs.iter().map(|(r, _)| r.station_overlaps).sum(),
            queueing: runs.iter().map(|(r, _)| r.queueing).sum(),
            fallbacks: runs.iter().map(|(r, _)| r.fallbacks).sum(),
            relaxations: runs.iter().map(|(r, _)| r.relaxations).sum(),
            mission_relaxed: runs.iter().map(|(r, _)| r.mission_relaxed).sum(),
            mission_fallbacks: runs.iter().map(|(r, _)| r.mission_fallbacks).sum(),
            cycles: runs.iter().map(|(r, _)| r.cycles).collect(),
            min_robot_distance: runs
                .iter()
                .map(|(r, _)| r.min_robot_distance)
                .fold(f64::INFINITY, f64::min),
            robot_steps,
            simulated_seconds: runs.iter().map(|(r, _)| r.duration).sum(),
            timing: Timing {
                run_seconds: wall,
                robot_steps_per_second: if wall > 0.0 {
                    robot_steps as f64 / wall
                } else {
                    f64::NAN
                },
            },
        }
    }

    /// The thesis's three claims hold (section 5.7): no `V < V_lb`, never two robots inside,
    /// every consecutive arrival after the first cycle at least `δ_t − 1 %` apart, and every
    /// run completed its cycles.
    pub fn claims_hold(&self) -> bool {
        self.runs_with_voltage_violation == 0
            && self.station_overlaps == 0
            && self.separations_below_tolerance == 0
            && self.runs_completed == self.runs
    }
}

/// Everything a campaign produced.
#[derive(Debug, Clone)]
pub struct CampaignResult {
    pub summaries: Vec<ScenarioSummary>,
    /// Per scenario, the first seed's run and time series (for Figures 5.6 / 5.8).
    pub samples: Vec<(RunSummary, Series)>,
    /// s, wall time of the whole campaign.
    pub wall_seconds: f64,
}

/// The folder of a scenario's outputs.
pub fn scenario_dir(out: &Path, scenario: &str, several: bool) -> PathBuf {
    if several {
        out.join(scenario)
    } else {
        out.to_path_buf()
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CampaignError + '_ {
    move |source| CampaignError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Write `value` as pretty JSON to `path`.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), CampaignError> {
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let mut w = BufWriter::new(file);
    serde_json::to_writer_pretty(&mut w, value).map_err(|source| CampaignError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    w.write_all(b"\n").map_err(io_err(path))?;
    w.flush().map_err(io_err(path))
}

struct Job<'a> {
    scenario: &'a Scenario,
    scenario_index: usize,
    seed: u64,
    dir: Option<PathBuf>,
    sample: bool,
}

type JobResult = Result<(RunSummary, Option<Series>, f64), CampaignError>;

fn run_job(job: &Job<'_>, csv: bool) -> JobResult {
    let label = |source| CampaignError::Run {
        scenario: job.scenario.name.clone(),
        seed: job.seed,
        source,
    };
    let start = Instant::now();
    let fleet = Fleet::new(job.scenario, job.seed).map_err(label)?;
    let mut none = |_: f64, _: u32| {};
    let (summary, series) = match &job.dir {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(io_err(dir))?;
            let (summary, series) = if csv && job.scenario.record_period > 0.0 {
                let path = dir.join("run.csv");
                let file = std::fs::File::create(&path).map_err(io_err(&path))?;
                let mut w = BufWriter::new(file);
                let r = fleet
                    .run(Some(&mut w), job.sample, &mut none)
                    .map_err(label)?;
                w.flush().map_err(io_err(&path))?;
                r
            } else {
                fleet.run(None, job.sample, &mut none).map_err(label)?
            };
            write_json(&dir.join("run.json"), &summary)?;
            (summary, series)
        }
        None => fleet.run(None, job.sample, &mut none).map_err(label)?,
    };
    Ok((summary, series, start.elapsed().as_secs_f64()))
}

/// Run the campaign; `progress` is called (from worker threads) as each run finishes.
pub fn run_campaign(
    cfg: &CampaignConfig,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<CampaignResult, CampaignError> {
    if cfg.scenarios.is_empty() || cfg.seeds.is_empty() {
        return Err(CampaignError::Empty);
    }
    let start = Instant::now();
    let several = cfg.scenarios.len() > 1;
    let mut jobs = Vec::new();
    for (si, s) in cfg.scenarios.iter().enumerate() {
        for (k, seed) in cfg.seeds.iter().enumerate() {
            jobs.push(Job {
                scenario: s,
                scenario_index: si,
                seed: *seed,
                dir: cfg
                    .out
                    .as_ref()
                    .map(|o| scenario_dir(o, &s.name, several).join(format!("seed-{seed:03}"))),
                sample: k == 0,
            });
        }
    }
    let total = jobs.len();
    let results = pool::run_all(
        &jobs,
        cfg.threads,
        |job| run_job(job, cfg.csv),
        |done, (summary, _, wall)| {
            progress(Progress {
                done,
                total,
                run: summary,
                wall: *wall,
            })
        },
    )
    .map_err(CampaignError::from)?;
    let mut per_scenario: Vec<Vec<(RunSummary, f64)>> = vec![Vec::new(); cfg.scenarios.len()];
    let mut samples = Vec::new();
    for (job, (summary, series, wall)) in jobs.iter().zip(results) {
        if let Some(series) = series {
            samples.push((summary.clone(), series));
        }
        per_scenario[job.scenario_index].push((summary, wall));
    }
    let summaries: Vec<ScenarioSummary> = cfg
        .scenarios
        .iter()
        .zip(&per_scenario)
        .map(|(s, runs)| ScenarioSummary::of(s, runs))
        .collect();
    if let Some(out) = &cfg.out {
        for s in &summaries {
            let dir = scenario_dir(out, &s.scenario, several);
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            write_json(&dir.join("summary.json"), s)?;
        }
        if several {
            #[derive(Serialize)]
            struct All<'a> {
                scenarios: &'a [ScenarioSummary],
            }
            write_json(
                &out.join("summary.json"),
                &All {
                    scenarios: &summaries,
                },
            )?;
        }
    }
    Ok(CampaignResult {
        summaries,
        samples,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}
