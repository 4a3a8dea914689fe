//! The JSON payloads of the station's feeds: [`StationStatus`] on `station/<station>/status`,
//! [`CapacityReply`] from the `station/<station>/capacity` queryable (or a [`CapacityRefusal`]
//! as its error reply). (Events on
//! `station/<station>/events` are [`LogRecord`](crate::eventlog::LogRecord)s, the very lines of
//! the durable log.) Times are fleet-clock seconds unless said otherwise; `null` means unknown.

use std::collections::BTreeMap;

use homeward_common::capacity::CapacityReport;
use homeward_common::occupancy::{ErrorStats, Separation};
use homeward_common::wire::{DischargeModel, Phase};
use homeward_transport::InboxStats;
use serde::{Deserialize, Serialize};

/// The `schema` field of the status and capacity payloads.
pub const STATUS_SCHEMA: u32 = 2;

/// The status feed, published ~1 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StationStatus {
    /// Payload schema version ([`STATUS_SCHEMA`]).
    pub schema: u32,
    pub station: String,
    pub fleet: String,
    /// s, fleet clock when the status was built.
    pub stamp: f64,
    /// m, station centre `[x, y]`.
    pub position: [f64; 2],
    /// m, charging radius `δ`.
    pub radius: f64,
    /// m, width of the queueing ring around the region.
    pub queue_ring: f64,
    /// s, the fleet's desired separation `δ_t` (configured).
    pub delta_t: f64,
    /// s, charging time `T_ch` (configured).
    pub t_ch: f64,
    /// Robots inside the charging region now.
    pub occupancy: usize,
    pub inside: Vec<InsideRobot>,
    /// Every robot the station knows (heard this run or in the log), by id.
    pub robots: Vec<RobotStatus>,
    /// The most recent consecutive-arrival separations, oldest first.
    pub last_separations: Vec<Separation>,
    pub errors: ErrorsStatus,
    /// Separations recorded over the whole history.
    pub separations_total: usize,
    /// Arrivals while another robot was inside, whole history.
    pub overlaps: u64,
    /// Robots that waited in the ring while another was inside, whole history.
    pub queueing: u64,
    pub capacity: CapacityStatus,
    /// Robot ids claimed by two processes (or two sources in one incarnation): the estimates
    /// of the incarnation the station follows move the occupancy, the rival's are refused.
    pub duplicates: Vec<DuplicateStatus>,
    /// The durable event log.
    pub log: LogStatus,
    pub counters: Counters,
}

/// A robot inside the charging region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InsideRobot {
    pub robot: String,
    /// s, when it entered.
    pub since: f64,
    /// s, how long it has been inside.
    pub time_inside: f64,
}

/// What the station knows of one robot.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotStatus {
    pub robot: String,
    /// Liveliness token: `true` present, `false` vanished, `null` never seen.
    pub alive: Option<bool>,
    /// Counted for capacity: heard within `stale_after` and not vanished.
    pub seen: bool,
    /// Arrivals (charging cycles), whole history.
    pub cycles: u32,
    pub inside: bool,
    /// s, the `stamp` of its last accepted estimate.
    pub last_stamp: Option<f64>,
    /// s, time since its last accepted estimate was received.
    pub age: Option<f64>,
    /// m, last position.
    pub position: Option<[f64; 2]>,
    /// m, last distance to the station centre.
    pub distance: Option<f64>,
    /// V, last battery voltage.
    pub voltage: Option<f64>,
    /// V, last target arrival voltage `V_m`.
    pub v_m: Option<f64>,
    /// s, last arrival time `T_a` at `last_stamp`.
    pub t_a: Option<f64>,
    /// `mission`, `returning` or `charging`.
    pub phase: Option<Phase>,
    /// Its advertised battery model (`{"exponential": {…}}` or `{"linear": {…}}`).
    pub discharge: Option<DischargeModel>,
    /// The incarnation the station follows.
    pub incarnation: Option<u64>,
    /// A plausibility verdict in force: the robot is not counted for capacity.
    pub quarantine: Option<QuarantineStatus>,
}

/// A plausibility verdict in force on a robot (the agents' rules).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuarantineStatus {
    /// The verdict, e.g. `inconsistent_arrival`.
    pub reason: String,
    /// s, since and until when.
    pub since: f64,
    pub until: f64,
    /// Verdicts so far.
    pub offences: u32,
}

/// A robot id claimed twice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DuplicateStatus {
    pub robot: String,
    /// The incarnation followed, and the other one seen last.
    pub accepted_incarnation: u64,
    pub rival_incarnation: u64,
    /// Rival estimates refused.
    pub rejected: u64,
    /// s, when the rival was last heard.
    pub last_seen: f64,
}

/// Separation-error statistics, s (error = separation − `δ_t`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorsStatus {
    /// How many recent steady errors `live` covers.
    pub window: usize,
    /// The last `window` errors after each robot's first cycle.
    pub live: ErrorStats,
    /// Every error after each robot's first cycle, whole history (Figure 5.9's measure).
    pub history: ErrorStats,
    /// Every error, first cycles included, whole history.
    pub all_separations: ErrorStats,
}

