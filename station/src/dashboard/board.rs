//! What the dashboard knows, sans IO: the station's last status, every agent's last status,
//! a short history of `V` and `V_m` per robot, the charger's occupancy intervals and the
//! separations. Fed by the dashboard task ([`super::feed`]); times are passed in (fleet
//! seconds for the fleet, wall seconds for the staleness of agent statuses).
//!
//! A [`Frame`] is what the page redraws from, sent once per station status; a [`Snapshot`]
//! adds the history a page needs when it opens.

use std::collections::{BTreeMap, VecDeque};

use homeward_agent::status::{AlarmKind, Status as AgentStatus};
use homeward_common::filter::Resolution;
use homeward_common::occupancy::{OccupancyEvent, Separation};
use homeward_common::wire::{CommandMode, Phase};
use serde::{Deserialize, Serialize};

use crate::eventlog::LogRecord;
use crate::service::status::{CapacityStatus, RobotStatus, StationStatus};

/// The fixed settings of a [`Board`].
#[derive(Debug, Clone, PartialEq)]
pub struct BoardConfig {
    /// Samples of `V`/`V_m` kept per robot (one per station status).
    pub history_points: usize,
    /// Past occupancy intervals and separations kept.
    pub timeline_len: usize,
    /// wall s: an agent whose status is older is stale.
    pub stale_after_s: f64,
    /// V: a margin `V − V_lb` below this is an alarm.
    pub low_margin_v: f64,
    /// Agents the board follows at once (the station's `max_robots`).
    pub max_agents: usize,
}

/// Why an agent status was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatusRefusal {
    #[error("not JSON of the agent status schema: {0}")]
    Malformed(String),
    #[error("status of `{inside}` published on the key of `{key}`")]
    WrongRobot { key: String, inside: String },
    #[error("status of fleet `{0}`")]
    OtherFleet(String),
    #[error("status schema {0}, this dashboard reads {1}")]
    Schema(u16, u16),
    #[error("{0} agents followed already, none of them stale")]
    TableFull(usize),
}

impl StatusRefusal {
    /// The counter name of this refusal.
    pub fn reason(&self) -> &'static str {
        match self {
            StatusRefusal::Malformed(_) => "malformed",
            StatusRefusal::WrongRobot { .. } => "wrong_robot",
            StatusRefusal::OtherFleet(_) => "other_fleet",
            StatusRefusal::Schema(..) => "schema",
            StatusRefusal::TableFull(_) => "table_full",
        }
    }
}

/// What shapes a robot's command now, from its last step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Binding {
    /// The straight-return fallback (short of energy, the QP failed, or no input).
    Fallback,
    /// The energy row (5.31) holds with equality.
    Energy,
    /// A pairwise separation row (5.26) of the ε set.
    Coordination,
    /// The `V_m` floor `h_L` (5.28)–(5.29) or ceiling `h_U`.
    VmBound,
    /// Nothing: the nominal command passed unchanged.
    Free,
    /// Inside the station (hold or leave).
    Charging,
}

/// One row of the fleet table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub robot: String,
    /// fleet s, the stamp of the station's last accepted estimate of it.
    pub stamp: Option<f64>,
    pub phase: Option<Phase>,
    /// V, last voltage, its floor `V_lb` and the margin `V − V_lb`.
    pub voltage: Option<f64>,
    pub v_lb: Option<f64>,
    pub margin: Option<f64>,
    /// V, target arrival voltage.
    pub v_m: Option<f64>,
    /// s, `T_a` at the estimate's stamp, and the fleet time of the arrival it predicts.
    pub t_a: Option<f64>,
    pub arrival_at: Option<f64>,
    /// 1-based place among the predicted arrivals (`null`: inside or unknown).
    pub order: Option<usize>,
    pub binding: Option<Binding>,
    pub mode: Option<CommandMode>,
    pub peers_in_view: Option<usize>,
    pub inside: bool,
    /// fleet s since the station's last accepted estimate of it.
    pub estimate_age: Option<f64>,
    /// wall s since its agent's last status (`null`: none heard).
    pub status_age: Option<f64>,
    pub stale: bool,
    pub cycles: u32,
    /// Alarm names: `below_floor` (`V < V_lb`), `low_margin` (on its mission with less than
    /// `low_margin_v`), `stale`, `fallback`, `duplicate_id`, `quarantined`, and the agent's own
    /// (`over_capacity`, `input_lost`, `peer_quarantined`).
    pub alarms: Vec<String>,
}

