//! `report.json`, what `homeward-sim demo` writes at the end of a run: the simulator's
//! summary of it (as a campaign would write for one run), and the demo's own figures. The
//! types are shared by the demo, which writes them, and the tests, which read them.

use std::collections::BTreeMap;

use homeward_common::occupancy::Separation;
use homeward_station::service::status::Counters;
use serde::{Deserialize, Serialize};

use crate::campaign::ScenarioSummary;

/// `report.json`: the simulator's summary of one run ([`ScenarioSummary`], flattened) and the
/// demo's own figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    #[serde(flatten)]
    pub summary: ScenarioSummary,
    pub demo: DemoSection,
}

/// The `demo` section of `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoSection {
    /// Why the run ended: `cycles`, `signal`, `timeout` or `child_exit`.
    pub stopped_by: String,
    /// Every robot charged `cycles_requested` times.
    pub completed: bool,
    pub cycles_requested: u32,
    /// s, wall time from the first process start to the stop.
    pub wall_seconds: f64,
    pub speedup: f64,
    /// s, Unix time at which the fleet clock read 0.
    pub epoch: f64,
    pub control_rate_hz: f64,
    pub gossip_rate_hz: f64,
    /// The separation tolerance of the distributed fleet and its terms (fleet s).
    pub tolerance: Tolerance,
    /// Steady separations (after each robot's first cycle) below `δ_t − tol`.
    pub separations_below_tol: usize,
    /// Every consecutive-arrival pair the station logged, first cycles included.
    pub separations: Vec<Separation>,
    /// Per robot.
    pub robots: Vec<RobotReport>,
    /// The station's last status counters (estimates accepted, rejections, events logged…).
    pub station_counters: Option<Counters>,
    /// Exit codes of every child (`null`: killed by a signal).
    pub exit_codes: BTreeMap<String, Option<i32>>,
    /// Every child was reaped before the report was written.
    pub children_reaped: bool,
    /// Feed messages the monitor could not decode.
    pub bad_messages: u64,
    /// What the distributed run does not reproduce of the scenario, and field notes.
    pub notes: Vec<String>,
}

/// One robot in `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotReport {
    pub robot: String,
    /// V, the initial `V_m` it was started with (distinct per robot, Remark 4).
    pub initial_v_m: f64,
    /// Battery swaps completed (from its status).
    pub charges: u64,
    /// Arrivals the station logged.
    pub arrivals: u32,
    /// V, least `V − V_lb` over its estimates.
    pub min_voltage_margin: f64,
    pub control_steps: u64,
    pub fallbacks: u64,
    pub relaxations: u64,
    /// Messages its agent refused.
    pub rejected: u64,
}

/// The separation tolerance of the distributed fleet, fleet seconds.
///
/// `tol = 2 (T_g + T_c)`, with `T_g = speedup / gossip_rate` the fleet time between two
/// estimates of a robot and `T_c = speedup / control_rate` the fleet time of one control step:
/// * measurement: the station dates an arrival by the first estimate it receives from inside
///   the region; the plant crossed the edge up to one control step before the step that saw it
///   and the estimate leaves up to one gossip period after that step, so each arrival is dated
///   late by `[0, T_g + T_c)` and a difference of two arrivals is off by less than `T_g + T_c`;
/// * coordination: a peer's `T_a` is aged exactly on use, but whatever the peer did with its
///   `η` since its last estimate (at most `T_g` old, used at the next control step) is unseen,
///   which shifts the arrival it is spaced from by at most another `T_g + T_c`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tolerance {
    /// s (fleet), the gossip period `T_g`.
    pub gossip_period: f64,
    /// s (fleet), the control period `T_c`.
    pub control_period: f64,
    /// s (fleet), `2 (T_g + T_c)`.
    pub tol: f64,
}

impl Tolerance {
    /// `tol` for a clock speed-up and the agents' gossip and control rates (Hz wall).
    pub fn new(speedup: f64, gossip_rate_hz: f64, control_rate_hz: f64) -> Self {
        let gossip_period = speedup / gossip_rate_hz;
        let control_period = speedup / control_rate_hz;
        Self {
            gossip_period,
            control_period,
            tol: 2.0 * (gossip_period + control_period),
        }
    }
}