/// Homogeneous (one battery for all) or heterogeneous (Remark 9) capacity answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FleetKind {
    Homogeneous,
    Heterogeneous,
}

/// The capacity of the current fleet at the configured `δ_t`, in the status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapacityStatus {
    /// `false`: the configured `δ_t` breaks a limit (see `alarms`); `null`: no answer.
    pub feasible: Option<bool>,
    /// V, `V̄_m` at `δ_t`: agents may use it as their `V_m` upper bound.
    pub v_m_bar: Option<f64>,
    /// s, `δ_t,cr` of the current fleet.
    pub delta_t_cr: Option<f64>,
    /// Most robots at `δ_t`.
    pub max_robots: Option<u32>,
    /// One sentence per violated limit.
    pub alarms: Vec<String>,
    pub fleet: Option<FleetKind>,
    /// Why there is no answer (no robot seen, invalid advertised battery, …).
    pub error: Option<String>,
    /// The full report (as the queryable answers for an empty selector).
    pub report: Option<CapacityReport>,
}

/// The reply of the capacity queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapacityReply {
    /// Payload schema version ([`STATUS_SCHEMA`]).
    pub schema: u32,
    pub station: String,
    /// s, fleet clock when answered.
    pub stamp: f64,
    /// The selector overrode something (`false`: the current fleet at the configured values).
    pub what_if: bool,
    pub fleet: FleetKind,
    /// The robots the answer was built from (those seen now).
    pub robots_seen: Vec<String>,
    /// V, `V̄_m` of the report (copied for convenience).
    pub v_m_bar: Option<f64>,
    /// `homeward_common::capacity::capacity_report` of the inputs, every figure physical: a
    /// `V̄_m` outside `[V_lb, V0]` is `null` and named in `problems` (the report then says
    /// infeasible).
    pub report: CapacityReport,
    /// Figures withheld as not physical.
    pub problems: Vec<String>,
}

/// The error reply of the capacity queryable: why the selector was refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CapacityRefusal {
    /// What was wrong, naming the parameter.
    pub error: String,
    /// The selector as received, cut to its first characters.
    pub selector: String,
}

/// Counters since the process started (except `restored_events`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Counters {
    /// Estimate samples received.
    pub estimates_received: u64,
    pub estimates_accepted: u64,
    pub rejected_total: u64,
    /// Rejections by reason: `bad_key`, or a peer-table reason (`malformed`, `version`,
    /// `trailing_bytes`, `non_finite`, `invalid`, `bad_id`, `key_mismatch`, `unknown_robot`,
    /// `duplicate_seq`, `out_of_order`, `seq_jump`, `seq_conflict`, `incarnation_conflict`,
    /// `from_future`, `too_old`).
    pub rejected: BTreeMap<String, u64>,
    /// The estimate inbox: samples received, refused undecoded for their size, and pushed
    /// out of the full ring before being read.
    #[serde(default)]
    pub estimate_inbox: InboxStats,
    /// Liveliness tokens appeared / vanished.
    pub liveliness_up: u64,
    pub liveliness_down: u64,
    /// Tokens not recorded: not a member, or `max_robots` reached.
    #[serde(default)]
    pub liveliness_refused: u64,
    /// Inside robots forgotten for silence (`stale_after`, never inside the reconnect window).
    pub forgotten_stale: u64,
    /// Plausibility verdicts on robots (each opens or extends a quarantine).
    pub verdicts: BTreeMap<String, u64>,
    /// Events published on the events feed this run (each logged first, see [`LogStatus`]).
    pub events_published: u64,
    /// Puts that failed.
    pub publish_errors: u64,
    /// Capacity queries answered / refused (bad or oversized selector, or no answer).
    pub queries: u64,
    pub query_errors: u64,
    /// Records read back from the log at start.
    pub restored_events: u64,
}

/// The durable event log's health (`log` in the status).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LogStatus {
    /// The log file.
    pub path: String,
    /// The sequence number the next event gets.
    pub next_seq: u64,
    /// The last append succeeded (false while the disk refuses writes: events are held).
    pub writable: bool,
    /// Events waiting for the disk, in order; published once logged.
    pub pending: usize,
    /// Events dropped because more than `MAX_PENDING` were waiting.
    pub dropped: u64,
    /// Events appended and fsync'ed this run.
    pub logged: u64,
    /// Appends that failed this run (each retried).
    pub write_errors: u64,
    /// The last append error, while not writable.
    pub last_error: Option<String>,
    /// Found when the log was opened: records read back, corrupt lines left in place, good
    /// records refused for a repeated or backward `seq`, records lost (gaps in `seq` and a
    /// bad tail), records of the tail moved to the quarantine file, bytes of that tail, and
    /// the quarantine file's entries (this run's included).
    pub restored: u64,
    pub corrupt_lines: u64,
    pub refused_records: u64,
    pub lost_records: u64,
    pub quarantined_now: u64,
    pub torn_tail_bytes: u64,
    pub quarantine_entries: u64,
}
