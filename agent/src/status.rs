//! The JSON status published on `agent/<robot>/status` at `status.rate_hz`: everything a
//! dashboard shows. Readable by any Zenoh client (docs/reference.md lists every field); the
//! types also deserialise, so Rust consumers need no string indexing.

use std::collections::BTreeMap;

use homeward_common::agent::Diagnostics;
use homeward_common::homing::{Admission, HomingCounters, HomingStep, ReturnPolicy};
use homeward_common::power::ReturnStability;
use homeward_common::wire::{CommandMode, Phase};
use homeward_transport::InboxStats;
use serde::{Deserialize, Serialize};

/// The status schema version.
pub const STATUS_SCHEMA: u16 = 2;

/// The whole status message.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Status {
    /// Status schema version ([`STATUS_SCHEMA`]).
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
    /// What needs an operator's attention now (empty when all is well).
    pub alarms: Vec<Alarm>,
    /// The robot's state after the last step.
    pub state: Option<StateView>,
    /// The last step's diagnostics (every `h`, active rows, resolution, relaxation, solver).
    pub diagnostics: Option<Diagnostics>,
    /// FW1: the capacity limit of the robots in view and the separation kept.
    pub capacity: Option<CapacityView>,
    /// Control-loop counters.
    pub control: ControlCounters,
    /// Gossip counters.
    pub gossip: GossipCounters,
    /// The peer table.
    pub peers: PeersView,
    /// The inboxes by input (`estimate`, `telemetry`, `nominal`, `path`): samples received,
    /// refused undecoded for their size, and pushed out of a full ring before being read.
    #[serde(default)]
    pub inputs: BTreeMap<String, InboxStats>,
    /// Refused messages by input (`estimate`, `telemetry`, `nominal`, `path`, `liveliness`) and
    /// reason.
    pub rejected: BTreeMap<String, BTreeMap<String, u64>>,
    /// Plausibility verdicts on peers, by reason (`inconsistent_arrival`, `vm_below_floor`,
    /// `not_discharging`, `overdue`, `contested`, `unreachable`).
    pub suspicions: BTreeMap<String, u64>,
    /// Robot ids claimed by two processes (including ours).
    pub duplicates: Vec<DuplicateView>,
    /// FW1 with `[estimator] enabled`: configured, fitted and conservative models, the fit's
    /// figures and its counters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<homeward_common::estimator::EstimatorReport>,
    /// Persisting the fit: saves and failures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator_state: Option<StateFileCounters>,
    /// FW2 (`mode = "path"` only; absent in voltage mode).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathView>,
    /// Chapter 4 (`mode = "linear"` only; absent otherwise): the last step's barriers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear: Option<LinearView>,
}

/// Chapter 4's last step (`mode = "linear"`): the barriers, Remark 2's verdict and
/// Algorithm 1's choice. `state` holds `E` (as `voltage`), `E_min` (`v_m`) and `T_L` (`t_a`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearView {
    /// s (fleet), the telemetry stamp the step answered.
    pub stamp: f64,
    /// Inside the charging region (charging at `k_ch`).
    pub inside: bool,
    /// V, `E_max` and `E_lb` of the configured battery (4.6).
    pub e_max: f64,
    pub e_lb: f64,
    /// V, `h_s` (4.7) and `h_ov` (4.19); `null` when the step refused its input.
    pub h_s: Option<f64>,
    pub h_ov: Option<f64>,
    /// 1/s, `β` of (4.13) used.
    pub beta: Option<f64>,
    /// The left-hand side of (4.22): negative is a conflict of the two barriers.
    pub margin: Option<f64>,
    /// Remark 2: `neither`, `energy` (inside: `h_s` gave way) or `overcharge` (outside).
    pub yielded: Option<homeward_common::linear::Yield>,
    /// Algorithm 1's row: `pair` (with `peer`) or `lower_bound`, or `pass` (with `peer`), and
    /// its `h`.
    pub choice: Option<String>,
    pub peer: Option<String>,
    pub h_choice: Option<f64>,
    /// How the motion pass and the `η` pass of (4.53) ended.
    pub motion: Option<homeward_common::filter::Resolution>,
    pub schedule: Option<homeward_common::filter::Resolution>,
}

/// What an alarm is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlarmKind {
    /// The configured `δ_t` is above `δ_t,cr` of the robots in view: spacing is best effort.
    OverCapacity,
    /// The commands are the straight-return fallback (short of energy, or the QP failed).
    Fallback,
    /// The robot's telemetry is missing, stale or implausible: `on_telemetry_loss` applies.
    InputLost,
    /// Another process claims this robot's id.
    DuplicateId,
    /// A peer is quarantined as implausible.
    PeerQuarantined,
    /// The battery estimator's fit piles up at an end of its `k_e` range: the battery may be
    /// outside the prior (`estimator.k_e_range`); the conservative model is that end's.
    BatteryOutOfRange,
    /// FW2: with the fitted power model Lemma 12 no longer holds (`v_r > sqrt(m0/m2)` or
    /// `sqrt(m0/m2) > u_max`, beyond the fit's credible bounds).
    PowerModelUnstable,
    /// FW2: the return costs more per metre than the configured model prices it, beyond the
    /// fit's credible bounds: the reserve is priced low.
    ReturnUnderpriced,
}

