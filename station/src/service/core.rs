//! The station's state machine, sans IO: fed decoded-or-not estimate payloads, liveliness
//! changes and clock ticks (time passed in, fleet clock seconds), it keeps the
//! [`ArrivalTracker`], the per-robot view, counters, and answers capacity and status.
//!
//! The service ([`super::run`]) owns one of these and does the Zenoh and file IO around it.

use std::collections::BTreeMap;

use homeward_common::battery::ExponentialBattery;
use homeward_common::capacity::{
    capacity_report, CapacityError, CapacityQuery, FleetDischarge, RobotDischarge,
};
use homeward_common::ids::{FleetId, RobotId, StationId};
use homeward_common::keys;
use homeward_common::occupancy::{ArrivalTracker, ErrorStats, OccupancyConfig, OccupancyEvent};
use homeward_common::peers::seq_jump;
use homeward_common::wire::{self, Discharge, Phase, WireError};

use super::selector::WhatIf;
use super::status::{
    CapacityReply, CapacityStatus, Counters, ErrorsStatus, FleetKind, InsideRobot, RobotStatus,
    StationStatus, STATUS_SCHEMA,
};
use crate::eventlog::LogRecord;

/// Estimates a robot's `seq` may jump at once, and per fleet second after that: far above any
/// gossip rate (the station does not know the agents'), far below a forged `seq` near 2⁶⁴.
const SEQ_SLACK: u64 = 1024;
const MAX_SEQ_RATE: f64 = 1000.0;

/// Why an estimate was refused; [`Rejection::reason`] is the counter's name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// The key is not `agent/<robot>/estimate` of this fleet.
    #[error("key `{0}` is not an estimate key of this fleet")]
    BadKey(String),
    /// The payload failed strict decoding.
    #[error("{0}")]
    Wire(#[from] WireError),
    /// The payload's robot differs from the key's.
    #[error("estimate of robot `{payload}` published on the key of `{key}`")]
    RobotMismatch { key: String, payload: String },
    /// Same incarnation, sequence number not above the last one.
    #[error("robot `{robot}`: sequence {seq} not above the last accepted {last}")]
    OutOfOrder { robot: String, seq: u64, last: u64 },
    /// Same incarnation, a sequence number further ahead than any sender could have counted.
    #[error("robot `{robot}`: sequence {seq} jumps too far beyond the last accepted {last}")]
    SeqJump { robot: String, seq: u64, last: u64 },
    /// Another incarnation with an older stamp: a second process with the same id, or a replay.
    #[error("robot `{robot}`: incarnation {incarnation} with stamp {stamp} s older than the current one's {last_stamp} s (duplicate robot id?)")]
    Duplicate {
        robot: String,
        incarnation: u64,
        stamp: f64,
        last_stamp: f64,
    },
}

impl Rejection {
    /// The counter name of this rejection in the status `counters.rejected` map.
    pub fn reason(&self) -> &'static str {
        match self {
            Rejection::BadKey(_) => "bad_key",
            Rejection::Wire(WireError::Version { .. }) => "version",
            Rejection::Wire(WireError::TrailingBytes { .. }) => "trailing_bytes",
            Rejection::Wire(WireError::Malformed(_)) => "malformed",
            Rejection::Wire(WireError::NonFinite { .. }) => "non_finite",
            Rejection::Wire(WireError::Invalid { .. }) => "invalid_value",
            Rejection::Wire(WireError::Id(_)) => "bad_id",
            Rejection::RobotMismatch { .. } => "robot_mismatch",
            Rejection::OutOfOrder { .. } => "out_of_order",
            Rejection::SeqJump { .. } => "seq_jump",
            Rejection::Duplicate { .. } => "duplicate",
        }
    }
}

/// Why a capacity question could not be answered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CapacityRequestError {
    /// No robot is seen, no battery is configured, and the selector gives none.
    #[error(
        "no robot is seen and no fallback battery is configured: give v0, k_b, k_e and v_lb in \
         the selector (or `capacity_discharge` in the station config)"
    )]
    NoBattery,
    /// No robot is seen and the selector gives no `robots`.
    #[error("no robot is seen: give `robots=N` in the selector")]
    NoRobots,
    /// The capacity module refused the inputs.
    #[error(transparent)]
    Capacity(#[from] CapacityError),
}

