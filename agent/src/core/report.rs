//! The agent's status: what it knows, what it refused and what needs attention.

use std::collections::{BTreeMap, VecDeque};

use super::{AgentCore, Framework};
use crate::status::{
    Alarm, AlarmKind, CapacityView, DuplicateView, GossipCounters, PeerLine, PeersView,
    QuarantineView, StateView, Status, STATUS_SCHEMA,
};
use homeward_common::estimator::power::Lemma12;

fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted.get(idx).copied()
}

fn percentiles(window: &VecDeque<f64>) -> (Option<f64>, Option<f64>) {
    let mut v: Vec<f64> = window.iter().copied().collect();
    v.sort_by(f64::total_cmp);
    (percentile(&v, 0.5), percentile(&v, 0.99))
}

impl AgentCore {
    /// The status at fleet time `now`; `uptime_s` is the process's wall uptime.
    pub fn status(&self, now: f64, uptime_s: f64) -> Status {
        let mut rejected: BTreeMap<String, BTreeMap<String, u64>> = self
            .io_rejected
            .iter()
            .map(|(input, m)| {
                let m = m.iter().map(|(r, n)| ((*r).to_owned(), *n)).collect();
                ((*input).to_owned(), m)
            })
            .collect();
        rejected.insert(
            "estimate".to_owned(),
            self.table
                .rejected()
                .map(|(r, n)| (r.as_str().to_owned(), n))
                .collect(),
        );
        let mut control = self.control.clone();
        (control.latency_us_p50, control.latency_us_p99) = percentiles(&self.latencies);
        let mut gossip: GossipCounters = self.gossip.clone();
        (gossip.latency_ms_p50, gossip.latency_ms_p99) = percentiles(&self.gossip_latencies);
        Status {
            schema: STATUS_SCHEMA,
            robot: self.cfg.robot.to_string(),
            fleet: self.cfg.fleet.to_string(),
            incarnation: self.incarnation,
            now,
            uptime_s,
            alarms: self.alarms(now),
            state: self.state_view(),
            diagnostics: self
                .voltage()
                .and_then(|v| v.last())
                .and_then(|l| l.out.as_ref())
                .map(|o| o.diagnostics.clone()),
            capacity: self.capacity_view(),
            estimator: self
                .voltage()
                .and_then(|v| v.estimator())
                .map(|e| e.report()),
            estimator_state: self
                .voltage()
                .and_then(|v| v.estimator())
                .map(|_| self.state_file),
            control,
            gossip,
            peers: self.peers_view(now),
            inputs: self
                .inputs
                .iter()
                .map(|(k, v)| ((*k).to_owned(), *v))
                .collect(),
            rejected,
            suspicions: self
                .table
                .suspicions()
                .map(|(s, n)| (s.as_str().to_owned(), n))
                .collect(),
            duplicates: self
                .table
                .duplicates()
                .iter()
                .map(|(r, d)| DuplicateView {
                    robot: r.to_string(),
                    accepted_incarnation: d.accepted_incarnation,
                    rival_incarnation: d.rival_incarnation,
                    rejected: d.rejected,
                })
                .collect(),
            path: self.path().map(|p| p.view()),
            linear: self.linear().and_then(|l| l.view()),
        }
    }

