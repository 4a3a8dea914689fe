//! The JSON status published on `agent/<robot>/status` at `status.rate_hz` (SPEC §5.2).
//! Readable by any Zenoh client; every field is documented in the README's key reference.

use std::collections::BTreeMap;

use homeward_common::agent::Diagnostics;
use homeward_common::homing::{Admission, HomingCounters, HomingStep, ReturnPolicy};
use homeward_common::power::ReturnStability;
use homeward_common::wire::{CommandMode, Phase};
use serde::Serialize;

/// The whole status message.
#[derive(Debug, Clone, Serialize)]
pub struct Status {
    /// Status schema version (1).
    pub schema: u16,
    /// The robot.
    pub robot: String,
    /// The fleet.
    pub fleet: String,
    /// This process's incarnation (random at start).
    pub incarnation: u64,
    /// s, fleet clock when the status was built.
    pub now: f64,
    /// s, wall time since the process started.
    pub uptime_s: f64,
    /// Whether the embedded simulator drives the robot.
    pub sim: bool,
    /// The robot's state after the last step.
    pub state: Option<StateView>,
    /// The last step's diagnostics (every `h`, active rows, resolution, relaxation, solver).
    pub diagnostics: Option<Diagnostics>,
    /// Control-loop counters.
    pub control: ControlCounters,
    /// Gossip counters.
    pub gossip: GossipCounters,
    /// The peer table.
    pub peers: PeersView,
    /// Refused messages by input and reason.
    pub rejected: BTreeMap<&'static str, BTreeMap<&'static str, u64>>,
    /// Robot ids claimed by two processes (including ours).
    pub duplicates: Vec<DuplicateView>,
    /// FW2 (`mode = "path"` only; absent in voltage mode).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<PathView>,
}

/// FW2's state: the last step of the homing filter and the planner's admissions.
#[derive(Debug, Clone, Serialize)]
pub struct PathView {
    /// s (fleet), stamp of the state the last step used.
    pub stamp: Option<f64>,
    /// m, the controlled point (handle point of a unicycle).
    pub position: Option<[f64; 2]>,
    /// rad (unicycles).
    pub heading: Option<f64>,
    /// J, energy consumed since the last charge `E`.
    pub energy: Option<f64>,
    /// W, power the last step priced (measured, or modelled at the last command).
    pub power: Option<f64>,
    /// J, `E_nom`.
    pub e_nom: f64,
    /// The return policy.
    pub policy: ReturnPolicy,
    /// The last step, flattened: `u`, `eta`, `s`, `reference`, `h_e`, `h_b`, `h_d`, `length`,
    /// `remaining`, `l_dot`, `reserve`, `frozen`, `returning`, `resolution` (absent before the
    /// first step).
    #[serde(flatten)]
    pub step: Option<HomingStep>,
    /// J, the lowest `h_e` of any step so far.
    pub min_h_e: Option<f64>,
    /// m/s, the last command.
    pub command: [f64; 2],
    /// m/s, its forward speed (unicycles with a heading).
    pub v: Option<f64>,
    /// rad/s, its turn rate.
    pub omega: Option<f64>,
    /// How it was produced.
    pub mode: CommandMode,
    /// Planner paths by Algorithm 2's answer.
    pub admissions: AdmissionCounters,
    /// The last path offered.
    pub last_admission: Option<AdmissionView>,
    /// The core's running totals (steps, admissions, relaxations, fallbacks).
    pub counters: HomingCounters,
    /// Charges so far (sim: dock cycles; robot I/O: drops of the reported `energy`).
    pub charges: u64,
    /// Entries into the charging region.
    pub arrivals: u64,
    /// J, `E_nom − E` at the last arrival (EOA, section 6.7; < 0 is a violation).
    pub energy_on_arrival: Option<f64>,
    /// Lemma 12: `v_r`, `v_star` = sqrt(m0/m2), `u_max`, `disturbance_margin` Δ_p* (6.28) W,
    /// `per_metre` P(v_r)/v_r J/m.
    pub stability: ReturnStability,
}

/// Planner paths by Algorithm 2's answer.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct AdmissionCounters {
    /// Replaced the path.
    pub admitted: u64,
    /// Refused by (6.47a)/(6.47b): the old path was extended by SPC (6.43).
    pub sequential: u64,
    /// Ignored: the path is frozen (6.38).
    pub frozen: u64,
    /// Not a path (e.g. zero length).
    pub invalid: u64,
}

