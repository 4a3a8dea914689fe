//! What a run records: the arrivals, the run's summary and its time series.

use super::*;

/// One arrival at the station.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Arrival {
    /// s.
    pub t: f64,
    pub robot: usize,
    /// V, true voltage on entry.
    pub voltage: f64,
    /// V, the robot's `V_m` on entry (before the jump).
    pub v_m: f64,
}

/// The summary of one run (`run.json`). Everything in it is a function of the scenario and
/// the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub scenario: String,
    pub seed: u64,
    pub robots: usize,
    /// s.
    pub delta_t: f64,
    /// s, `δ_t,cr` of the robots' model (5.38).
    pub delta_t_cr: f64,
    /// s, `δ_t,cr` of the true fleet, aged (when `δ_t` was set from it).
    #[serde(default)]
    pub delta_t_cr_true: Option<f64>,
    /// s, simulated time.
    pub duration: f64,
    pub steps: u64,
    /// Robot-steps simulated (`steps × robots`).
    pub robot_steps: u64,
    /// Every robot completed the scenario's `cycles` before the time cap.
    pub completed: bool,
    /// Fewest charging cycles completed by any robot.
    pub cycles: u32,
    /// Charging cycles completed per robot.
    pub charges: Vec<u32>,
    /// V, the least true `V − V_lb` seen (any robot, any time).
    pub min_voltage_margin: f64,
    /// Robot-steps with true `V < V_lb`.
    pub voltage_violation_steps: u64,
    pub voltage_violation: bool,
    pub arrivals: Vec<Arrival>,
    /// Every consecutive-arrival pair (from [`ArrivalTracker`]).
    pub separations: Vec<Separation>,
    /// s, `ΔT − δ_t` of the pairs after the first cycle (the later arrival is not that
    /// robot's first).
    pub separation_errors: Vec<f64>,
    /// s, the least of `separation_errors`.
    pub min_separation_error: Option<f64>,
    /// s, `ΔT − δ_t` of the pairs whose later arrival is that robot's third or later (after
    /// the second cycle).
    #[serde(default)]
    pub late_separation_errors: Vec<f64>,
    /// Times a robot entered while another was inside.
    pub station_overlaps: u64,
    /// Robots that waited at the edge while another was inside.
    pub queueing: u64,
    /// Agent steps that ended in the fallback (straight return).
    pub fallbacks: u64,
    /// Agent steps solved only after relaxing rows.
    pub relaxations: u64,
    /// Relaxations by how far they went: `[pairs balanced, coordination dropped, also h_U]`
    /// (the floor `h_L` and the energy row are never dropped).
    pub relaxation_stages: [u64; 3],
    /// Relaxations while the robot was returning (energy row binding).
    pub relaxations_returning: u64,
    /// Agent steps whose QP modified the nominal command.
    pub modified: u64,
    /// First-QP (mission) counters.
    pub mission_modified: u64,
    pub mission_relaxed: u64,
    pub mission_fallbacks: u64,
    /// Least `h_c` (5.32) over robots outside the station, after the first cycle.
    pub min_h_c_steady: Option<f64>,
    /// Least inter-robot distance seen among robots outside the station, m.
    pub min_robot_distance: f64,
    /// Obstacles of this run.
    pub obstacles: Vec<Obstacle>,
}

/// The time series of a run kept in memory for plotting (Figures 5.6 / 5.8).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// s.
    pub time: Vec<f64>,
    /// V, per robot: `voltage[robot][sample]`.
    pub voltage: Vec<Vec<f64>>,
    /// V, per robot.
    pub v_m: Vec<Vec<f64>>,
    /// m, per robot.
    pub distance: Vec<Vec<f64>>,
    /// Least `h_c` over the robots outside the station (NaN when all are inside).
    pub min_h_c: Vec<f64>,
    /// V, `V_lb`.
    pub v_lb: f64,
}

/// Errors of the separations whose later arrival is that robot's third or later.
pub(super) fn late_errors(
    arrivals: &[Arrival],
    separations: &[Separation],
    ids: &[String],
) -> Vec<f64> {
    separations
        .iter()
        .filter(|p| {
            let Some(k) = ids.iter().position(|id| *id == p.later) else {
                return false;
            };
            let before = arrivals
                .iter()
                .filter(|a| a.robot == k && a.t <= p.t + 1e-9)
                .count();
            before >= 3
        })
        .map(|p| p.error)
        .collect()
}

impl Default for RunSummary {
    fn default() -> Self {
        Self {
            scenario: String::new(),
            seed: 0,
            robots: 0,
            delta_t: 0.0,
            delta_t_cr: 0.0,
            delta_t_cr_true: None,
            duration: 0.0,
            steps: 0,
            robot_steps: 0,
            completed: false,
            cycles: 0,
            charges: Vec::new(),
            min_voltage_margin: f64::INFINITY,
            voltage_violation_steps: 0,
            voltage_violation: false,
            arrivals: Vec::new(),
            separations: Vec::new(),
            separation_errors: Vec::new(),
            min_separation_error: None,
            late_separation_errors: Vec::new(),
            station_overlaps: 0,
            queueing: 0,
            fallbacks: 0,
            relaxations: 0,
            relaxation_stages: [0; 3],
            relaxations_returning: 0,
            modified: 0,
            mission_modified: 0,
            mission_relaxed: 0,
            mission_fallbacks: 0,
            min_h_c_steady: None,
            min_robot_distance: f64::INFINITY,
            obstacles: Vec::new(),
        }
    }
}
