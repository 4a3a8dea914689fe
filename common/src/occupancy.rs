//! Occupancy of a charging station and the statistics of arrivals at it.
//!
//! One tracker serves the simulator and the station service, so that both measure
//! separations, overlaps and queueing the same way. It is fed positions (as distances to the
//! station centre) with their times and emits events.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What counts as inside, queueing, and a good separation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OccupancyConfig {
    /// m, charging radius `δ`: inside when `D ≤ radius`.
    pub radius: f64,
    /// s, desired separation of consecutive arrivals `δ_t`.
    pub delta_t: f64,
    /// m, width of the ring outside the region where a robot counts as waiting. Default 0.3.
    pub queue_ring: f64,
    /// s, a robot in the ring this long while another is inside is queueing. Default 5.
    pub queue_dwell: f64,
}

impl OccupancyConfig {
    pub fn new(radius: f64, delta_t: f64) -> Self {
        Self {
            radius,
            delta_t,
            queue_ring: 0.3,
            queue_dwell: 5.0,
        }
    }
}

/// One consecutive-arrival pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Separation {
    /// s, time of the later arrival.
    pub t: f64,
    pub earlier: String,
    pub later: String,
    /// s, time between the two arrivals.
    pub separation: f64,
    /// s, `separation − δ_t`: negative when the pair came too close.
    pub error: f64,
    /// The later arrival is that robot's first: the fleet was still converging.
    pub first_cycle: bool,
}

/// Something that happened at the station.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum OccupancyEvent {
    /// A robot entered the charging region.
    Arrival {
        t: f64,
        robot: String,
        /// Arrivals of this robot so far, this one included.
        cycle: u32,
        /// The separation from the previous arrival (of any robot), if there was one.
        separation: Option<Separation>,
    },
    /// A robot left the region (or was lost from view while inside: `lost`).
    Departure {
        t: f64,
        robot: String,
        /// s, time spent inside.
        time_inside: f64,
        lost: bool,
    },
    /// A robot entered while others were inside.
    Overlap {
        t: f64,
        robot: String,
        inside: Vec<String>,
    },
    /// A robot waited in the ring around the region while another was inside.
    Queueing {
        t: f64,
        robot: String,
        /// s, how long it had been in the ring.
        waited: f64,
        inside: Vec<String>,
    },
}

impl OccupancyEvent {
    /// s, when it happened.
    pub fn t(&self) -> f64 {
        match self {
            OccupancyEvent::Arrival { t, .. }
            | OccupancyEvent::Departure { t, .. }
            | OccupancyEvent::Overlap { t, .. }
            | OccupancyEvent::Queueing { t, .. } => *t,
        }
    }

    /// The robot it is about.
    pub fn robot(&self) -> &str {
        match self {
            OccupancyEvent::Arrival { robot, .. }
            | OccupancyEvent::Departure { robot, .. }
            | OccupancyEvent::Overlap { robot, .. }
            | OccupancyEvent::Queueing { robot, .. } => robot,
        }
    }

    /// Its `kind` tag on the wire: `arrival`, `departure`, `overlap` or `queueing`.
    pub fn kind(&self) -> &'static str {
        match self {
            OccupancyEvent::Arrival { .. } => "arrival",
            OccupancyEvent::Departure { .. } => "departure",
            OccupancyEvent::Overlap { .. } => "overlap",
            OccupancyEvent::Queueing { .. } => "queueing",
        }
    }
}

/// Summary statistics of separation errors, s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ErrorStats {
    pub count: usize,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub mean: Option<f64>,
    pub median: Option<f64>,
}