    fn state_view(&self) -> Option<StateView> {
        let command = self.last_command.as_ref();
        let (cmd, mode, valid_until) = command.map_or(([0.0, 0.0], None, None), |c| {
            (c.u, Some(c.mode), Some(c.valid_until))
        });
        match &self.framework {
            Framework::Voltage(v) => {
                let l = v.last()?;
                let own = v.own();
                Some(StateView {
                    stamp: l.stamp,
                    position: [l.position.x, l.position.y],
                    voltage: l.voltage,
                    v_m: own.v_m,
                    t_a: l.t_a,
                    eta: l.out.as_ref().map_or(0.0, |o| o.eta),
                    phase: own.phase,
                    command: cmd,
                    mode: mode.unwrap_or(l.mode),
                    valid_until,
                    charges: v.charges,
                    arrivals: v.arrivals,
                })
            }
            // FW2's state is its `path` object.
            Framework::Path(_) => None,
            // Chapter 4: `voltage` is `E`, `v_m` the current `E_min`, `t_a` `T_L` (4.12).
            Framework::Linear(m) => {
                let l = m.last()?;
                Some(StateView {
                    stamp: l.stamp,
                    position: [l.position.x, l.position.y],
                    voltage: l.energy,
                    v_m: m.e_min(),
                    t_a: l.t_l,
                    eta: l.out.as_ref().map_or(0.0, |o| o.eta),
                    phase: m.phase(),
                    command: cmd,
                    mode: mode.unwrap_or(l.mode),
                    valid_until,
                    charges: m.charges,
                    arrivals: m.arrivals,
                })
            }
        }
    }

    fn capacity_view(&self) -> Option<CapacityView> {
        if let Some(l) = self.linear() {
            // (4.32) for the robots in view; chapter 4 keeps δ_t whatever it finds.
            let f = l.fleet?;
            let delta_t = l.params().delta_t;
            return Some(CapacityView {
                robots: f.robots,
                delta_t,
                delta_t_cr: f.delta_t_cr,
                delta_t_kept: delta_t,
                over_capacity: delta_t > f.delta_t_cr,
                neediest: None,
            });
        }
        let v = self.voltage()?;
        let c = v.capacity.as_ref()?;
        let delta_t = v.params().delta_t;
        Some(CapacityView {
            robots: c.robots,
            delta_t,
            delta_t_cr: c.delta_t_cr,
            delta_t_kept: v.over_capacity.as_ref().map_or(delta_t, |o| o.delta_t_kept),
            over_capacity: v.over_capacity.is_some(),
            neediest: c.neediest.as_ref().map(|r| r.to_string()),
        })
    }

    fn peers_view(&self, now: f64) -> PeersView {
        let entries = self
            .table
            .summary(now)
            .into_iter()
            .map(|s| PeerLine {
                robot: s.robot.to_string(),
                alive: s.alive,
                in_view: s.in_view,
                incarnation: s.entry.map(|e| e.estimate.incarnation),
                seq: s.entry.map(|e| e.estimate.seq),
                stamp: s.entry.map(|e| e.estimate.stamp),
                age_s: s.entry.map(|e| e.age(now)),
                t_a_reported: s.entry.map(|e| e.estimate.t_a),
                t_a_aged: s.entry.map(|e| e.estimate.t_a_at(now)),
                phase: s.entry.map(|e| e.estimate.phase),
                accepted: s.entry.map_or(0, |e| e.accepted),
                restarts: s.entry.map_or(0, |e| e.restarts),
                quarantine: s.quarantine.map(|q| QuarantineView {
                    reason: q.reason.as_str().to_owned(),
                    since: q.since,
                    until: q.until,
                }),
                offences: s.entry.map_or(0, |e| e.offences()),
            })
            .collect();
        PeersView {
            in_view: self.table.view_len(now),
            entries,
        }
    }

    fn alarms(&self, now: f64) -> Vec<Alarm> {
        let mut alarms = Vec::new();
        if let Some(since) = self.lost_since {
            alarms.push(Alarm {
                kind: AlarmKind::InputLost,
                since,
                message: format!(
                    "no fresh, plausible telemetry since {since:.1} s: {}",
                    self.last_command
                        .as_ref()
                        .map_or("stopped", |c| c.mode.as_str())
                ),
            });
        }
        self.path_alarms(now, &mut alarms);
        self.voltage_alarms(now, &mut alarms);
        self.peer_alarms(now, &mut alarms);
        alarms
    }

