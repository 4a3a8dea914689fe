//! The station's state machine, sans IO: fed decoded-or-not estimate payloads, liveliness
//! changes and clock ticks (time passed in, fleet clock seconds), it keeps the
//! [`ArrivalTracker`], the robots it hears, counters, and answers capacity and status.
//!
//! Estimates are admitted by the agents' own [`PeerTable`] rules (clock bounds, order,
//! sequence jumps, one incarnation per robot id, membership, plausibility), so a second
//! process with a robot's id, a replay or a stamp from the future moves nothing: the station
//! trusts a stream as little as a robot does. A quarantined robot still moves the occupancy
//! (its position is what the station observes) but is not counted for capacity.
//!
//! The service ([`super::run`]) owns one of these and does the Zenoh and file IO around it.

use std::collections::BTreeMap;

use homeward_common::ids::{FleetId, RobotId, StationId};
use homeward_common::keys;
use homeward_common::occupancy::{ArrivalTracker, ErrorStats, OccupancyConfig, OccupancyEvent};
use homeward_common::peers::{PeerTable, PeerTableConfig, Reject};
use homeward_common::wire::{Discharge, DischargeModel};

use super::capacity::{self, CapacityRequestError, Defaults};
use super::selector::WhatIf;
use super::status::{
    CapacityReply, CapacityStatus, Counters, DuplicateStatus, ErrorsStatus, InsideRobot, LogStatus,
    QuarantineStatus, RobotStatus, StationStatus, STATUS_SCHEMA,
};
use crate::eventlog::LogRecord;

/// Why an estimate was refused; [`Rejection::reason`] is the counter's name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// The key is not `agent/<robot>/estimate` of this fleet.
    #[error("key `{0}` is not an estimate key of this fleet")]
    BadKey(String),
    /// Refused by the admission rules.
    #[error("{reason}: {detail}")]
    Refused { reason: Reject, detail: String },
}

