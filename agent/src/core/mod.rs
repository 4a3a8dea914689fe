//! The agent's state machine, sans IO: fed raw payloads (telemetry, nominals, estimates,
//! paths), liveliness changes and watchdog ticks with the fleet time `now`, it returns the
//! commands and estimates to publish and builds the status. The daemon ([`crate::daemon`])
//! owns one and does the Zenoh I/O and the timers around it; tests drive it directly.
//!
//! * **Step on arrival.** Each accepted telemetry sample is stepped at once and answered by a
//!   command carrying that sample's stamp and a `valid_until`.
//! * **The watchdog.** At `control.rate_hz` the daemon calls [`AgentCore::watchdog`]: once the
//!   latest good telemetry is older than `control.telemetry_timeout_s` (or there never was
//!   any), `control.on_telemetry_loss` applies, with its own modes (`lost_stop`,
//!   `lost_return`).
//! * **Peers are evidence.** Estimates go through the peer table's ordering and plausibility
//!   rules; the step sees only live, fresh, plausible peers, and the separation it keeps never
//!   exceeds what those robots can keep (the over-capacity alarm).

pub mod input;
pub mod linear;
pub mod path;
mod report;
pub mod voltage;

use std::collections::{BTreeMap, VecDeque};

use homeward_common::agent::{Agent, PeerView};
use homeward_common::ids::RobotId;
use homeward_common::keys;
use homeward_common::peers::{Accepted, PeerTable, Reject};
use homeward_common::wire::{self, Command, CommandMode, Estimate, Nominal, PathMsg, Telemetry};
use homeward_common::Vec2;
use homeward_transport::config::ConfigError;
use homeward_transport::logging::worth_logging;
use homeward_transport::InboxStats;

use crate::config::{AgentConfig, Mode, TelemetryLossPolicy};
use crate::status::{ControlCounters, GossipCounters, StateFileCounters};
use homeward_common::estimator::{BatteryEstimator, RestoreError};
use input::{InputReject, InputRules, Needs, NominalGate, TelemetryGate};
use linear::LinearMode;
use path::PathMode;
use voltage::VoltageMode;

/// Latency samples kept for the status percentiles.
const LATENCY_WINDOW: usize = 512;

/// The framework the agent runs.
#[derive(Debug)]
enum Framework {
    Voltage(Box<VoltageMode>),
    Path(Box<PathMode>),
    Linear(Box<LinearMode>),
}

/// The agent's state machine. See the [module docs](self).
#[derive(Debug)]
pub struct AgentCore {
    cfg: AgentConfig,
    incarnation: u64,
    framework: Framework,
    telemetry: TelemetryGate,
    nominal: NominalGate,
    table: PeerTable,
    seq: u64,
    /// s (fleet), `command_ttl_s` on the fleet clock.
    ttl: f64,
    last_command: Option<Command>,
    /// s (fleet), since when the input is lost.
    lost_since: Option<f64>,
    /// Refusals by input and reason.
    io_rejected: BTreeMap<&'static str, BTreeMap<&'static str, u64>>,
    /// The daemon's inbox figures by input, as last reported.
    inputs: BTreeMap<&'static str, InboxStats>,
    control: ControlCounters,
    gossip: GossipCounters,
    step_us_total: f64,
    latencies: VecDeque<f64>,
    /// Saves of the estimator's state file (the daemon reports them here).
    pub state_file: StateFileCounters,
    gossip_latencies: VecDeque<f64>,
}

/// Chapter 4's framework and what its telemetry needs (`voltage` read as `E`, within
/// `(0, control.voltage_max]`).
fn linear_framework(cfg: &AgentConfig) -> Result<(Framework, Needs), ConfigError> {
    let params = cfg.linear_params()?;
    let agent = homeward_common::linear::LinearAgent::new(cfg.robot.as_str(), params)
        .map_err(|e| ConfigError::invalid("linear", e.to_string()))?;
    let mode = LinearMode::new(
        agent,
        cfg.initial_e_min(&params),
        cfg.fleet_s(1.0 / cfg.control.rate_hz),
        cfg.fleet_s(cfg.control.telemetry_timeout_s),
    );
    let needs = Needs::Voltage {
        floor: 0.0,
        max: cfg.voltage_max(),
    };
    Ok((Framework::Linear(Box::new(mode)), needs))
}