/// A predicted arrival at the charger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Predicted {
    pub robot: String,
    /// fleet s.
    pub at: f64,
    /// s, time after the previous predicted arrival (or after the last robot inside arrived).
    pub gap: Option<f64>,
    /// The gap is shorter than `δ_t` by more than [`CONFLICT_SLACK`] of it.
    pub conflict: bool,
}

/// A robot's stay inside the charging region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    pub robot: String,
    /// fleet s.
    pub start: f64,
    /// `null`: still inside.
    pub end: Option<f64>,
    /// Departed as lost (silent while inside).
    pub lost: bool,
    /// Arrived while another robot was inside.
    pub overlap: bool,
}

/// The station's figures the page shows beside the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StationView {
    pub station: String,
    pub fleet: String,
    pub delta_t: f64,
    pub t_ch: f64,
    pub occupancy: usize,
    pub overlaps: u64,
    pub queueing: u64,
    pub separations_total: usize,
    pub capacity: CapacityStatus,
    /// The durable log refuses writes (a full disk): events are held.
    pub log_held: usize,
}

/// One redraw of the page.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// fleet s of the station status it was built from (`null`: none yet).
    pub stamp: Option<f64>,
    pub station: Option<StationView>,
    pub rows: Vec<Row>,
    pub predicted: Vec<Predicted>,
    /// The last few intervals (the page keeps its own from the event stream).
    pub intervals: Vec<Interval>,
    /// Separations recorded since the dashboard started, newest last.
    pub separations: Vec<Separation>,
}

/// One `V`/`V_m` sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub t: f64,
    pub v: f64,
    pub v_m: f64,
}

/// A frame and the history behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub frame: Frame,
    pub history: BTreeMap<String, Vec<Sample>>,
    pub intervals: Vec<Interval>,
}

#[derive(Debug, Clone)]
struct AgentEntry {
    status: AgentStatus,
    received: f64,
}

/// The dashboard's state.
#[derive(Debug, Clone)]
pub struct Board {
    cfg: BoardConfig,
    fleet: String,
    station: Option<StationStatus>,
    agents: BTreeMap<String, AgentEntry>,
    history: BTreeMap<String, VecDeque<Sample>>,
    intervals: VecDeque<Interval>,
    separations: VecDeque<Separation>,
}

/// Every alarm a row can carry.
pub const ALARMS: [&str; 12] = [
    "below_floor",
    "low_margin",
    "stale",
    "fallback",
    "duplicate_id",
    "quarantined",
    "over_capacity",
    "input_lost",
    "peer_quarantined",
    "battery_out_of_range",
    "power_model_unstable",
    "return_underpriced",
];

/// Share of `δ_t` a predicted gap may fall short by before it is drawn as a conflict (the
/// predictions move by a second or so between estimates; the separation plot uses the same 1 %).
pub const CONFLICT_SLACK: f64 = 0.01;

/// Intervals a frame carries (the page has the rest).
const FRAME_INTERVALS: usize = 8;

impl Board {
    pub fn new(cfg: BoardConfig, fleet: &str) -> Self {
        Self {
            cfg,
            fleet: fleet.to_owned(),
            station: None,
            agents: BTreeMap::new(),
            history: BTreeMap::new(),
            intervals: VecDeque::new(),
            separations: VecDeque::new(),
        }
    }

