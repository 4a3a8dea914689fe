//! `report.json`: the simulator's summary of the run and the demo's own figures, from the station's durable log.

use super::*;

/// What the station's events add up to.
#[derive(Default)]
struct Tally {
    separations: Vec<Separation>,
    overlaps: u64,
    queueing: u64,
    arrivals: BTreeMap<String, u32>,
}

impl Tally {
    fn of(events: &[OccupancyEvent]) -> Self {
        let mut t = Self::default();
        for e in events {
            match e {
                OccupancyEvent::Arrival {
                    robot, separation, ..
                } => {
                    *t.arrivals.entry(robot.clone()).or_default() += 1;
                    if let Some(s) = separation {
                        t.separations.push(s.clone());
                    }
                }
                OccupancyEvent::Overlap { .. } => t.overlaps += 1,
                OccupancyEvent::Queueing { .. } => t.queueing += 1,
                OccupancyEvent::Departure { .. } => {}
            }
        }
        t
    }

    /// s, the separation errors after each robot's first cycle.
    fn steady_errors(&self) -> Vec<f64> {
        self.separations
            .iter()
            .filter(|s| !s.first_cycle)
            .map(|s| s.error)
            .collect()
    }
}

/// The station's durable log (the monitor's events if the log is empty).
fn logged_events(plan: &Plan, mon: &Monitor) -> anyhow::Result<Vec<OccupancyEvent>> {
    let log_path = plan.out.join("station-events.log");
    let recovered = eventlog::read_log(&log_path)
        .with_context(|| format!("reading the station's log {}", log_path.display()))?;
    Ok(if recovered.records.is_empty() {
        mon.events.clone()
    } else {
        recovered.records.into_iter().map(|r| r.event).collect()
    })
}

/// The run as one campaign row, in the simulator's summary format.
fn demo_summary(
    plan: &Plan,
    mon: &Monitor,
    tally: &Tally,
    errors: Vec<f64>,
    wall: f64,
    fleet_seconds: f64,
) -> ScenarioSummary {
    let delta_t = plan.scenario.delta_t;
    let min_err = errors.iter().copied().min_by(f64::total_cmp);
    let min_margin = mon
        .robots
        .values()
        .map(|r| r.min_margin)
        .fold(f64::INFINITY, f64::min);
    let min_charges = mon.min_charges();
    let robot_steps: u64 = mon.robots.values().map(|r| r.steps).sum();
    ScenarioSummary {
        scenario: plan.scenario.name.clone(),
        robots: plan.robots.len(),
        delta_t,
        delta_t_cr: plan.delta_t_cr,
        seeds: vec![plan.robots.first().and_then(|r| r.robot.seed).unwrap_or(0)],
        runs: 1,
        runs_completed: usize::from(min_charges >= u64::from(plan.cycles)),
        runs_with_voltage_violation: usize::from(min_margin < 0.0),
        min_voltage_margin: min_margin,
        min_separation_error: min_err,
        min_relative_separation_error: min_err.map(|e| e / delta_t),
        separations_below_tolerance: errors.iter().filter(|e| **e < -0.01 * delta_t).count(),
        separation_error_stats: ErrorStats::of(errors.iter().copied()),
        separation_errors: errors,
        late_pairs: 0,
        late_below_tolerance: 0,
        late_min_relative_error: None,
        station_overlaps: tally.overlaps,
        queueing: tally.queueing,
        fallbacks: mon.robots.values().map(|r| r.fallbacks).sum(),
        relaxations: mon.robots.values().map(|r| r.relaxations).sum(),
        mission_relaxed: 0,
        mission_fallbacks: 0,
        cycles: vec![u32::try_from(min_charges).unwrap_or(u32::MAX)],
        min_robot_distance: mon.min_robot_distance,
        robot_steps,
        simulated_seconds: fleet_seconds,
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

/// Each robot's line: the monitor's counts and the station's arrivals.
fn robot_reports(plan: &Plan, mon: &Monitor, arrivals: &BTreeMap<String, u32>) -> Vec<RobotReport> {
    plan.robots
        .iter()
        .map(|p| {
            let r = mon.robots.get(&p.id).cloned().unwrap_or_default();
            RobotReport {
                robot: p.id.to_string(),
                initial_v_m: p.initial_v_m,
                charges: r.charges,
                arrivals: arrivals.get(p.id.as_str()).copied().unwrap_or(0),
                min_voltage_margin: r.min_margin,
                control_steps: r.steps,
                fallbacks: r.fallbacks,
                relaxations: r.relaxations,
                rejected: r.rejected,
            }
        })
        .collect()
}

/// The plan's notes and where the report's figures come from.
fn report_notes(plan: &Plan) -> Vec<String> {
    let mut notes = plan.notes.clone();
    notes.push(
        "mission_relaxed and mission_fallbacks are 0: the agents do not report their \
         mission's first QP; min_robot_distance is sampled every 0.25 s wall from the estimates"
            .to_owned(),
    );
    notes.push(
        "separations, overlaps and queueing come from the station's durable log \
         (station-events.log, measured by homeward_common::occupancy::ArrivalTracker); voltages \
         from the agents' estimates"
            .to_owned(),
    );
    notes
}

/// Builds the report from the station's durable log and the monitor.
pub(super) fn build_report(
    plan: &Plan,
    mon: &Monitor,
    stopped_by: &str,
    wall: f64,
    fleet_seconds: f64,
    procs: &Procs,
) -> anyhow::Result<Report> {
    let tally = Tally::of(&logged_events(plan, mon)?);
    let errors = tally.steady_errors();
    let tol = plan.tolerance.tol;
    let separations_below_tol = errors.iter().filter(|e| **e < -tol).count();
    let summary = demo_summary(plan, mon, &tally, errors, wall, fleet_seconds);
    Ok(Report {
        demo: DemoSection {
            stopped_by: stopped_by.to_owned(),
            completed: summary.runs_completed == 1,
            cycles_requested: plan.cycles,
            wall_seconds: wall,
            speedup: plan.speedup,
            epoch: plan.epoch,
            control_rate_hz: plan.control_rate,
            gossip_rate_hz: plan.gossip_rate,
            tolerance: plan.tolerance,
            separations_below_tol,
            robots: robot_reports(plan, mon, &tally.arrivals),
            separations: tally.separations,
            station_counters: mon.station.as_ref().map(|s| s.counters.clone()),
            exit_codes: procs.exit_codes(),
            children_reaped: procs.running() == 0,
            bad_messages: mon.bad_messages,
            notes: report_notes(plan),
        },
        summary,
    })
}