/// Adds one to `map[key]` and returns the new count.
fn bump(map: &mut BTreeMap<&'static str, u64>, key: &'static str) -> u64 {
    let n = map.entry(key).or_insert(0);
    *n += 1;
    *n
}

fn push_window(window: &mut VecDeque<f64>, value: f64) {
    if window.len() == LATENCY_WINDOW {
        window.pop_front();
    }
    window.push_back(value);
}

impl AgentCore {
    /// A core for a validated configuration, running as `incarnation`.
    pub fn new(cfg: &AgentConfig, incarnation: u64) -> Result<Self, ConfigError> {
        let cfg = cfg.resolved()?;
        let params = cfg.agent_params()?;
        let rules = |max_age_wall: f64| InputRules {
            max_age: cfg.fleet_s(max_age_wall),
            max_future: cfg.fleet_s(cfg.control.max_input_future_s),
            frozen_after: cfg.fleet_s(cfg.control.frozen_after_s),
        };
        let (framework, needs) = match cfg.mode {
            Mode::Voltage => {
                let agent = Agent::new(cfg.robot.as_str(), params.clone())
                    .map_err(|e| ConfigError::invalid("model", e.to_string()))?;
                let mut v = VoltageMode::new(
                    agent,
                    cfg.initial_v_m(&params),
                    cfg.station.t_ch,
                    cfg.fleet_s(1.0 / cfg.control.rate_hz),
                    cfg.fleet_s(cfg.control.telemetry_timeout_s),
                );
                if cfg.estimator.enabled {
                    let e = BatteryEstimator::new(cfg.estimator, params.battery, params.v_lb)
                        .map_err(|e| ConfigError::invalid("model.battery", e.to_string()))?;
                    v = v.with_estimator(e);
                }
                let needs = Needs::Voltage {
                    floor: params.battery.floor(),
                    max: cfg.voltage_max(),
                };
                (Framework::Voltage(Box::new(v)), needs)
            }
            Mode::Path => (
                Framework::Path(Box::new(PathMode::new(&cfg)?)),
                Needs::Energy,
            ),
            Mode::Linear => linear_framework(&cfg)?,
        };
        Ok(Self {
            telemetry: TelemetryGate::new(rules(cfg.control.telemetry_timeout_s), needs),
            nominal: NominalGate::new(rules(cfg.control.nominal_timeout_s)),
            table: PeerTable::new(cfg.robot.clone(), incarnation, cfg.peer_table()),
            gossip: GossipCounters {
                max_age_s: cfg.max_age(),
                ..GossipCounters::default()
            },
            ttl: cfg.fleet_s(cfg.control.command_ttl_s),
            cfg,
            incarnation,
            framework,
            seq: 0,
            last_command: None,
            lost_since: None,
            io_rejected: BTreeMap::new(),
            inputs: BTreeMap::new(),
            control: ControlCounters::default(),
            step_us_total: 0.0,
            latencies: VecDeque::with_capacity(LATENCY_WINDOW),
            state_file: StateFileCounters::default(),
            gossip_latencies: VecDeque::with_capacity(LATENCY_WINDOW),
        })
    }

    /// The resolved configuration it runs with.
    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    /// This process's incarnation.
    pub fn incarnation(&self) -> u64 {
        self.incarnation
    }

    /// The peer table.
    pub fn peers(&self) -> &PeerTable {
        &self.table
    }

    /// The FW1 part, in voltage mode.
    pub fn voltage(&self) -> Option<&VoltageMode> {
        match &self.framework {
            Framework::Voltage(v) => Some(v),
            Framework::Path(_) | Framework::Linear(_) => None,
        }
    }

    /// The chapter-4 part, in linear mode.
    pub fn linear(&self) -> Option<&LinearMode> {
        match &self.framework {
            Framework::Linear(l) => Some(l),
            Framework::Voltage(_) | Framework::Path(_) => None,
        }
    }

    /// The estimator's fit to persist (`None` without an estimator).
    pub fn estimator_state(&self) -> Option<String> {
        self.voltage()
            .and_then(|v| v.estimator())
            .map(BatteryEstimator::save)
    }

    /// Resume the estimator from a saved fit; on a refusal the fit starts from its prior.
    pub fn restore_estimator(&mut self, saved: &str) -> Result<(), RestoreError> {
        let cfg = &self.cfg;
        let Framework::Voltage(v) = &mut self.framework else {
            return Ok(());
        };
        let Some(e) = v.estimator_mut() else {
            return Ok(());
        };
        let params = cfg.agent_params().map_err(|_| RestoreError::PriorChanged)?;
        *e = BatteryEstimator::restore(cfg.estimator, params.battery, params.v_lb, saved)?;
        Ok(())
    }

