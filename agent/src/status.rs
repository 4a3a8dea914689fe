//! The JSON status published on `agent/<robot>/status` at `status.rate_hz` (SPEC §5.2).
//! Readable by any Zenoh client; every field is documented in the README's key reference.

use std::collections::BTreeMap;

use homeward_common::agent::Diagnostics;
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