    /// Takes the station's status (the service's own, so trusted) and samples the history.
    pub fn on_station_status(&mut self, status: StationStatus) {
        for r in &status.robots {
            let (Some(t), Some(v), Some(v_m)) = (r.last_stamp, r.voltage, r.v_m) else {
                continue;
            };
            let h = self.history.entry(r.robot.clone()).or_default();
            if h.back().is_some_and(|s| s.t >= t) {
                continue;
            }
            h.push_back(Sample { t, v, v_m });
            while h.len() > self.cfg.history_points {
                h.pop_front();
            }
        }
        self.history
            .retain(|robot, _| status.robots.iter().any(|r| &r.robot == robot));
        self.station = Some(status);
    }

    /// Takes an agent status published on the key of `robot` at wall time `now`; returns the
    /// status's own stamp (fleet s).
    pub fn on_agent_status(
        &mut self,
        now: f64,
        robot: &str,
        payload: &[u8],
    ) -> Result<f64, StatusRefusal> {
        let status: AgentStatus =
            serde_json::from_slice(payload).map_err(|e| StatusRefusal::Malformed(e.to_string()))?;
        if status.schema != homeward_agent::status::STATUS_SCHEMA {
            return Err(StatusRefusal::Schema(
                status.schema,
                homeward_agent::status::STATUS_SCHEMA,
            ));
        }
        if status.fleet != self.fleet {
            return Err(StatusRefusal::OtherFleet(status.fleet));
        }
        if status.robot != robot {
            return Err(StatusRefusal::WrongRobot {
                key: robot.to_owned(),
                inside: status.robot,
            });
        }
        if !self.agents.contains_key(robot) && self.agents.len() >= self.cfg.max_agents {
            // Statuses only come from members (the ACL), but the table stays bounded anyway:
            // a newcomer takes the place of stale agents, or is refused.
            let stale_after = self.cfg.stale_after_s;
            self.agents.retain(|_, e| now - e.received <= stale_after);
            if self.agents.len() >= self.cfg.max_agents {
                return Err(StatusRefusal::TableFull(self.agents.len()));
            }
        }
        let stamp = status.now;
        self.agents.insert(
            robot.to_owned(),
            AgentEntry {
                status,
                received: now,
            },
        );
        Ok(stamp)
    }

    /// Takes a durable event (restored from the log at start, or just logged).
    pub fn on_event(&mut self, record: &LogRecord) {
        match &record.event {
            OccupancyEvent::Arrival {
                t,
                robot,
                separation,
                ..
            } => {
                self.push_interval(Interval {
                    robot: robot.clone(),
                    start: *t,
                    end: None,
                    lost: false,
                    overlap: false,
                });
                if let Some(s) = separation {
                    self.separations.push_back(s.clone());
                    while self.separations.len() > self.cfg.timeline_len {
                        self.separations.pop_front();
                    }
                }
            }
            OccupancyEvent::Departure { t, robot, lost, .. } => {
                if let Some(i) = self.open_interval(robot) {
                    i.end = Some(*t);
                    i.lost = *lost;
                }
            }
            OccupancyEvent::Overlap { robot, .. } => {
                if let Some(i) = self.open_interval(robot) {
                    i.overlap = true;
                }
            }
            _ => {}
        }
    }

    fn push_interval(&mut self, i: Interval) {
        self.intervals.push_back(i);
        while self.intervals.len() > self.cfg.timeline_len {
            self.intervals.pop_front();
        }
    }

    fn open_interval(&mut self, robot: &str) -> Option<&mut Interval> {
        self.intervals
            .iter_mut()
            .rev()
            .find(|i| i.robot == robot && i.end.is_none())
    }