    /// The FW2 part, in path mode.
    pub fn path(&self) -> Option<&PathMode> {
        match &self.framework {
            Framework::Path(p) => Some(p),
            Framework::Voltage(_) | Framework::Linear(_) => None,
        }
    }

    fn reject_io(&mut self, input: &'static str, reason: &'static str, detail: &str) {
        let n = bump(self.io_rejected.entry(input).or_default(), reason);
        if worth_logging(n) {
            tracing::warn!(input, reason, count = n, detail, "refused a message");
        } else {
            tracing::debug!(input, reason, count = n, detail, "refused a message");
        }
    }

    /// A telemetry payload received at `now`. Accepted samples are stepped at once; the
    /// command to publish is returned.
    pub fn on_telemetry(&mut self, now: f64, bytes: &[u8]) -> Option<Command> {
        let t = match wire::decode_json::<Telemetry>(bytes) {
            Ok(t) => t,
            Err(e) => {
                self.reject_io("telemetry", InputReject::from(&e).as_str(), &e.to_string());
                return None;
            }
        };
        let moving = self
            .last_command
            .as_ref()
            .is_some_and(|c| c.u[0].hypot(c.u[1]) > 1e-6);
        let t = match self.telemetry.offer(now, t, moving) {
            Ok(t) => t.clone(),
            Err(r) => {
                let detail = format!("now {now:.3} s");
                self.reject_io("telemetry", r.as_str(), &detail);
                return None;
            }
        };
        if let Some(since) = self.lost_since.take() {
            tracing::info!(since, "telemetry back: stepping again");
        }
        self.control.telemetry_lost = false;
        Some(self.step(now, &t))
    }

    /// One step on the accepted sample `t`.
    fn step(&mut self, now: f64, t: &Telemetry) -> Command {
        let u_nom = match self.nominal.fresh(now) {
            Some(u) => Vec2::new(u[0], u[1]),
            None => {
                self.control.nominal_stale_steps += 1;
                Vec2::zeros()
            }
        };
        let (u, vw, mode, step_us) = match &mut self.framework {
            Framework::Voltage(v) => {
                let capacity = self.table.capacity(now, &v.discharge(), v.t_ch());
                let mut views: Vec<PeerView<'_>> = Vec::new();
                self.table.view(now, &mut views);
                let d = v.step(now, t, u_nom, &views, capacity);
                let relax = v.last().and_then(|l| l.out.as_ref()).map_or("none", |o| {
                    match o.diagnostics.relaxation {
                        homeward_common::agent::Relaxation::None => "none",
                        homeward_common::agent::Relaxation::Balanced => "balanced",
                        homeward_common::agent::Relaxation::Coordination => "coordination",
                        homeward_common::agent::Relaxation::UpperGuard => "upper_guard",
                    }
                });
                *self
                    .control
                    .relaxations
                    .entry(relax.to_owned())
                    .or_insert(0) += 1;
                self.control.fallbacks = v.fallbacks;
                self.control.short_of_energy = v.short_of_energy;
                self.control.step_errors = v.step_errors;
                (d.command, None, d.mode, d.step_us)
            }
            Framework::Path(p) => {
                let dt =
                    p.view()
                        .stamp
                        .map_or(self.cfg.fleet_s(1.0 / self.cfg.control.rate_hz), |s| {
                            (t.stamp - s)
                                .clamp(1e-6, self.cfg.fleet_s(self.cfg.control.telemetry_timeout_s))
                        });
                let d = p.step(t, dt, u_nom);
                if d.fallback {
                    self.control.fallbacks += 1;
                }
                (d.u, d.vw, d.mode, d.step_us)
            }
            Framework::Linear(l) => {
                let mut views: Vec<PeerView<'_>> = Vec::new();
                self.table.view(now, &mut views);
                let d = l.step(t, u_nom, &views);
                self.control.fallbacks = l.fallbacks;
                self.control.step_errors = l.step_errors;
                (d.command, None, d.mode, d.step_us)
            }
        };
        self.control.steps += 1;
        self.control.qp_us_last = step_us;
        self.control.qp_us_max = self.control.qp_us_max.max(step_us);
        self.step_us_total += step_us;
        self.control.qp_us_mean = self.step_us_total / self.control.steps as f64;
        self.command(now, Some(t.stamp), u, vw, mode)
    }