/// The fixed parameters of a station.
#[derive(Debug, Clone, PartialEq)]
pub struct CoreConfig {
    pub fleet: FleetId,
    pub station: StationId,
    /// m, station centre `x_c`.
    pub position: [f64; 2],
    /// m, charging radius `δ`, the queue ring, the queue dwell, and `δ_t`.
    pub occupancy: OccupancyConfig,
    /// s, charging time `T_ch`.
    pub t_ch: f64,
    /// s (fleet clock): a robot silent this long is not counted and, if inside, departs as lost.
    pub stale_after: f64,
    /// How many recent steady separation errors the `live` statistics cover.
    pub stats_window: usize,
    /// How many recent separations the status lists.
    pub status_separations: usize,
    /// Battery for capacity answers when no robot is seen.
    pub fallback_discharge: Option<Discharge>,
}

#[derive(Debug, Clone, PartialEq)]
struct Seen {
    seq: u64,
    incarnation: u64,
    stamp: f64,
    position: [f64; 2],
    distance: f64,
    voltage: f64,
    v_m: f64,
    t_a: f64,
    phase: Phase,
    discharge: Discharge,
}

#[derive(Debug, Clone, PartialEq, Default)]
struct RobotView {
    /// Liveliness: `Some(true)` up, `Some(false)` down, `None` never heard.
    alive: Option<bool>,
    last: Option<Seen>,
    /// s, fleet clock when the last accepted estimate arrived (or the restore time).
    last_rx: f64,
}

/// What changed in the feasibility of the current fleet since the last status.
#[derive(Debug, Clone, PartialEq)]
pub enum FeasibilityChange {
    BecameInfeasible(Vec<String>),
    BecameFeasible,
}