    /// The page's redraw at wall time `now`.
    pub fn frame(&self, now: f64) -> Frame {
        let station_robots: Vec<&RobotStatus> = self
            .station
            .as_ref()
            .map(|s| s.robots.iter().collect())
            .unwrap_or_default();
        let mut names: Vec<&str> = station_robots.iter().map(|r| r.robot.as_str()).collect();
        names.extend(self.agents.keys().map(String::as_str));
        names.sort_unstable();
        names.dedup();
        let mut rows: Vec<Row> = names
            .iter()
            .map(|name| {
                let st = station_robots.iter().find(|r| r.robot == *name).copied();
                self.row(now, name, st, self.agents.get(*name))
            })
            .collect();
        let predicted = self.predict(&mut rows);
        let skip = self.intervals.len().saturating_sub(FRAME_INTERVALS);
        Frame {
            stamp: self.station.as_ref().map(|s| s.stamp),
            station: self.station.as_ref().map(station_view),
            rows,
            predicted,
            intervals: self.intervals.iter().skip(skip).cloned().collect(),
            separations: self.separations.iter().cloned().collect(),
        }
    }

    /// The station's last status and every agent's, as published (for `/api/status`).
    pub fn statuses(&self) -> serde_json::Value {
        let agents: BTreeMap<&str, &AgentStatus> = self
            .agents
            .iter()
            .map(|(k, e)| (k.as_str(), &e.status))
            .collect();
        serde_json::json!({ "station": self.station, "agents": agents })
    }

    /// The frame with the history behind it.
    pub fn snapshot(&self, now: f64) -> Snapshot {
        Snapshot {
            frame: self.frame(now),
            history: self
                .history
                .iter()
                .map(|(k, v)| (k.clone(), v.iter().copied().collect()))
                .collect(),
            intervals: self.intervals.iter().cloned().collect(),
        }
    }

    fn row(
        &self,
        now: f64,
        robot: &str,
        st: Option<&RobotStatus>,
        agent: Option<&AgentEntry>,
    ) -> Row {
        let a = agent.map(|e| &e.status);
        let state = a.and_then(|s| s.state.as_ref());
        let v_lb = st
            .and_then(|r| r.discharge.as_ref())
            .map(|d| d.lower_bound());
        let voltage = st.and_then(|r| r.voltage).or(state.map(|s| s.voltage));
        let status_age = agent.map(|e| (now - e.received).max(0.0));
        let duplicate = self
            .station
            .as_ref()
            .is_some_and(|s| s.duplicates.iter().any(|d| d.robot == robot))
            || a.is_some_and(|s| !s.duplicates.is_empty());
        let stale = st.is_some_and(|r| !r.seen || r.alive == Some(false))
            || status_age.is_none_or(|age| age > self.cfg.stale_after_s);
        let mut row = Row {
            robot: robot.to_owned(),
            stamp: st.and_then(|r| r.last_stamp),
            phase: st.and_then(|r| r.phase).or(state.map(|s| s.phase)),
            voltage,
            v_lb,
            margin: voltage.zip(v_lb).map(|(v, lb)| v - lb),
            v_m: st.and_then(|r| r.v_m).or(state.map(|s| s.v_m)),
            t_a: st.and_then(|r| r.t_a).or(state.map(|s| s.t_a)),
            arrival_at: st
                .and_then(|r| r.last_stamp.zip(r.t_a))
                .map(|(stamp, t_a)| stamp + t_a),
            order: None,
            binding: a.and_then(binding),
            mode: state.map(|s| s.mode),
            peers_in_view: a.map(|s| s.peers.in_view),
            inside: st.is_some_and(|r| r.inside),
            estimate_age: st.and_then(|r| r.age),
            status_age,
            stale,
            cycles: st.map_or(0, |r| r.cycles),
            alarms: Vec::new(),
        };
        row.alarms = self.alarms(&row, st, a, duplicate);
        row
    }