    /// The command to publish, stamped now, valid for `control.command_ttl_s`.
    fn command(
        &mut self,
        now: f64,
        telemetry_stamp: Option<f64>,
        u: Vec2,
        vw: Option<(f64, f64)>,
        mode: CommandMode,
    ) -> Command {
        let stamp = now.max(0.0);
        let c = Command {
            stamp,
            telemetry_stamp,
            valid_until: stamp + self.ttl,
            u: [u.x, u.y],
            v: vw.map(|(v, _)| v),
            omega: vw.map(|(_, w)| w),
            mode,
        };
        self.control.commands += 1;
        self.last_command = Some(c.clone());
        c
    }

    /// A nominal payload received at `now`.
    pub fn on_nominal(&mut self, now: f64, bytes: &[u8]) {
        let refused = match wire::decode_json::<Nominal>(bytes) {
            Ok(n) => self
                .nominal
                .offer(now, n)
                .err()
                .map(|r| (r, format!("now {now:.3} s"))),
            Err(e) => Some((InputReject::from(&e), e.to_string())),
        };
        if let Some((r, detail)) = refused {
            self.reject_io("nominal", r.as_str(), &detail);
        }
    }

    /// The watchdog at `now`: the loss command when the input is lost, else nothing (the
    /// steps answer the telemetry).
    pub fn watchdog(&mut self, now: f64) -> Option<Command> {
        self.control.ticks += 1;
        if self.telemetry.fresh(now).is_some() {
            return None;
        }
        self.control.telemetry_lost_ticks += 1;
        self.control.telemetry_lost = true;
        let known = self
            .telemetry
            .last()
            .map(|t| Vec2::new(t.position[0], t.position[1]));
        let (station, v_r) = match &self.framework {
            Framework::Voltage(v) => (v.params().station, v.params().v_r),
            Framework::Path(p) => (p.params().station, p.params().settings.v_r),
            Framework::Linear(l) => (l.params().station, self.cfg.model.v_r),
        };
        let policy = self.cfg.control.on_telemetry_loss;
        let (u, mode) = match (policy, known) {
            (TelemetryLossPolicy::StraightReturn, Some(x)) => {
                (station.straight_return(x, v_r), CommandMode::LostReturn)
            }
            _ => (Vec2::zeros(), CommandMode::LostStop),
        };
        if self.lost_since.is_none() {
            self.lost_since = Some(now);
            let last_stamp = self.telemetry.last().map(|t| t.stamp);
            let budget = self.voltage().and_then(VoltageMode::standstill_budget);
            tracing::warn!(
                policy = ?policy,
                last_stamp,
                standstill_budget_s = budget,
                "telemetry lost (none, stale or refused): commanding {}",
                mode.as_str()
            );
        }
        let vw = self.path().and_then(|p| p.inputs(u));
        if let Framework::Path(p) = &mut self.framework {
            p.commanded(u, mode);
        }
        Some(self.command(now, None, u, vw, mode))
    }

    /// Records the lateness of a watchdog tick (the daemon measures it).
    pub fn note_tick_lateness(&mut self, lateness_ms: f64, period_ms: f64) {
        self.control.max_lateness_ms = self.control.max_lateness_ms.max(lateness_ms);
        if lateness_ms > period_ms {
            self.control.missed_deadlines += (lateness_ms / period_ms).floor().max(1.0) as u64;
        }
    }

    /// The daemon's inbox figures for `input` (shown in the status as they are).
    pub fn note_inputs(&mut self, input: &'static str, stats: InboxStats) {
        self.inputs.insert(input, stats);
    }

    /// Records a telemetry → command latency (µs, measured by the daemon).
    pub fn note_latency(&mut self, us: f64) {
        push_window(&mut self.latencies, us);
    }