impl Rejection {
    /// The counter name of this rejection in the status `counters.rejected` map.
    pub fn reason(&self) -> &'static str {
        match self {
            Rejection::BadKey(_) => "bad_key",
            Rejection::Refused { reason, .. } => reason.as_str(),
        }
    }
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
    /// s (fleet clock): a robot silent this long is not counted and, if inside, departs as
    /// lost (never before the reconnect window after a start has passed).
    pub stale_after: f64,
    /// How many recent steady separation errors the `live` statistics cover.
    pub stats_window: usize,
    /// How many recent separations the status lists.
    pub status_separations: usize,
    /// Battery for capacity answers when no robot is seen.
    pub fallback_discharge: Option<Discharge>,
    /// Admission and plausibility rules (`max_age` = `stale_after`).
    pub peers: PeerTableConfig,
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
    peers: PeerTable,
    /// Robots the log left inside, with the fleet time they were restored: heard of since.
    restored: BTreeMap<RobotId, f64>,
    /// s, fleet time before which no robot departs as lost for silence (the reconnect window
    /// after a start).
    grace_until: f64,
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
            peers: PeerTable::observer(cfg.peers.clone()),
            cfg,
            restored: BTreeMap::new(),
            grace_until: f64::NEG_INFINITY,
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

    /// No robot departs as lost for silence before fleet time `until` (the service calls this
    /// once its session is up, with the reconnect window: robots had no chance to be heard).
    pub fn hold_departures_until(&mut self, until: f64) {
        self.grace_until = self.grace_until.max(until);
    }

    /// Rebuilds the tracker's history (cycles, separations, overlaps, queueing, who was
    /// inside) from logged records, oldest first, by replaying them through the tracker.
    /// Robots left inside are forgotten (as lost) if they stay silent for `stale_after` after
    /// `now` and past the reconnect window. Returns the number of records whose replay did not
    /// reproduce the logged event.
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
                self.restored.insert(id, now);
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
        self.peers
            .offer_bytes(&robot, payload, now)
            .map_err(|(reason, detail)| Rejection::Refused { reason, detail })?;
        let Some(entry) = self.peers.get(&robot) else {
            return Ok(());
        };
        let (stamp, d) = (
            entry.estimate.stamp,
            distance(entry.estimate.position, self.cfg.position),
        );
        self.restored.remove(&robot);
        self.tracker.observe(stamp, robot.as_str(), d, events);
        Ok(())
    }

    /// Liveliness of `robot` changed: `up` for a new token, `false` when it vanished (the
    /// robot is forgotten: if inside, it departs as lost). Returns the changes seen so far (a
    /// remote sender controls them: the shell rate-limits its log on this count).
    pub fn on_liveliness(
        &mut self,
        now: f64,
        robot: &RobotId,
        up: bool,
        events: &mut Vec<OccupancyEvent>,
    ) -> u64 {
        self.peers.liveliness(robot, up);
        if up {
            self.counters.liveliness_up += 1;
        } else {
            self.counters.liveliness_down += 1;
            self.restored.remove(robot);
            self.tracker.forget(now, robot.as_str(), events);
        }
        self.counters.liveliness_up + self.counters.liveliness_down
    }

    /// s, fleet time `robot` was last heard (an accepted estimate, or restored from the log).
    fn last_heard(&self, robot: &RobotId) -> Option<f64> {
        let heard = self.peers.get(robot).map(|e| e.received_at);
        match (heard, self.restored.get(robot)) {
            (Some(a), Some(b)) => Some(a.max(*b)),
            (a, b) => a.or(b.copied()),
        }
    }

    /// Periodic housekeeping at `now`: robots inside that were silent for `stale_after` are
    /// forgotten (departing as lost) once the reconnect window has passed; robots long gone
    /// leave the table.
    pub fn tick(&mut self, now: f64, events: &mut Vec<OccupancyEvent>) {
        if now >= self.grace_until {
            let inside: Vec<String> = self.tracker.inside().map(|(r, _)| r.to_owned()).collect();
            for robot in inside {
                let silent = RobotId::new(robot.as_str())
                    .ok()
                    .and_then(|id| self.last_heard(&id))
                    .is_none_or(|t| now - t > self.cfg.stale_after);
                if silent {
                    let before = events.len();
                    self.tracker.forget(now, &robot, events);
                    if let Ok(id) = RobotId::new(robot.as_str()) {
                        self.restored.remove(&id);
                    }
                    if events.len() > before {
                        self.counters.forgotten_stale += 1;
                    }
                }
            }
        }
        self.peers.prune(now, 10.0 * self.cfg.stale_after);
        let peers = &self.peers;
        self.tracker
            .forget_idle(|robot| RobotId::new(robot).is_ok_and(|id| peers.get(&id).is_some()));
    }

    /// The robots counted for capacity now, with their advertised discharge: heard within
    /// `stale_after`, token not down, not quarantined.
    pub fn seen(&self, now: f64) -> Vec<(RobotId, DischargeModel)> {
        self.peers
            .summary(now)
            .into_iter()
            .filter(|p| p.in_view)
            .filter_map(|p| p.entry.map(|e| (p.robot.clone(), e.estimate.discharge)))
            .collect()
    }

    fn defaults(&self) -> Defaults {
        Defaults {
            t_ch: self.cfg.t_ch,
            delta_t: self.cfg.occupancy.delta_t,
            fallback: self.cfg.fallback_discharge,
            model: self.cfg.peers.model,
        }
    }

    /// The capacity answer for `what_if` at `now` (the queryable's reply body).
    pub fn capacity(
        &self,
        now: f64,
        what_if: &WhatIf,
    ) -> Result<CapacityReply, CapacityRequestError> {
        let seen = self.seen(now);
        let (query, fleet) = capacity::query(&seen, &self.defaults(), what_if)?;
        let (report, problems) = capacity::report(&query)?;
        Ok(CapacityReply {
            schema: STATUS_SCHEMA,
            station: self.cfg.station.as_str().to_owned(),
            stamp: now,
            what_if: !what_if.is_current(),
            fleet,
            robots_seen: seen.into_iter().map(|(id, _)| id.into_string()).collect(),
            v_m_bar: report.v_m_bar,
            report,
            problems,
        })
    }

    fn capacity_status(&mut self, now: f64) -> (CapacityStatus, Option<FeasibilityChange>) {
        let answer = self
            .capacity(now, &WhatIf::default())
            .map(|r| (r.report, r.problems, r.fleet));
        let status = capacity::status(answer);
        let feasible = status.feasible;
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

    fn robots_status(&self, now: f64) -> Vec<RobotStatus> {
        let cycles: BTreeMap<&str, u32> = self.tracker.cycles().collect();
        let mut robots: Vec<RobotStatus> = Vec::new();
        for p in self.peers.summary(now) {
            let e = p.entry.map(|e| &e.estimate);
            robots.push(RobotStatus {
                robot: p.robot.as_str().to_owned(),
                alive: p.alive,
                seen: p.in_view,
                cycles: cycles.get(p.robot.as_str()).copied().unwrap_or(0),
                inside: self.tracker.inside().any(|(r, _)| r == p.robot.as_str()),
                last_stamp: e.map(|e| e.stamp),
                age: p.entry.map(|e| now - e.received_at),
                position: e.map(|e| e.position),
                distance: e.map(|e| distance(e.position, self.cfg.position)),
                voltage: e.map(|e| e.voltage),
                v_m: e.map(|e| e.v_m),
                t_a: e.map(|e| e.t_a),
                phase: e.map(|e| e.phase),
                discharge: e.map(|e| e.discharge),
                incarnation: e.map(|e| e.incarnation),
                quarantine: p.quarantine.map(|q| QuarantineStatus {
                    reason: q.reason.as_str().to_owned(),
                    since: q.since,
                    until: q.until,
                    offences: q.offences,
                }),
            });
        }
        // Robots known only from the log (cycles or inside, but not heard this run).
        let inside: Vec<&str> = self.tracker.inside().map(|(r, _)| r).collect();
        let from_log = cycles.keys().copied().chain(inside.iter().copied());
        for robot in from_log {
            if !robots.iter().any(|r| r.robot == robot) {
                robots.push(RobotStatus {
                    robot: robot.to_owned(),
                    cycles: cycles.get(robot).copied().unwrap_or(0),
                    inside: inside.contains(&robot),
                    ..RobotStatus::default()
                });
            }
        }
        robots.sort_by(|a, b| a.robot.cmp(&b.robot));
        robots
    }

    /// The status at `now` (the log's health passed in), and whether the current fleet's
    /// feasibility changed since the last call (for a loud log line).
    pub fn status(
        &mut self,
        now: f64,
        log: &LogStatus,
    ) -> (StationStatus, Option<FeasibilityChange>) {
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
        let seps = self.tracker.separations();
        let last_separations =
            seps[seps.len().saturating_sub(self.cfg.status_separations)..].to_vec();
        let steady: Vec<f64> = self.tracker.steady_errors().collect();
        let live = &steady[steady.len().saturating_sub(self.cfg.stats_window)..];
        let duplicates = self
            .peers
            .duplicates()
            .iter()
            .map(|(robot, d)| DuplicateStatus {
                robot: robot.as_str().to_owned(),
                accepted_incarnation: d.accepted_incarnation,
                rival_incarnation: d.rival_incarnation,
                rejected: d.rejected,
                last_seen: d.last_seen,
            })
            .collect();
        let mut counters = self.counters.clone();
        counters.liveliness_refused = self.peers.liveliness_refused();
        counters.verdicts = self
            .peers
            .suspicions()
            .filter(|(_, n)| *n > 0)
            .map(|(s, n)| (s.as_str().to_owned(), n))
            .collect();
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
            robots: self.robots_status(now),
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
            duplicates,
            log: log.clone(),
            counters,
        };
        (status, change)
    }
}

fn same_kind(a: &OccupancyEvent, b: &OccupancyEvent) -> bool {
    std::mem::discriminant(a) == std::mem::discriminant(b)
}

#[cfg(test)]
#[path = "core_tests.rs"]
pub(crate) mod tests;