    fn alarms(
        &self,
        row: &Row,
        st: Option<&RobotStatus>,
        a: Option<&AgentStatus>,
        duplicate: bool,
    ) -> Vec<String> {
        let mut alarms = Vec::new();
        let mut add = |name: &str| {
            debug_assert!(ALARMS.contains(&name), "{name} is listed in ALARMS");
            if !alarms.iter().any(|a| a == name) {
                alarms.push(name.to_owned());
            }
        };
        // A robot returning or charging is near V_lb by design (it arrives at V_m ≥ V_lb).
        if row.phase == Some(Phase::Mission)
            && row.margin.is_some_and(|m| m < self.cfg.low_margin_v)
        {
            add("low_margin");
        }
        if row.margin.is_some_and(|m| m < 0.0) {
            add("below_floor");
        }
        if row.stale {
            add("stale");
        }
        if row.binding == Some(Binding::Fallback) {
            add("fallback");
        }
        if duplicate {
            add("duplicate_id");
        }
        if st.is_some_and(|r| r.quarantine.is_some()) {
            add("quarantined");
        }
        for alarm in a.map(|s| s.alarms.as_slice()).unwrap_or_default() {
            add(match alarm.kind {
                AlarmKind::OverCapacity => "over_capacity",
                AlarmKind::Fallback => "fallback",
                AlarmKind::InputLost => "input_lost",
                AlarmKind::DuplicateId => "duplicate_id",
                AlarmKind::PeerQuarantined => "peer_quarantined",
                AlarmKind::BatteryOutOfRange => "battery_out_of_range",
                AlarmKind::PowerModelUnstable => "power_model_unstable",
                AlarmKind::ReturnUnderpriced => "return_underpriced",
            });
        }
        alarms
    }

    /// Orders the predicted arrivals of the robots outside, and marks gaps below `δ_t`.
    fn predict(&self, rows: &mut [Row]) -> Vec<Predicted> {
        let Some(station) = &self.station else {
            return Vec::new();
        };
        let mut coming: Vec<(f64, usize)> = rows
            .iter()
            .enumerate()
            .filter(|(_, r)| !r.inside && !r.stale)
            .filter_map(|(k, r)| r.arrival_at.map(|at| (at, k)))
            .collect();
        coming.sort_by(|a, b| a.0.total_cmp(&b.0));
        // The last arrival of a robot still inside is where the queue starts from.
        let mut previous = self
            .intervals
            .iter()
            .rev()
            .find(|i| i.end.is_none())
            .map(|i| i.start);
        let mut out = Vec::with_capacity(coming.len());
        for (place, (at, k)) in coming.into_iter().enumerate() {
            rows[k].order = Some(place + 1);
            let gap = previous.map(|p| at - p);
            out.push(Predicted {
                robot: rows[k].robot.clone(),
                at,
                gap,
                conflict: gap.is_some_and(|g| g < (1.0 - CONFLICT_SLACK) * station.delta_t),
            });
            previous = Some(at);
        }
        out
    }
}

fn station_view(s: &StationStatus) -> StationView {
    StationView {
        station: s.station.clone(),
        fleet: s.fleet.clone(),
        delta_t: s.delta_t,
        t_ch: s.t_ch,
        occupancy: s.occupancy,
        overlaps: s.overlaps,
        queueing: s.queueing,
        separations_total: s.separations_total,
        capacity: CapacityStatus {
            report: None,
            ..s.capacity.clone()
        },
        log_held: s.log.pending,
    }
}

/// What shaped the last command, most severe first.
fn binding(s: &AgentStatus) -> Option<Binding> {
    let state = s.state.as_ref()?;
    if matches!(
        state.mode,
        CommandMode::FallbackReturn | CommandMode::LostReturn | CommandMode::LostStop
    ) {
        return Some(Binding::Fallback);
    }
    if state.mode == CommandMode::Hold || state.phase == Phase::Charging {
        return Some(Binding::Charging);
    }
    let d = s.diagnostics.as_ref()?;
    Some(match d.resolution {
        Some(Resolution::Fallback { .. }) => Binding::Fallback,
        None => Binding::Charging,
        Some(_) if d.energy_binding => Binding::Energy,
        Some(_) if d.active_pairs > 0 => Binding::Coordination,
        Some(_) if d.active_lower || d.active_upper => Binding::VmBound,
        Some(_) => Binding::Free,
    })
}