impl ErrorStats {
    pub fn of(errors: impl IntoIterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = errors.into_iter().filter(|e| e.is_finite()).collect();
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Self {
            count: n,
            min: v.first().copied(),
            max: v.last().copied(),
            mean: Some(v.iter().sum::<f64>() / n as f64),
            median: Some(median),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Presence {
    inside_since: Option<f64>,
    ring_since: Option<f64>,
    queue_reported: bool,
    cycles: u32,
}

/// Tracks who is inside, arrivals, separations, overlaps and queueing.
#[derive(Debug, Clone)]
pub struct ArrivalTracker {
    cfg: OccupancyConfig,
    robots: BTreeMap<String, Presence>,
    last_arrival: Option<(String, f64)>,
    separations: Vec<Separation>,
    overlaps: u64,
    queueing: u64,
}

impl ArrivalTracker {
    pub fn new(cfg: OccupancyConfig) -> Self {
        Self {
            cfg,
            robots: BTreeMap::new(),
            last_arrival: None,
            separations: Vec::new(),
            overlaps: 0,
            queueing: 0,
        }
    }

    pub fn config(&self) -> &OccupancyConfig {
        &self.cfg
    }

    /// Change `δ_t` for separations measured from now on.
    pub fn set_delta_t(&mut self, delta_t: f64) {
        self.cfg.delta_t = delta_t;
    }

    fn inside_except(&self, robot: &str) -> Vec<String> {
        self.robots
            .iter()
            .filter(|(id, p)| id.as_str() != robot && p.inside_since.is_some())
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Feed robot `robot`'s distance to the station at time `now`; events go to `events`.
    pub fn observe(
        &mut self,
        now: f64,
        robot: &str,
        distance: f64,
        events: &mut Vec<OccupancyEvent>,
    ) {
        if !now.is_finite() || !distance.is_finite() {
            return;
        }
        let inside = distance <= self.cfg.radius;
        let in_ring = !inside && distance <= self.cfg.radius + self.cfg.queue_ring;
        let mut p = self.robots.get(robot).copied().unwrap_or(Presence {
            inside_since: None,
            ring_since: None,
            queue_reported: false,
            cycles: 0,
        });
        match (p.inside_since, inside) {
            (None, true) => {
                let others = self.inside_except(robot);
                if !others.is_empty() {
                    self.overlaps += 1;
                    events.push(OccupancyEvent::Overlap {
                        t: now,
                        robot: robot.to_string(),
                        inside: others,
                    });
                }
                p.cycles += 1;
                p.inside_since = Some(now);
                let separation = self.last_arrival.as_ref().map(|(earlier, t0)| Separation {
                    t: now,
                    earlier: earlier.clone(),
                    later: robot.to_string(),
                    separation: now - t0,
                    error: now - t0 - self.cfg.delta_t,
                    first_cycle: p.cycles == 1,
                });
                if let Some(s) = &separation {
                    self.separations.push(s.clone());
                }
                self.last_arrival = Some((robot.to_string(), now));
                events.push(OccupancyEvent::Arrival {
                    t: now,
                    robot: robot.to_string(),
                    cycle: p.cycles,
                    separation,
                });
            }
            (Some(since), false) => {
                p.inside_since = None;
                events.push(OccupancyEvent::Departure {
                    t: now,
                    robot: robot.to_string(),
                    time_inside: now - since,
                    lost: false,
                });
            }
            _ => {}
        }
        if in_ring {
            let since = *p.ring_since.get_or_insert(now);
            let others = self.inside_except(robot);
            if !p.queue_reported && now - since >= self.cfg.queue_dwell && !others.is_empty() {
                p.queue_reported = true;
                self.queueing += 1;
                events.push(OccupancyEvent::Queueing {
                    t: now,
                    robot: robot.to_string(),
                    waited: now - since,
                    inside: others,
                });
            }
        } else {
            p.ring_since = None;
            p.queue_reported = false;
        }
        self.robots.insert(robot.to_string(), p);
    }

    /// A robot vanished (its liveliness ended): if it was inside, it departs as `lost`.
    pub fn forget(&mut self, now: f64, robot: &str, events: &mut Vec<OccupancyEvent>) {
        if let Some(p) = self.robots.get_mut(robot) {
            if let Some(since) = p.inside_since.take() {
                events.push(OccupancyEvent::Departure {
                    t: now,
                    robot: robot.to_string(),
                    time_inside: now - since,
                    lost: true,
                });
            }
            p.ring_since = None;
        }
    }

    /// Forgets robots that never arrived and are not inside or waiting, unless `keep` them:
    /// bounds what silent or invented robots leave behind (arrived robots keep their count).
    pub fn forget_idle(&mut self, keep: impl Fn(&str) -> bool) {
        self.robots.retain(|id, p| {
            p.cycles > 0 || p.inside_since.is_some() || p.ring_since.is_some() || keep(id)
        });
    }

    /// How many robots the tracker holds.
    pub fn len(&self) -> usize {
        self.robots.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// Robots inside now, with the time they entered.
    pub fn inside(&self) -> impl Iterator<Item = (&str, f64)> {
        self.robots
            .iter()
            .filter_map(|(id, p)| p.inside_since.map(|t| (id.as_str(), t)))
    }

    /// Charging cycles (arrivals) per robot.
    pub fn cycles(&self) -> impl Iterator<Item = (&str, u32)> {
        self.robots.iter().map(|(id, p)| (id.as_str(), p.cycles))
    }

    pub fn cycles_of(&self, robot: &str) -> u32 {
        self.robots.get(robot).map_or(0, |p| p.cycles)
    }

    /// Every consecutive-arrival separation so far, oldest first.
    pub fn separations(&self) -> &[Separation] {
        &self.separations
    }

    /// Errors of separations after the first cycle (the measure of Figure 5.9).
    pub fn steady_errors(&self) -> impl Iterator<Item = f64> + '_ {
        self.separations
            .iter()
            .filter(|s| !s.first_cycle)
            .map(|s| s.error)
    }

    pub fn overlaps(&self) -> u64 {
        self.overlaps
    }

    pub fn queueing(&self) -> u64 {
        self.queueing
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracker() -> ArrivalTracker {
        ArrivalTracker::new(OccupancyConfig::new(0.3, 100.0))
    }

    #[test]
    fn an_events_kind_and_robot_are_what_it_says_on_the_wire() {
        let events = [
            OccupancyEvent::Arrival {
                t: 1.0,
                robot: "a".into(),
                cycle: 1,
                separation: None,
            },
            OccupancyEvent::Departure {
                t: 2.0,
                robot: "b".into(),
                time_inside: 1.0,
                lost: false,
            },
            OccupancyEvent::Overlap {
                t: 3.0,
                robot: "c".into(),
                inside: vec!["a".into()],
            },
            OccupancyEvent::Queueing {
                t: 4.0,
                robot: "d".into(),
                waited: 1.0,
                inside: vec!["a".into()],
            },
        ];
        for e in &events {
            let v = serde_json::to_value(e).expect("serialises");
            assert_eq!(v["kind"], e.kind(), "{v}");
            assert_eq!(v["robot"], e.robot(), "{v}");
            assert_eq!(v["t"], e.t(), "{v}");
        }
    }

    #[test]
    fn arrivals_departures_and_separations() {
        let mut t = tracker();
        let mut ev = Vec::new();
        t.observe(0.0, "a", 1.0, &mut ev);
        t.observe(10.0, "a", 0.2, &mut ev);
        t.observe(35.0, "a", 0.5, &mut ev);
        t.observe(120.0, "b", 0.1, &mut ev);
        t.observe(130.0, "b", 2.0, &mut ev);
        t.observe(200.0, "a", 0.1, &mut ev);
        let kinds: Vec<&str> = ev
            .iter()
            .map(|e| match e {
                OccupancyEvent::Arrival { .. } => "arr",
                OccupancyEvent::Departure { .. } => "dep",
                OccupancyEvent::Overlap { .. } => "ovl",
                OccupancyEvent::Queueing { .. } => "que",
            })
            .collect();
        assert_eq!(kinds, ["arr", "dep", "arr", "dep", "arr"]);
        let s = t.separations();
        assert_eq!(s.len(), 2);
        assert_eq!(
            (s[0].separation, s[0].error, s[0].first_cycle),
            (110.0, 10.0, true)
        );
        assert_eq!(
            (s[1].separation, s[1].error, s[1].first_cycle),
            (80.0, -20.0, false)
        );
        assert_eq!(t.steady_errors().collect::<Vec<_>>(), [-20.0]);
        assert_eq!(t.cycles_of("a"), 2);
        assert!(
            matches!(ev[1], OccupancyEvent::Departure { time_inside, .. } if time_inside == 25.0)
        );
    }

    #[test]
    fn overlap_and_queueing_are_detected() {
        let mut t = tracker();
        let mut ev = Vec::new();
        t.observe(0.0, "a", 0.1, &mut ev);
        t.observe(1.0, "b", 0.5, &mut ev); // in the ring
        t.observe(7.0, "b", 0.5, &mut ev); // waited 6 s while a charges
        t.observe(8.0, "b", 0.2, &mut ev); // enters while a is inside
        assert_eq!(t.queueing(), 1);
        assert_eq!(t.overlaps(), 1);
        assert!(ev.iter().any(|e| matches!(e, OccupancyEvent::Overlap { robot, inside, .. } if robot == "b" && inside == &["a".to_string()])));
        assert_eq!(t.inside().count(), 2);
    }

    #[test]
    fn lost_robots_depart() {
        let mut t = tracker();
        let mut ev = Vec::new();
        t.observe(0.0, "a", 0.1, &mut ev);
        t.forget(5.0, "a", &mut ev);
        assert!(matches!(
            ev.last(),
            Some(OccupancyEvent::Departure { lost: true, .. })
        ));
        assert_eq!(t.inside().count(), 0);
    }

    #[test]
    fn error_stats() {
        let s = ErrorStats::of([3.0, -1.0, 2.0, 10.0]);
        assert_eq!(s.count, 4);
        assert_eq!(s.min, Some(-1.0));
        assert_eq!(s.median, Some(2.5));
        assert_eq!(ErrorStats::of([]).count, 0);
    }
}