/// Saves of the estimator's state file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StateFileCounters {
    pub saved: u64,
    pub save_errors: u64,
    /// At start: the file was restored (1), or refused (and why is in the log).
    pub restored: u64,
    pub refused: u64,
}

/// One alarm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alarm {
    pub kind: AlarmKind,
    /// s (fleet), since when (the first time it was seen, for duplicates).
    pub since: f64,
    /// What it is, with the numbers.
    pub message: String,
}

/// FW1's capacity figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapacityView {
    /// Robots counted: this one and the peers in view.
    pub robots: usize,
    /// s, the configured `δ_t`.
    pub delta_t: f64,
    /// s, `δ_t,cr` (5.38)/(5.41) of those robots.
    pub delta_t_cr: f64,
    /// s, the separation kept (`δ_t`, or a share of `δ_t,cr` when over capacity).
    pub delta_t_kept: f64,
    /// Whether `δ_t > δ_t,cr`.
    pub over_capacity: bool,
    /// The robot with the shortest `T_a,full` (`null`: this one).
    pub neediest: Option<String>,
}

/// FW2's state: the last step of the homing filter and the planner's admissions.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
    /// The online fit of (6.5) and Lemma 12 with it (`[power_fit]`; absent when off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub power_fit: Option<homeward_common::estimator::power::PowerReport>,
}

/// Planner paths by Algorithm 2's answer.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct AdmissionCounters {
    /// Replaced the path.
    pub admitted: u64,
    /// Refused by (6.47a)/(6.47b): the old path was extended by SPC (6.43).
    pub sequential: u64,
    /// Ignored: the path is frozen (6.38).
    pub frozen: u64,
    /// Replaced a frozen path: `h_e` was well above the margin with the reference back at
    /// the robot (`path.readmit_above`).
    #[serde(default)]
    pub readmitted: u64,
    /// Not a path (e.g. zero length).
    pub invalid: u64,
}

/// The last path offered.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StateView {
    /// s, fleet: the stamp of the telemetry the last step answered.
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
    /// s (fleet), when the last command expires.
    pub valid_until: Option<f64>,
    /// Charges completed (the robot left the station charged).
    pub charges: u64,
    /// Entries into the charging region.
    pub arrivals: u64,
}

/// Control-loop counters.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ControlCounters {
    /// Watchdog ticks run.
    pub ticks: u64,
    /// Steps computed (one per accepted telemetry sample).
    pub steps: u64,
    /// Commands published (steps and loss commands).
    pub commands: u64,
    /// Watchdog ticks late by more than one period.
    pub missed_deadlines: u64,
    /// ms, worst lateness of a watchdog tick.
    pub max_lateness_ms: f64,
    /// Steps the core refused (invalid input).
    pub step_errors: u64,
    /// Steps that ended in the straight-return fallback.
    pub fallbacks: u64,
    /// Of those, steps short of energy (the straight return at `v_r` would arrive below `V_lb`).
    pub short_of_energy: u64,
    /// Steps by relaxation: `none`, `balanced`, `coordination`, `upper_guard`.
    pub relaxations: BTreeMap<String, u64>,
    /// µs, the core's step time: last, worst, mean.
    pub qp_us_last: f64,
    pub qp_us_max: f64,
    pub qp_us_mean: f64,
    /// µs, telemetry received → command published, median and 99th percentile over the
    /// last window.
    pub latency_us_p50: Option<f64>,
    pub latency_us_p99: Option<f64>,
    /// Watchdog ticks with the input lost.
    pub telemetry_lost_ticks: u64,
    /// Whether the input is lost now.
    pub telemetry_lost: bool,
    /// Steps run with a stale or missing nominal (zero used instead).
    pub nominal_stale_steps: u64,
}

/// Gossip counters.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PeersView {
    /// Peers in the step's view now (`N'` candidates).
    pub in_view: usize,
    /// Every known robot.
    pub entries: Vec<PeerLine>,
}

/// One peer.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
    /// The quarantine in force (an implausible peer), if any.
    pub quarantine: Option<QuarantineView>,
    /// Verdicts against this robot so far.
    pub offences: u32,
}

/// A quarantine in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuarantineView {
    /// The verdict's counter name (`inconsistent_arrival`, `vm_below_floor`, …).
    pub reason: String,
    /// s (fleet), since and until.
    pub since: f64,
    pub until: f64,
}

/// A duplicate robot id.
#[derive(Debug, Clone, Serialize, Deserialize)]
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