/// The last path offered.
#[derive(Debug, Clone, Serialize)]
pub struct AdmissionView {
    /// s (fleet), when it was offered.
    pub stamp: f64,
    /// s (fleet), the planner's stamp.
    pub plan_stamp: f64,
    /// Its waypoint count.
    pub waypoints: usize,
    /// `{"kind": "admitted" | "sequential" (with `h_e`) | "frozen" | "invalid" (with `reason`)}`.
    pub admission: Admission,
}

/// The robot's own state.
#[derive(Debug, Clone, Serialize)]
pub struct StateView {
    /// s, fleet time of the last step.
    pub stamp: f64,
    /// m.
    pub position: [f64; 2],
    /// V, measured.
    pub voltage: f64,
    /// V, target arrival voltage.
    pub v_m: f64,
    /// s, own arrival time at `stamp`.
    pub t_a: f64,
    /// V/s.
    pub eta: f64,
    /// mission / returning / charging.
    pub phase: Phase,
    /// m/s, the last command.
    pub command: [f64; 2],
    /// How the last command was produced.
    pub mode: CommandMode,
    /// Battery swaps (sim only).
    pub charges: Option<u64>,
}

/// Control-loop counters.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ControlCounters {
    /// Ticks run.
    pub ticks: u64,
    /// Steps computed.
    pub steps: u64,
    /// Ticks missed or late by more than one period.
    pub missed_deadlines: u64,
    /// ms, worst lateness of a tick.
    pub max_lateness_ms: f64,
    /// Steps the core refused (invalid input).
    pub step_errors: u64,
    /// Steps that ended in the fallback (straight return).
    pub fallbacks: u64,
    /// Steps by relaxation: none / coordination / upper_guard / vm_bounds.
    pub relaxations: BTreeMap<&'static str, u64>,
    /// µs, QP step time of the last step.
    pub qp_us_last: f64,
    /// µs, worst QP step time.
    pub qp_us_max: f64,
    /// µs, mean QP step time.
    pub qp_us_mean: f64,
    /// Ticks with lost telemetry (robot I/O mode).
    pub telemetry_lost_ticks: u64,
    /// Whether telemetry is lost now.
    pub telemetry_lost: bool,
}

/// Gossip counters.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GossipCounters {
    /// Estimates published.
    pub sent: u64,
    /// Estimates accepted into the table.
    pub accepted: u64,
    /// Restarts of peers seen.
    pub restarts: u64,
    /// s (fleet), staleness age in force.
    pub max_age_s: f64,
    /// ms, median publish→accept latency over the last window (stamp to acceptance, wall).
    pub latency_ms_p50: Option<f64>,
    /// ms, 99th percentile of the same.
    pub latency_ms_p99: Option<f64>,
}

/// The peer table summary.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PeersView {
    /// Peers in the step's view now (`N'` candidates).
    pub in_view: usize,
    /// Every known robot.
    pub entries: Vec<PeerLine>,
}

/// One peer.
#[derive(Debug, Clone, Serialize)]
pub struct PeerLine {
    /// The robot.
    pub robot: String,
    /// Liveliness token up (`null`: never seen).
    pub alive: Option<bool>,
    /// In the view.
    pub in_view: bool,
    /// Incarnation of the last accepted estimate.
    pub incarnation: Option<u64>,
    /// Its sequence number.
    pub seq: Option<u64>,
    /// s (fleet), its stamp.
    pub stamp: Option<f64>,
    /// s (fleet), its age at `now`.
    pub age_s: Option<f64>,
    /// s, the reported `T_a`.
    pub t_a_reported: Option<f64>,
    /// s, `T_a` aged to `now`.
    pub t_a_aged: Option<f64>,
    /// Its phase.
    pub phase: Option<Phase>,
    /// Estimates accepted.
    pub accepted: u64,
    /// Restarts seen.
    pub restarts: u64,
}

/// A duplicate robot id.
#[derive(Debug, Clone, Serialize)]
pub struct DuplicateView {
    /// The robot id.
    pub robot: String,
    /// The incarnation followed (ours if the id is ours).
    pub accepted_incarnation: u64,
    /// The rival incarnation.
    pub rival_incarnation: u64,
    /// Rival estimates refused.
    pub rejected: u64,
}