    /// An estimate payload received on `key` at `now`.
    pub fn on_estimate(&mut self, now: f64, key: &str, bytes: &[u8]) {
        let Some(robot) = keys::parse_robot_from_estimate_key(&self.cfg.fleet, key) else {
            self.table.count(Reject::BadId);
            let n = self.table.rejected_count(Reject::BadId);
            if worth_logging(n) {
                tracing::warn!(
                    count = n,
                    "refused an estimate on a key that is not an estimate key"
                );
            }
            return;
        };
        let before = self.table.quarantine(&robot, now).is_some();
        match self.table.offer_bytes(&robot, bytes, now) {
            Ok(kind) => self.accepted_estimate(now, &robot, kind, before),
            Err((reason, detail)) => {
                let n = self.table.rejected_count(reason);
                let duplicate = matches!(
                    reason,
                    Reject::OwnRobotId | Reject::IncarnationConflict | Reject::SeqConflict
                );
                if duplicate && worth_logging(n) {
                    tracing::error!(robot = %robot, reason = reason.as_str(), count = n, "two processes claim one robot id (or one incarnation): duplicate robot id or an impostor");
                } else if worth_logging(n) {
                    tracing::warn!(robot = %robot, reason = reason.as_str(), count = n, detail, "refused an estimate");
                }
            }
        }
    }

    fn accepted_estimate(
        &mut self,
        now: f64,
        robot: &RobotId,
        kind: Accepted,
        was_quarantined: bool,
    ) {
        self.gossip.accepted += 1;
        if let Some(e) = self.table.get(robot) {
            let latency_ms = 1e3 * (now - e.estimate.stamp) / self.cfg.clock.speedup;
            push_window(&mut self.gossip_latencies, latency_ms);
        }
        match kind {
            Accepted::New => tracing::info!(peer = %robot, "new peer"),
            Accepted::Restart { previous } => {
                self.gossip.restarts += 1;
                tracing::info!(peer = %robot, previous, "peer restarted (new incarnation)");
            }
            Accepted::Update => {}
        }
        if let Some(q) = self.table.quarantine(robot, now) {
            if !was_quarantined {
                tracing::warn!(peer = %robot, reason = q.reason.as_str(), until = q.until, offences = q.offences, "peer quarantined: its estimates contradict themselves; it no longer counts for coordination");
            }
        }
    }

    /// A liveliness change of the agent key `key`.
    pub fn on_liveliness(&mut self, key: &str, up: bool) {
        let Some(robot) = keys::parse_robot_from_alive_key(&self.cfg.fleet, key) else {
            self.reject_io("liveliness", "bad_key", key);
            return;
        };
        if robot == self.cfg.robot {
            return;
        }
        let refused = self.table.liveliness_refused();
        self.table.liveliness(&robot, up);
        let n = self.table.liveliness_refused();
        if n > refused {
            bump(
                self.io_rejected.entry("liveliness").or_default(),
                "not_recorded",
            );
            if worth_logging(n) {
                tracing::warn!(peer = %robot, refused = n, "liveliness token not recorded: not a member, or the peer table is full");
            }
        } else if self.table.config().members.is_some() {
            // A member's token: worth a line (an open fleet's tokens are anyone's to flood).
            tracing::info!(peer = %robot, up, "peer liveliness");
        } else {
            tracing::debug!(peer = %robot, up, "peer liveliness");
        }
    }

    /// A planner's path payload (FW2) at `now`.
    pub fn on_path(&mut self, now: f64, bytes: &[u8]) {
        let Framework::Path(p) = &mut self.framework else {
            return;
        };
        let refused = match wire::decode_json::<PathMsg>(bytes) {
            Ok(msg) => p.on_path(&msg, now).err(),
            Err(e) => Some((InputReject::from(&e).as_str(), e.to_string())),
        };
        if let Some((reason, detail)) = refused {
            self.reject_io("path", reason, &detail);
        }
    }

    /// The next estimate to gossip (FW1 or chapter 4, after the first step); counts it as
    /// sent.
    pub fn estimate(&mut self) -> Option<Estimate> {
        let (robot, seq) = (&self.cfg.robot, self.seq + 1);
        let e = match &self.framework {
            Framework::Voltage(v) => v.estimate(robot, self.incarnation, seq)?,
            Framework::Linear(l) => l.estimate(robot, self.incarnation, seq)?,
            Framework::Path(_) => return None,
        };
        if let Err(err) = e.validate() {
            tracing::warn!(error = %err, "own estimate invalid; not sent");
            return None;
        }
        self.seq += 1;
        self.gossip.sent += 1;
        Some(e)
    }

    /// Housekeeping at `now`: forgets peers long gone.
    pub fn prune(&mut self, now: f64) {
        self.table.prune(now, 10.0 * self.cfg.max_age());
    }

    /// The last command published.
    pub fn last_command(&self) -> Option<&Command> {
        self.last_command.as_ref()
    }
}

#[cfg(test)]
mod linear_tests;
#[cfg(test)]
mod tests;
