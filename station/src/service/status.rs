//! The JSON payloads of the station's feeds: [`StationStatus`] on `station/<station>/status`,
//! [`CapacityReply`] from the `station/<station>/capacity` queryable. (Events on
//! `station/<station>/events` are [`LogRecord`](crate::eventlog::LogRecord)s, the very lines of
//! the durable log.) Times are fleet-clock seconds unless said otherwise; `null` means unknown.

use std::collections::BTreeMap;

use homeward_common::capacity::CapacityReport;
use homeward_common::occupancy::{ErrorStats, Separation};
use homeward_common::wire::{Discharge, Phase};
use serde::{Deserialize, Serialize};

/// The `schema` field of the status and capacity payloads.
pub const STATUS_SCHEMA: u32 = 1;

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
    /// Its advertised discharge model.
    pub discharge: Option<Discharge>,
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
    /// Exactly `homeward_common::capacity::capacity_report` of the inputs.
    pub report: CapacityReport,
}

/// Counters since the process started (except `restored_events`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Counters {
    /// Estimate samples received.
    pub estimates_received: u64,
    pub estimates_accepted: u64,
    pub rejected_total: u64,
    /// Rejections by reason: `bad_key`, `version`, `trailing_bytes`, `malformed`,
    /// `non_finite`, `invalid_value`, `bad_id`, `robot_mismatch`, `out_of_order`, `duplicate`.
    pub rejected: BTreeMap<String, u64>,
    /// Liveliness tokens appeared / vanished.
    pub liveliness_up: u64,
    pub liveliness_down: u64,
    /// Inside robots forgotten for silence (`stale_after`).
    pub forgotten_stale: u64,
    /// Events appended (and fsync'ed) to the log this run.
    pub events_logged: u64,
    /// Events published on the events feed this run.
    pub events_published: u64,
    /// Events that could not be logged (and so were not published).
    pub log_errors: u64,
    /// Puts that failed.
    pub publish_errors: u64,
    /// Capacity queries answered / refused (bad selector or no answer).
    pub queries: u64,
    pub query_errors: u64,
    /// Records read back from the log at start.
    pub restored_events: u64,
    /// Corrupt lines skipped and torn-tail bytes dropped when the log was opened.
    pub log_corrupt_lines: u64,
    pub log_torn_tail_bytes: u64,
    /// The next sequence number of the log.
    pub log_next_seq: u64,
}