    /// FW2's: with the fitted power model Lemma 12 fails, or the return costs more than its
    /// reserve is priced for.
    fn path_alarms(&self, now: f64, alarms: &mut Vec<Alarm>) {
        if let Some((r, s)) = self
            .path()
            .and_then(|p| p.power_report().map(|r| (r, p.stability())))
        {
            if r.lemma_12 == Lemma12::Broken {
                alarms.push(Alarm {
                    kind: AlarmKind::PowerModelUnstable,
                    since: now,
                    message: format!(
                        "with the fitted power model Lemma 12 fails: sqrt(m0/m2) in [{:.3}, {:.3}] m/s against v_r {} m/s and u_max {} m/s",
                        r.v_star_bounds[0], r.v_star_bounds[1], s.v_r, s.u_max
                    ),
                });
            }
            if r.underpriced {
                alarms.push(Alarm {
                    kind: AlarmKind::ReturnUnderpriced,
                    since: now,
                    message: format!(
                        "the return costs {:.1} J/m (at least {:.1}) by the fit, {:.1} J/m as configured: the reserve is priced low",
                        r.per_metre, r.per_metre_bounds[0], r.per_metre_configured
                    ),
                });
            }
        }
    }

    /// FW1's: the battery fit at an end of its range, more robots than the separation allows,
    /// the straight-return fallback.
    fn voltage_alarms(&self, now: f64, alarms: &mut Vec<Alarm>) {
        if let Some(v) = self.voltage() {
            if let Some(r) = v.estimator().filter(|e| e.at_edge()).map(|e| e.report()) {
                alarms.push(Alarm {
                    kind: AlarmKind::BatteryOutOfRange,
                    since: now,
                    message: format!(
                        "the battery fit piles up at an end of its k_e range [{:.3e}, {:.3e}] 1/s: the battery may be outside the prior; stepping with that end",
                        r.k_e_interval[0], r.k_e_interval[1]
                    ),
                });
            }
            if let Some(o) = &v.over_capacity {
                alarms.push(Alarm {
                    kind: AlarmKind::OverCapacity,
                    since: o.since,
                    message: format!(
                        "delta_t {:.1} s exceeds delta_t,cr {:.1} s of the {} robots in view: keeping {:.1} s, energy first",
                        v.params().delta_t,
                        o.capacity.delta_t_cr,
                        o.capacity.robots,
                        o.delta_t_kept
                    ),
                });
            }
            if let Some(since) = v.fallback_since {
                let reason = v
                    .last()
                    .and_then(|l| l.out.as_ref())
                    .and_then(|o| o.diagnostics.resolution)
                    .map_or_else(String::new, |r| format!("{r:?}"));
                alarms.push(Alarm {
                    kind: AlarmKind::Fallback,
                    since,
                    message: format!("straight return at the fastest admissible speed ({reason})"),
                });
            }
        }
    }

    /// The peer table's: duplicate ids, quarantined peers.
    fn peer_alarms(&self, now: f64, alarms: &mut Vec<Alarm>) {
        for (robot, d) in self.table.duplicates() {
            alarms.push(Alarm {
                kind: AlarmKind::DuplicateId,
                since: d.last_seen,
                message: format!(
                    "robot `{robot}`: incarnation {} followed, {} estimates of incarnation {} refused as its own ({} rival stream(s) in the view)",
                    d.accepted_incarnation,
                    d.rejected,
                    d.rival_incarnation,
                    self.table.rivals_in_view(robot, now)
                ),
            });
        }
        for s in self.table.summary(now) {
            if let Some(q) = s.quarantine {
                alarms.push(Alarm {
                    kind: AlarmKind::PeerQuarantined,
                    since: q.since,
                    message: format!(
                        "peer `{}` quarantined until {:.1} s ({}, offence {})",
                        s.robot,
                        q.until,
                        q.reason.as_str(),
                        q.offences
                    ),
                });
            }
        }
    }
}
