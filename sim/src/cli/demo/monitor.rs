//! What the monitor reads (the agents' status, estimates, the station's status and events) and the live table.

use super::*;

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct AgentStatusView {
    pub(super) robot: String,
    pub(super) state: Option<StateView>,
    pub(super) diagnostics: Option<DiagnosticsView>,
    pub(super) control: ControlView,
    pub(super) peers: PeersView,
    pub(super) rejected: BTreeMap<String, BTreeMap<String, u64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct StateView {
    pub(super) charges: Option<u64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct DiagnosticsView {
    pub(super) h_c: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct ControlView {
    pub(super) steps: u64,
    pub(super) fallbacks: u64,
    pub(super) relaxations: BTreeMap<String, u64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default)]
pub(super) struct PeersView {
    pub(super) in_view: usize,
}

/// What the monitor knows of one robot.
#[derive(Debug, Clone)]
pub(super) struct RobotLive {
    pub(super) alive: bool,
    /// From the last estimate.
    pub(super) stamp: Option<f64>,
    pub(super) position: [f64; 2],
    pub(super) voltage: f64,
    pub(super) v_m: f64,
    pub(super) t_a: f64,
    pub(super) phase: Option<Phase>,
    pub(super) estimates: u64,
    /// V, least `V − V_lb` over every estimate.
    pub(super) min_margin: f64,
    /// From the last status.
    pub(super) charges: u64,
    pub(super) h_c: Option<f64>,
    pub(super) steps: u64,
    pub(super) fallbacks: u64,
    pub(super) relaxations: u64,
    pub(super) peers_in_view: usize,
    pub(super) rejected: u64,
}

impl Default for RobotLive {
    fn default() -> Self {
        Self {
            alive: false,
            stamp: None,
            position: [f64::NAN; 2],
            voltage: f64::NAN,
            v_m: f64::NAN,
            t_a: f64::NAN,
            phase: None,
            estimates: 0,
            min_margin: f64::INFINITY,
            charges: 0,
            h_c: None,
            steps: 0,
            fallbacks: 0,
            relaxations: 0,
            peers_in_view: 0,
            rejected: 0,
        }
    }
}

/// The monitor's state.
pub(super) struct Monitor {
    pub(super) fleet: FleetId,
    pub(super) v_lb: f64,
    pub(super) radius: f64,
    pub(super) center: [f64; 2],
    pub(super) robots: BTreeMap<RobotId, RobotLive>,
    pub(super) order: Vec<RobotId>,
    pub(super) station_alive: bool,
    pub(super) station: Option<StationStatus>,
    pub(super) events: Vec<OccupancyEvent>,
    pub(super) series: Series,
    pub(super) min_robot_distance: f64,
    pub(super) bad_messages: u64,
}

impl Monitor {
    pub(super) fn new(plan: &Plan) -> Self {
        let n = plan.robots.len();
        Self {
            fleet: plan.fleet.clone(),
            v_lb: plan.scenario.battery.v_lb,
            radius: plan.scenario.station.radius,
            center: plan.scenario.station.center,
            robots: plan
                .robots
                .iter()
                .map(|r| (r.id.clone(), RobotLive::default()))
                .collect(),
            order: plan.robots.iter().map(|r| r.id.clone()).collect(),
            station_alive: false,
            station: None,
            events: Vec::new(),
            series: Series {
                time: Vec::new(),
                voltage: vec![Vec::new(); n],
                v_m: vec![Vec::new(); n],
                distance: vec![Vec::new(); n],
                min_h_c: Vec::new(),
                v_lb: plan.scenario.battery.v_lb,
            },
            min_robot_distance: f64::INFINITY,
            bad_messages: 0,
        }
    }

    pub(super) fn distance(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.center[0]).hypot(p[1] - self.center[1])
    }

    pub(super) fn on_estimate(&mut self, s: &Sample) {
        let Some(robot) = keys::parse_robot_from_estimate_key(&self.fleet, s.key_expr().as_str())
        else {
            self.bad_messages += 1;
            return;
        };
        let Ok(e) = wire::decode(&s.payload().to_bytes()) else {
            self.bad_messages += 1;
            return;
        };
        let v_lb = self.v_lb;
        let Some(r) = self.robots.get_mut(&robot) else {
            self.bad_messages += 1;
            return;
        };
        if e.robot != robot || r.stamp.is_some_and(|t| e.stamp < t) {
            return;
        }
        r.stamp = Some(e.stamp);
        r.position = e.position;
        r.voltage = e.voltage;
        r.v_m = e.v_m;
        r.t_a = e.t_a;
        r.phase = Some(e.phase);
        r.estimates += 1;
        r.min_margin = r.min_margin.min(e.voltage - v_lb);
    }

    pub(super) fn on_agent_status(&mut self, s: &Sample) {
        let Some(robot) =
            keys::parse_robot_from_agent_status_key(&self.fleet, s.key_expr().as_str())
        else {
            self.bad_messages += 1;
            return;
        };
        let Ok(v) = serde_json::from_slice::<AgentStatusView>(&s.payload().to_bytes()) else {
            self.bad_messages += 1;
            return;
        };
        let Some(r) = self.robots.get_mut(&robot) else {
            return;
        };
        if v.robot != robot.as_str() {
            return;
        }
        if let Some(c) = v.state.as_ref().and_then(|s| s.charges) {
            r.charges = c;
        }
        r.h_c = v.diagnostics.and_then(|d| d.h_c);
        r.steps = v.control.steps;
        r.fallbacks = v.control.fallbacks;
        r.relaxations = v
            .control
            .relaxations
            .iter()
            .filter(|(k, _)| k.as_str() != "none")
            .map(|(_, n)| n)
            .sum();
        r.peers_in_view = v.peers.in_view;
        r.rejected = v.rejected.values().flat_map(|m| m.values()).sum();
    }

    pub(super) fn on_station_status(&mut self, s: &Sample) {
        match serde_json::from_slice::<StationStatus>(&s.payload().to_bytes()) {
            Ok(st) => self.station = Some(st),
            Err(_) => self.bad_messages += 1,
        }
    }

    pub(super) fn on_event(&mut self, s: &Sample) {
        let text = String::from_utf8_lossy(&s.payload().to_bytes()).into_owned();
        match eventlog::decode_line(text.trim_end()) {
            Ok(rec) => self.events.push(rec.event),
            Err(_) => self.bad_messages += 1,
        }
    }

    pub(super) fn on_liveliness(&mut self, s: &Sample) {
        let key = s.key_expr().as_str();
        let up = s.kind() == SampleKind::Put;
        if let Some(robot) = keys::parse_robot_from_alive_key(&self.fleet, key) {
            if let Some(r) = self.robots.get_mut(&robot) {
                r.alive = up;
            }
        } else if keys::parse_station_from_alive_key(&self.fleet, key).is_some() {
            self.station_alive = up;
        }
    }

    pub(super) fn all_alive(&self) -> bool {
        self.station_alive && self.robots.values().all(|r| r.alive)
    }

    pub(super) fn min_charges(&self) -> u64 {
        self.robots.values().map(|r| r.charges).min().unwrap_or(0)
    }

    /// One time-series sample at fleet time `t` (once every robot has been heard).
    pub(super) fn record(&mut self, t: f64) {
        if self.robots.values().any(|r| r.stamp.is_none()) {
            return;
        }
        self.series.time.push(t);
        let mut min_h_c = f64::NAN;
        let mut outside = Vec::new();
        for (k, id) in self.order.iter().enumerate() {
            let Some(r) = self.robots.get(id) else {
                continue;
            };
            let d = self.distance(r.position);
            if let Some(v) = self.series.voltage.get_mut(k) {
                v.push(r.voltage);
            }
            if let Some(v) = self.series.v_m.get_mut(k) {
                v.push(r.v_m);
            }
            if let Some(v) = self.series.distance.get_mut(k) {
                v.push(d);
            }
            if d > self.radius {
                outside.push(r.position);
                if let Some(h) = r.h_c.filter(|h| h.is_finite()) {
                    min_h_c = if min_h_c.is_nan() { h } else { min_h_c.min(h) };
                }
            }
        }
        self.series.min_h_c.push(min_h_c);
        for (i, a) in outside.iter().enumerate() {
            for b in &outside[i + 1..] {
                let d = (a[0] - b[0]).hypot(a[1] - b[1]);
                self.min_robot_distance = self.min_robot_distance.min(d);
            }
        }
    }

    /// The robots ranked by predicted arrival instant `stamp + T_a` (1 = next to arrive),
    /// among those not charging.
    pub(super) fn arrival_ranks(&self) -> BTreeMap<RobotId, usize> {
        let mut v: Vec<(&RobotId, f64)> = self
            .robots
            .iter()
            .filter(|(_, r)| r.phase != Some(Phase::Charging) && r.t_a.is_finite())
            .filter_map(|(id, r)| r.stamp.map(|t| (id, t + r.t_a)))
            .collect();
        v.sort_by(|a, b| a.1.total_cmp(&b.1));
        v.into_iter()
            .enumerate()
            .map(|(k, (id, _))| (id.clone(), k + 1))
            .collect()
    }

    pub(super) fn table(&self, plan: &Plan, now: f64, wall: f64) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Homeward demo — fleet `{}`, {} robots, scenario `{}` (δ_t {} s, δ_t,cr {:.1} s, T_ch {} s)",
            plan.fleet,
            plan.robots.len(),
            plan.scenario.name,
            plan.scenario.delta_t,
            plan.delta_t_cr,
            plan.scenario.station.t_ch
        );
        let _ = writeln!(
            s,
            "fleet time {:>7.1} s (×{}), wall {:>5.1} s, charged {}/{} cycles; Ctrl-C stops and writes the report",
            now,
            plan.speedup,
            wall,
            self.min_charges(),
            plan.cycles
        );
        let _ = writeln!(
            s,
            "{:<6} {:<10} {:>7} {:>7} {:>8} {:>6} {:>6} {:>7} {:>5} {:>6}",
            "robot", "phase", "V", "V_m", "T_a", "D", "next", "charges", "peers", "h_c"
        );
        let ranks = self.arrival_ranks();
        for id in &self.order {
            let Some(r) = self.robots.get(id) else {
                continue;
            };
            let phase = match (r.alive, r.phase) {
                (false, _) => "down",
                (true, None) => "starting",
                (true, Some(Phase::Mission)) => "mission",
                (true, Some(Phase::Returning)) => "returning",
                (true, Some(Phase::Charging)) => "charging",
            };
            let aged_t_a = r.stamp.map_or(f64::NAN, |t| r.t_a - (now - t));
            let next = ranks
                .get(id)
                .map_or_else(|| "-".to_owned(), |k| k.to_string());
            let h_c = r.h_c.map_or_else(|| "-".to_owned(), |h| format!("{h:.3}"));
            let _ = writeln!(
                s,
                "{:<6} {:<10} {:>7.4} {:>7.4} {:>8.1} {:>6.2} {:>6} {:>7} {:>5} {:>6}",
                id.as_str(),
                phase,
                r.voltage,
                r.v_m,
                aged_t_a,
                self.distance(r.position),
                next,
                r.charges,
                r.peers_in_view,
                h_c
            );
        }
        self.station_lines(&mut s);
        s
    }

    /// The station's lines of the table: occupancy, arrivals, capacity, the last separations.
    fn station_lines(&self, s: &mut String) {
        use std::fmt::Write as _;
        match &self.station {
            Some(st) => {
                let inside: Vec<String> = st
                    .inside
                    .iter()
                    .map(|i| format!("{} ({:.0} s)", i.robot, i.time_inside))
                    .collect();
                let _ = writeln!(
                    s,
                    "station `{}`{}: occupancy {} [{}], arrivals {}, overlaps {}, queueing {}, capacity {}",
                    st.station,
                    if self.station_alive { "" } else { " (down)" },
                    st.occupancy,
                    inside.join(", "),
                    st.robots.iter().map(|r| r.cycles).sum::<u32>(),
                    st.overlaps,
                    st.queueing,
                    match st.capacity.feasible {
                        Some(true) => "feasible",
                        Some(false) => "INFEASIBLE",
                        None => "-",
                    }
                );
                let last: Vec<String> = st
                    .last_separations
                    .iter()
                    .rev()
                    .take(4)
                    .map(|x| {
                        format!(
                            "{}→{} {:.1} s ({:+.1})",
                            x.earlier, x.later, x.separation, x.error
                        )
                    })
                    .collect();
                let _ = writeln!(s, "last separations (newest first): {}", last.join(", "));
            }
            None => {
                let _ = writeln!(s, "station: no status yet");
            }
        }
    }
}