/// The station state machine.
#[derive(Debug)]
pub struct StationCore {
    cfg: CoreConfig,
    tracker: ArrivalTracker,
    robots: BTreeMap<RobotId, RobotView>,
    counters: Counters,
    last_feasible: Option<bool>,
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl StationCore {
    pub fn new(cfg: CoreConfig) -> Self {
        Self {
            tracker: ArrivalTracker::new(cfg.occupancy),
            cfg,
            robots: BTreeMap::new(),
            counters: Counters::default(),
            last_feasible: None,
        }
    }

    #[cfg(test)]
    pub fn tracker(&self) -> &ArrivalTracker {
        &self.tracker
    }

    pub fn counters_mut(&mut self) -> &mut Counters {
        &mut self.counters
    }

    /// Rebuilds the tracker's history (cycles, separations, overlaps, queueing, who was
    /// inside) from logged records, oldest first, by replaying them through the tracker.
    /// Robots left inside are forgotten (as lost) if they stay silent for `stale_after` after
    /// `now`. Returns the number of records whose replay did not reproduce the logged event.
    pub fn restore(&mut self, now: f64, records: &[LogRecord]) -> u64 {
        let occ = self.cfg.occupancy;
        let outside = occ.radius + occ.queue_ring + 1.0;
        let ring = occ.radius + 0.5 * occ.queue_ring;
        let mut regenerated = Vec::new();
        let mut mismatches = 0u64;
        for rec in records {
            regenerated.clear();
            match &rec.event {
                OccupancyEvent::Arrival {
                    t,
                    robot,
                    separation,
                    ..
                } => {
                    if let Some(s) = separation {
                        self.tracker.set_delta_t(s.separation - s.error);
                    }
                    self.tracker.observe(*t, robot, 0.0, &mut regenerated);
                    self.tracker.set_delta_t(occ.delta_t);
                }
                OccupancyEvent::Departure { t, robot, lost, .. } => {
                    if *lost {
                        self.tracker.forget(*t, robot, &mut regenerated);
                    } else {
                        self.tracker.observe(*t, robot, outside, &mut regenerated);
                    }
                }
                // Regenerated by the arrival that follows it in the log.
                OccupancyEvent::Overlap { .. } => continue,
                OccupancyEvent::Queueing {
                    t, robot, waited, ..
                } => {
                    self.tracker
                        .observe(*t - *waited, robot, ring, &mut regenerated);
                    self.tracker.observe(*t, robot, ring, &mut regenerated);
                }
            }
            let reproduced = regenerated.iter().any(|e| same_kind(e, &rec.event));
            if !reproduced {
                mismatches += 1;
            }
        }
        let inside: Vec<String> = self.tracker.inside().map(|(r, _)| r.to_owned()).collect();
        for robot in inside {
            if let Ok(id) = RobotId::new(robot) {
                self.robots.entry(id).or_default().last_rx = now;
            }
        }
        self.counters.restored_events = records.len() as u64;
        mismatches
    }

    /// Feeds one estimate sample (key and payload as received) at fleet time `now`. Accepted
    /// estimates move the tracker, whose events go to `events`.
    pub fn on_estimate(
        &mut self,
        now: f64,
        key: &str,
        payload: &[u8],
        events: &mut Vec<OccupancyEvent>,
    ) -> Result<(), Rejection> {
        self.counters.estimates_received += 1;
        let result = self.accept(now, key, payload, events);
        match &result {
            Ok(()) => self.counters.estimates_accepted += 1,
            Err(r) => {
                *self
                    .counters
                    .rejected
                    .entry(r.reason().to_owned())
                    .or_default() += 1;
                self.counters.rejected_total += 1;
            }
        }
        result
    }

    fn accept(
        &mut self,
        now: f64,
        key: &str,
        payload: &[u8],
        events: &mut Vec<OccupancyEvent>,
    ) -> Result<(), Rejection> {
        let robot = keys::parse_robot_from_estimate_key(&self.cfg.fleet, key)
            .ok_or_else(|| Rejection::BadKey(key.chars().take(200).collect()))?;
        let e = wire::decode(payload)?;
        if e.robot != robot {
            return Err(Rejection::RobotMismatch {
                key: robot.into_string(),
                payload: e.robot.into_string(),
            });
        }
        let view = self.robots.entry(robot.clone()).or_default();
        if let Some(last) = &view.last {
            if e.incarnation == last.incarnation {
                if e.seq <= last.seq {
                    return Err(Rejection::OutOfOrder {
                        robot: robot.into_string(),
                        seq: e.seq,
                        last: last.seq,
                    });
                }
                let elapsed = now - view.last_rx;
                if seq_jump(last.seq, e.seq, elapsed, SEQ_SLACK, MAX_SEQ_RATE) {
                    return Err(Rejection::SeqJump {
                        robot: robot.into_string(),
                        seq: e.seq,
                        last: last.seq,
                    });
                }
            } else if e.stamp < last.stamp {
                return Err(Rejection::Duplicate {
                    robot: robot.into_string(),
                    incarnation: e.incarnation,
                    stamp: e.stamp,
                    last_stamp: last.stamp,
                });
            }
        }
        let d = distance(e.position, self.cfg.position);
        view.last = Some(Seen {
            seq: e.seq,
            incarnation: e.incarnation,
            stamp: e.stamp,
            position: e.position,
            distance: d,
            voltage: e.voltage,
            v_m: e.v_m,
            t_a: e.t_a,
            phase: e.phase,
            discharge: e.discharge,
        });
        view.last_rx = now;
        // A robot heard again after being declared lost is back.
        if view.alive == Some(false) {
            view.alive = None;
        }
        self.tracker.observe(e.stamp, robot.as_str(), d, events);
        Ok(())
    }

    /// Liveliness of `robot` changed: `up` for a new token, `false` when it vanished (the
    /// robot is forgotten: if inside, it departs as lost).
    pub fn on_liveliness(
        &mut self,
        now: f64,
        robot: &RobotId,
        up: bool,
        events: &mut Vec<OccupancyEvent>,
    ) {
        let view = self.robots.entry(robot.clone()).or_default();
        view.alive = Some(up);
        if up {
            self.counters.liveliness_up += 1;
        } else {
            self.counters.liveliness_down += 1;
            self.tracker.forget(now, robot.as_str(), events);
        }
    }

    /// Periodic housekeeping at `now`: robots silent for `stale_after` are forgotten.
    pub fn tick(&mut self, now: f64, events: &mut Vec<OccupancyEvent>) {
        let inside: Vec<String> = self.tracker.inside().map(|(r, _)| r.to_owned()).collect();
        for robot in inside {
            let silent = RobotId::new(robot.as_str())
                .ok()
                .and_then(|id| self.robots.get(&id))
                .is_none_or(|v| now - v.last_rx > self.cfg.stale_after);
            if silent {
                let before = events.len();
                self.tracker.forget(now, &robot, events);
                if events.len() > before {
                    self.counters.forgotten_stale += 1;
                }
            }
        }
    }

    fn is_seen(&self, now: f64, v: &RobotView) -> bool {
        v.last.is_some() && v.alive != Some(false) && now - v.last_rx <= self.cfg.stale_after
    }

    /// The robots counted for capacity now, with their advertised discharge.
    pub fn seen(&self, now: f64) -> Vec<(RobotId, Discharge)> {
        self.robots
            .iter()
            .filter(|(_, v)| self.is_seen(now, v))
            .filter_map(|(id, v)| v.last.as_ref().map(|s| (id.clone(), s.discharge)))
            .collect()
    }

    /// The capacity query for the robots seen at `now` with the overrides of `what_if`.
    ///
    /// * Battery overridden (any of `v0`, `k_b`, `k_e`, `v_lb`) or no robot seen: a
    ///   homogeneous fleet whose battery is the neediest seen robot's (or the fallback),
    ///   with the given parameters replaced.
    /// * Every seen robot advertises the same discharge: homogeneous, `N` = robots seen.
    /// * Otherwise heterogeneous (Remark 9), common `v0` required, `v_lb` the highest
    ///   advertised; with `robots=N` other than the count seen, homogeneous with the neediest
    ///   robot's battery (the conservative answer).
    pub fn capacity_query(
        &self,
        now: f64,
        what_if: &WhatIf,
    ) -> Result<(CapacityQuery, FleetKind, Vec<RobotId>), CapacityRequestError> {
        let seen = self.seen(now);
        let ids: Vec<RobotId> = seen.iter().map(|(id, _)| id.clone()).collect();
        let t_ch = what_if.t_ch.unwrap_or(self.cfg.t_ch);
        let delta_t = Some(what_if.delta_t.unwrap_or(self.cfg.occupancy.delta_t));
        let neediest = seen
            .iter()
            .map(|(_, d)| *d)
            .min_by(|a, b| t_a_full(a).total_cmp(&t_a_full(b)));
        let all_same = seen.windows(2).all(|w| w[0].1 == w[1].1);
        let robots = what_if.robots.unwrap_or(seen.len() as u64);
        let homogeneous = |d: Discharge| -> Result<CapacityQuery, CapacityRequestError> {
            if robots == 0 {
                return Err(CapacityRequestError::NoRobots);
            }
            Ok(CapacityQuery::Exponential {
                fleet: FleetDischarge::Homogeneous {
                    battery: ExponentialBattery::new(d.v0, d.k_b, d.k_e)
                        .map_err(CapacityError::from)?,
                    robots,
                },
                v_lb: d.v_lb,
                t_ch,
                delta_t,
            })
        };
        if what_if.overrides_battery() || seen.is_empty() {
            let base = neediest.or(self.cfg.fallback_discharge);
            let full = [what_if.v0, what_if.k_b, what_if.k_e, what_if.v_lb]
                .iter()
                .all(Option::is_some);
            let base = match (base, full) {
                (Some(b), _) => b,
                (None, true) => Discharge {
                    v0: 0.0,
                    k_b: 0.0,
                    k_e: 0.0,
                    v_lb: 0.0,
                },
                (None, false) => return Err(CapacityRequestError::NoBattery),
            };
            let d = Discharge {
                v0: what_if.v0.unwrap_or(base.v0),
                k_b: what_if.k_b.unwrap_or(base.k_b),
                k_e: what_if.k_e.unwrap_or(base.k_e),
                v_lb: what_if.v_lb.unwrap_or(base.v_lb),
            };
            return Ok((homogeneous(d)?, FleetKind::Homogeneous, ids));
        }
        if all_same || robots != seen.len() as u64 {
            let d = if all_same { Some(seen[0].1) } else { neediest };
            let d = d.ok_or(CapacityRequestError::NoBattery)?;
            return Ok((homogeneous(d)?, FleetKind::Homogeneous, ids));
        }
        let v0 = seen[0].1.v0;
        let v_lb = seen.iter().map(|(_, d)| d.v_lb).fold(f64::MIN, f64::max);
        let mut members = Vec::with_capacity(seen.len());
        for (id, d) in &seen {
            let battery = ExponentialBattery::new(d.v0, d.k_b, d.k_e).map_err(|source| {
                CapacityError::Robot {
                    id: id.clone(),
                    source,
                }
            })?;
            members.push(RobotDischarge {
                id: id.clone(),
                battery,
            });
        }
        Ok((
            CapacityQuery::Exponential {
                fleet: FleetDischarge::Heterogeneous {
                    v0,
                    robots: members,
                },
                v_lb,
                t_ch,
                delta_t,
            },
            FleetKind::Heterogeneous,
            ids,
        ))
    }

    /// The capacity answer for `what_if` at `now` (the queryable's reply body).
    pub fn capacity(
        &self,
        now: f64,
        what_if: &WhatIf,
    ) -> Result<CapacityReply, CapacityRequestError> {
        let (query, fleet, robots_seen) = self.capacity_query(now, what_if)?;
        let report = capacity_report(&query)?;
        Ok(CapacityReply {
            schema: STATUS_SCHEMA,
            station: self.cfg.station.as_str().to_owned(),
            stamp: now,
            what_if: !what_if.is_current(),
            fleet,
            robots_seen: robots_seen.into_iter().map(RobotId::into_string).collect(),
            v_m_bar: report.v_m_bar,
            report,
        })
    }

    fn capacity_status(&mut self, now: f64) -> (CapacityStatus, Option<FeasibilityChange>) {
        let answer = self.capacity(now, &WhatIf::default());
        let (status, feasible) = match answer {
            Ok(reply) => {
                let feasible = reply.report.feasible;
                let alarms: Vec<String> = reply
                    .report
                    .violations
                    .iter()
                    .map(ToString::to_string)
                    .collect();
                (
                    CapacityStatus {
                        feasible: Some(feasible),
                        v_m_bar: reply.v_m_bar,
                        delta_t_cr: Some(reply.report.delta_t_cr),
                        max_robots: reply.report.max_robots,
                        alarms,
                        fleet: Some(reply.fleet),
                        error: None,
                        report: Some(reply.report),
                    },
                    Some(feasible),
                )
            }
            Err(e) => (
                CapacityStatus {
                    feasible: None,
                    v_m_bar: None,
                    delta_t_cr: None,
                    max_robots: None,
                    alarms: Vec::new(),
                    fleet: None,
                    error: Some(e.to_string()),
                    report: None,
                },
                None,
            ),
        };
        let change = match (self.last_feasible, feasible) {
            (prev, Some(false)) if prev != Some(false) => {
                Some(FeasibilityChange::BecameInfeasible(status.alarms.clone()))
            }
            (Some(false), Some(true)) => Some(FeasibilityChange::BecameFeasible),
            _ => None,
        };
        if feasible.is_some() {
            self.last_feasible = feasible;
        }
        (status, change)
    }

    /// The status at `now`, and whether the current fleet's feasibility changed since the last
    /// call (for a loud log line).
    pub fn status(&mut self, now: f64) -> (StationStatus, Option<FeasibilityChange>) {
        let (capacity, change) = self.capacity_status(now);
        let occ = self.cfg.occupancy;
        let inside: Vec<InsideRobot> = self
            .tracker
            .inside()
            .map(|(robot, since)| InsideRobot {
                robot: robot.to_owned(),
                since,
                time_inside: now - since,
            })
            .collect();
        let mut robots: Vec<RobotStatus> = Vec::new();
        let cycles: BTreeMap<&str, u32> = self.tracker.cycles().collect();
        for (id, v) in &self.robots {
            let seen = self.is_seen(now, v);
            robots.push(RobotStatus {
                robot: id.as_str().to_owned(),
                alive: v.alive,
                seen,
                cycles: cycles.get(id.as_str()).copied().unwrap_or(0),
                inside: self.tracker.inside().any(|(r, _)| r == id.as_str()),
                last_stamp: v.last.as_ref().map(|s| s.stamp),
                age: v.last.as_ref().map(|_| now - v.last_rx),
                position: v.last.as_ref().map(|s| s.position),
                distance: v.last.as_ref().map(|s| s.distance),
                voltage: v.last.as_ref().map(|s| s.voltage),
                v_m: v.last.as_ref().map(|s| s.v_m),
                t_a: v.last.as_ref().map(|s| s.t_a),
                phase: v.last.as_ref().map(|s| s.phase),
                discharge: v.last.as_ref().map(|s| s.discharge),
            });
        }
        // Robots known only from the log (cycles but no view).
        for (robot, c) in &cycles {
            if !robots.iter().any(|r| r.robot == *robot) {
                robots.push(RobotStatus {
                    robot: (*robot).to_owned(),
                    cycles: *c,
                    ..RobotStatus::default()
                });
            }
        }
        robots.sort_by(|a, b| a.robot.cmp(&b.robot));
        let seps = self.tracker.separations();
        let last_separations =
            seps[seps.len().saturating_sub(self.cfg.status_separations)..].to_vec();
        let steady: Vec<f64> = self.tracker.steady_errors().collect();
        let live = &steady[steady.len().saturating_sub(self.cfg.stats_window)..];
        let status = StationStatus {
            schema: STATUS_SCHEMA,
            station: self.cfg.station.as_str().to_owned(),
            fleet: self.cfg.fleet.as_str().to_owned(),
            stamp: now,
            position: self.cfg.position,
            radius: occ.radius,
            queue_ring: occ.queue_ring,
            delta_t: occ.delta_t,
            t_ch: self.cfg.t_ch,
            occupancy: inside.len(),
            inside,
            robots,
            last_separations,
            errors: ErrorsStatus {
                window: self.cfg.stats_window,
                live: ErrorStats::of(live.iter().copied()),
                history: ErrorStats::of(steady.iter().copied()),
                all_separations: ErrorStats::of(seps.iter().map(|s| s.error)),
            },
            separations_total: seps.len(),
            overlaps: self.tracker.overlaps(),
            queueing: self.tracker.queueing(),
            capacity,
            counters: self.counters.clone(),
        };
        (status, change)
    }
}

fn t_a_full(d: &Discharge) -> f64 {
    ExponentialBattery::new(d.v0, d.k_b, d.k_e)
        .map(|b| b.full_discharge_time(d.v_lb))
        .ok()
        .filter(|t| t.is_finite())
        .unwrap_or(f64::INFINITY)
}

fn same_kind(a: &OccupancyEvent, b: &OccupancyEvent) -> bool {
    std::mem::discriminant(a) == std::mem::discriminant(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use homeward_common::wire::Estimate;

    fn disc(k_e: f64) -> Discharge {
        Discharge {
            v0: 8.1,
            k_b: 1.1911,
            k_e,
            v_lb: 7.2,
        }
    }

    fn core() -> StationCore {
        StationCore::new(CoreConfig {
            fleet: FleetId::new("f").expect("id"),
            station: StationId::new("s").expect("id"),
            position: [1.0, 1.0],
            occupancy: OccupancyConfig::new(0.3, 100.0),
            t_ch: 25.0,
            stale_after: 10.0,
            stats_window: 2,
            status_separations: 5,
            fallback_discharge: None,
        })
    }

    fn est(robot: &str, seq: u64, stamp: f64, pos: [f64; 2], k_e: f64) -> (String, Vec<u8>) {
        let e = Estimate {
            robot: RobotId::new(robot).expect("id"),
            seq,
            incarnation: 7,
            stamp,
            position: pos,
            voltage: 8.0,
            v_m: 7.3,
            t_a: 50.0,
            phase: Phase::Mission,
            discharge: disc(k_e),
        };
        let key = keys::estimate(&FleetId::new("f").expect("id"), &e.robot);
        (key, wire::encode(&e))
    }

    fn feed(
        c: &mut StationCore,
        robot: &str,
        seq: u64,
        t: f64,
        pos: [f64; 2],
    ) -> Vec<OccupancyEvent> {
        let (k, p) = est(robot, seq, t, pos, 0.0012);
        let mut ev = Vec::new();
        c.on_estimate(t, &k, &p, &mut ev).expect("accepted");
        ev
    }

    #[test]
    fn estimates_move_the_tracker_by_distance_to_the_station() {
        let mut c = core();
        assert!(feed(&mut c, "a", 1, 0.0, [5.0, 1.0]).is_empty());
        let ev = feed(&mut c, "a", 2, 10.0, [1.1, 1.1]);
        assert!(matches!(ev[..], [OccupancyEvent::Arrival { cycle: 1, .. }]));
        let ev = feed(&mut c, "b", 1, 11.0, [1.0, 1.2]);
        assert!(matches!(ev[0], OccupancyEvent::Overlap { .. }), "{ev:?}");
        let (st, _) = c.status(12.0);
        assert_eq!(st.occupancy, 2);
        assert_eq!(st.overlaps, 1);
        assert_eq!(st.counters.estimates_accepted, 3);
    }

    #[test]
    fn bad_estimates_are_counted_by_reason() {
        let mut c = core();
        let mut ev = Vec::new();
        let (k, p) = est("a", 5, 1.0, [0.0, 0.0], 0.0012);
        c.on_estimate(1.0, &k, &p, &mut ev).expect("accepted");
        let r = c.on_estimate(1.0, &k, &p, &mut ev).expect_err("replay");
        assert_eq!(r.reason(), "out_of_order");
        let r = c
            .on_estimate(1.0, &k, b"\x01garbage", &mut ev)
            .expect_err("bad");
        assert_eq!(r.reason(), "malformed");
        let r = c
            .on_estimate(1.0, &k, &[9, 0], &mut ev)
            .expect_err("version");
        assert_eq!(r.reason(), "version");
        let mut long = p.clone();
        long.push(0);
        assert_eq!(
            c.on_estimate(1.0, &k, &long, &mut ev)
                .expect_err("t")
                .reason(),
            "trailing_bytes"
        );
        let (k2, _) = est("b", 1, 1.0, [0.0, 0.0], 0.0012);
        assert_eq!(
            c.on_estimate(1.0, &k2, &p, &mut ev)
                .expect_err("m")
                .reason(),
            "robot_mismatch"
        );
        assert_eq!(
            c.on_estimate(1.0, "x/y", &p, &mut ev)
                .expect_err("k")
                .reason(),
            "bad_key"
        );
        let (st, _) = c.status(2.0);
        assert_eq!(st.counters.rejected_total, 6);
        assert_eq!(st.counters.rejected.get("malformed"), Some(&1));
        assert_eq!(st.counters.estimates_accepted, 1);
    }

    /// Regression: a forged estimate reusing a robot's (public) incarnation with a `seq` near
    /// 2⁶⁴ used to be followed, and the real robot was then refused as out of order.
    #[test]
    fn a_seq_near_the_top_cannot_lock_the_real_robot_out() {
        let mut c = core();
        let mut ev = Vec::new();
        feed(&mut c, "a", 5, 1.0, [3.0, 1.0]);
        let (k, forged) = est("a", u64::MAX - 3, 1.1, [1.0, 1.0], 0.0012);
        let r = c.on_estimate(1.1, &k, &forged, &mut ev).expect_err("jump");
        assert_eq!(r.reason(), "seq_jump");
        assert!(ev.is_empty(), "no false arrival");
        assert!(
            feed(&mut c, "a", 6, 1.2, [3.0, 1.0]).is_empty(),
            "the real stream goes on"
        );
        let (st, _) = c.status(2.0);
        assert_eq!(st.counters.rejected.get("seq_jump"), Some(&1));
    }

    #[test]
    fn capacity_follows_the_seen_fleet() {
        let mut c = core();
        assert_eq!(
            c.capacity(0.0, &WhatIf::default()).expect_err("nobody"),
            CapacityRequestError::NoBattery
        );
        let mut ev = Vec::new();
        for (i, r) in ["a", "b", "c"].iter().enumerate() {
            let (k, p) = est(r, 1, 0.0, [9.0, 9.0], 0.0012);
            c.on_estimate(i as f64, &k, &p, &mut ev).expect("ok");
        }
        let reply = c.capacity(2.0, &WhatIf::default()).expect("answer");
        assert_eq!(reply.fleet, FleetKind::Homogeneous);
        assert_eq!(reply.report.robots, 3);
        assert_eq!(reply.report.delta_t, Some(100.0));
        let want = capacity_report(&CapacityQuery::Exponential {
            fleet: FleetDischarge::Homogeneous {
                battery: ExponentialBattery::new(8.1, 1.1911, 0.0012).expect("b"),
                robots: 3,
            },
            v_lb: 7.2,
            t_ch: 25.0,
            delta_t: Some(100.0),
        })
        .expect("report");
        assert_eq!(reply.report, want);
        // A faster discharger makes it heterogeneous.
        let (k, p) = est("d", 1, 0.0, [9.0, 9.0], 0.00195);
        c.on_estimate(3.0, &k, &p, &mut ev).expect("ok");
        let reply = c.capacity(3.0, &WhatIf::default()).expect("answer");
        assert_eq!(reply.fleet, FleetKind::Heterogeneous);
        assert_eq!(
            reply.report.neediest.as_ref().map(RobotId::as_str),
            Some("d")
        );
        // What-if robots=8 on a mixed fleet: homogeneous with the neediest battery.
        let w = WhatIf {
            robots: Some(8),
            delta_t: Some(120.0),
            ..WhatIf::default()
        };
        let reply = c.capacity(3.0, &w).expect("answer");
        assert!(reply.what_if);
        assert_eq!(reply.report.k_e, Some(0.00195));
        assert_eq!(reply.report.robots, 8);
        // Stale robots are not counted.
        assert!(c.seen(100.0).is_empty());
    }

    #[test]
    fn infeasibility_is_reported_once_per_change() {
        let mut c = core();
        let (st, change) = c.status(0.0);
        assert_eq!(st.capacity.feasible, None);
        assert!(st.capacity.error.is_some());
        assert_eq!(change, None);
        // Seven robots at δ_t = 100 s: feasible (δ_t,cr = 171.3 s).
        for i in 0..7 {
            let (k, p) = est(&format!("r{i}"), 1, 0.0, [9.0, 9.0], 0.0012);
            c.on_estimate(0.0, &k, &p, &mut Vec::new()).expect("ok");
        }
        let (st, change) = c.status(1.0);
        assert_eq!(st.capacity.feasible, Some(true));
        assert!(st.capacity.v_m_bar.is_some());
        assert_eq!(change, None);
        // A fast discharger makes δ_t = 100 s too long for eight robots.
        let (k, p) = est("fast", 1, 0.0, [9.0, 9.0], 0.00195);
        c.on_estimate(1.0, &k, &p, &mut Vec::new()).expect("ok");
        let (st, change) = c.status(2.0);
        assert_eq!(st.capacity.feasible, Some(false));
        assert!(!st.capacity.alarms.is_empty());
        assert!(matches!(change, Some(FeasibilityChange::BecameInfeasible(a)) if !a.is_empty()));
        let (_, change) = c.status(3.0);
        assert_eq!(change, None, "reported once");
    }

    #[test]
    fn restore_rebuilds_history_from_the_log() {
        let mut live = core();
        let mut all = Vec::new();
        for (robot, t, pos) in [
            ("a", 0.0, [1.0, 1.0]),
            ("a", 20.0, [3.0, 3.0]),
            ("b", 100.0, [1.0, 1.0]),
            ("c", 101.0, [1.1, 1.0]),
            ("b", 120.0, [3.0, 3.0]),
            ("c", 130.0, [3.0, 3.0]),
            ("a", 190.0, [1.0, 1.0]),
        ] {
            let seq = (t as u64) + 1;
            all.extend(feed(&mut live, robot, seq, t, pos));
        }
        let records: Vec<LogRecord> = all
            .iter()
            .enumerate()
            .map(|(i, e)| LogRecord {
                seq: i as u64 + 1,
                station: "s".into(),
                wall: 0.0,
                event: e.clone(),
            })
            .collect();
        let mut restored = core();
        assert_eq!(restored.restore(200.0, &records), 0);
        let t = restored.tracker();
        assert_eq!(t.separations(), live.tracker().separations());
        assert_eq!(t.overlaps(), 1);
        assert_eq!(t.cycles_of("a"), 2);
        assert_eq!(t.inside().map(|(r, _)| r).collect::<Vec<_>>(), ["a"]);
        // `a` stays silent: forgotten as lost after stale_after.
        let mut ev = Vec::new();
        restored.tick(205.0, &mut ev);
        assert!(ev.is_empty());
        restored.tick(211.0, &mut ev);
        assert!(matches!(
            ev[..],
            [OccupancyEvent::Departure { lost: true, .. }]
        ));
    }
}
