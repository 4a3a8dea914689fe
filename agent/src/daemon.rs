//! The daemon loop: one task owning all state (no locks), driven by `tokio::select!` over the
//! control, gossip and status timers, the Zenoh subscribers and the shutdown event. The QP
//! step runs on the blocking pool so it never holds a runtime worker.

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use homeward_common::agent::{
    Action, Agent, AgentParams, OwnState, PeerView, Relaxation, StepInput, StepOutput,
};
use homeward_common::cbf::ChargingStation;
use homeward_common::filter::Resolution;
use homeward_common::ids::RobotId;
use homeward_common::keys;
use homeward_common::peers::{Accepted, PeerTable, Reject};
use homeward_common::wire::{
    self, Command, CommandMode, Discharge, Estimate, Nominal, PathMsg, Phase, Telemetry,
};
use homeward_common::Vec2;
use homeward_transport::clock::FleetClock;
use homeward_transport::liveliness::{self, Watch};
use homeward_transport::{keys as tkeys, Shutdown};
use tokio::time::MissedTickBehavior;
use zenoh::bytes::Encoding;
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample};
use zenoh::Session;

use crate::config::{AgentConfig, Mode, TelemetryLossPolicy};
use crate::path_mode::{PathMode, Tick};
use crate::sim::SimRobot;
use crate::status::{
    ControlCounters, DuplicateView, GossipCounters, PeerLine, PeersView, StateView, Status,
};

/// Capacity of the estimate ring (latest-wins under overload).
const ESTIMATE_RING: usize = 256;
/// Capacity of the telemetry and nominal rings.
const IO_RING: usize = 8;
/// Latency samples kept for the status percentiles.
const LATENCY_WINDOW: usize = 512;
/// Budget for the final estimate, token undeclaration and session close.
const CLOSE_BUDGET: Duration = Duration::from_millis(1200);

/// Everything the loop owns.
struct Daemon {
    cfg: AgentConfig,
    clock: FleetClock,
    params: AgentParams,
    incarnation: u64,
    started: Instant,
    agent: Option<Agent>,
    own: OwnState,
    last: Option<LastStep>,
    seq: u64,
    table: PeerTable,
    sim: Option<SimRobot>,
    /// FW2 (`mode = "path"`): replaces the FW1 step, its sim and its gossip.
    path: Option<PathMode>,
    telemetry: Option<(Telemetry, Instant)>,
    nominal: Option<(Nominal, Instant)>,
    control: ControlCounters,
    gossip: GossipCounters,
    qp_total_us: f64,
    latencies: VecDeque<f64>,
    io_rejected: BTreeMap<&'static str, BTreeMap<&'static str, u64>>,
    last_tick_fleet: Option<f64>,
    last_command: Vec2,
    buf: Vec<u8>,
}

/// The result of the last step, kept for gossip and status.
struct LastStep {
    stamp: f64,
    position: Vec2,
    voltage: f64,
    out: Option<StepOutput>,
    command: Vec2,
    mode: CommandMode,
}

/// The Zenoh entities of the agent.
struct Io {
    estimate_pub: Publisher<'static>,
    status_pub: Publisher<'static>,
    command_pub: Publisher<'static>,
    telemetry_pub: Option<Publisher<'static>>,
    estimates: Subscriber<RingChannelHandler<Sample>>,
    telemetry_sub: Option<Subscriber<RingChannelHandler<Sample>>>,
    nominal_sub: Option<Subscriber<RingChannelHandler<Sample>>>,
    path_sub: Option<Subscriber<RingChannelHandler<Sample>>>,
    watch: Watch,
}

async fn publisher(
    session: &Session,
    key: String,
    encoding: Encoding,
    express: bool,
) -> anyhow::Result<Publisher<'static>> {
    let ke = tkeys::concrete(key)?;
    session
        .declare_publisher(ke.clone())
        .encoding(encoding)
        .congestion_control(CongestionControl::Drop)
        .express(express)
        .await
        .map_err(|e| anyhow!("declaring the publisher on `{ke}`: {e}"))
}

async fn subscriber(
    session: &Session,
    key: String,
    ring: usize,
) -> anyhow::Result<Subscriber<RingChannelHandler<Sample>>> {
    let ke = tkeys::pattern(key)?;
    session
        .declare_subscriber(ke.clone())
        .allowed_origin(Locality::Remote)
        .with(RingChannel::new(ring))
        .await
        .map_err(|e| anyhow!("declaring the subscriber on `{ke}`: {e}"))
}

fn bump(map: &mut BTreeMap<&'static str, u64>, key: &'static str) -> u64 {
    let n = map.entry(key).or_insert(0);
    *n += 1;
    *n
}

/// Logs the 1st, 10th, 100th, ... refusal of a kind at WARN, the others at DEBUG.
fn log_reject(input: &'static str, reason: &str, count: u64, detail: &str) {
    let mut n = count;
    while n % 10 == 0 && n > 1 {
        n /= 10;
    }
    if n == 1 {
        tracing::warn!(input, reason, count, detail, "refused a message");
    } else {
        tracing::debug!(input, reason, count, detail, "refused a message");
    }
}

fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted.get(idx).copied()
}

/// Runs the agent until `shutdown` fires (then exits cleanly) or a runtime failure.
pub async fn run(cfg: AgentConfig, session: Session, mut shutdown: Shutdown) -> anyhow::Result<()> {
    let clock = FleetClock::new(cfg.clock);
    let params = cfg.agent_params()?;
    let incarnation: u64 = rand::random();
    let agent = Agent::new(cfg.robot.as_str(), params.clone()).context("building the agent")?;
    let path = if cfg.mode == Mode::Path {
        Some(PathMode::new(&cfg)?)
    } else {
        None
    };
    let simulated = cfg.sim.enabled;
    let sim = if simulated && path.is_none() {
        Some(SimRobot::new(&cfg)?)
    } else {
        None
    };
    let (fleet, robot) = (&cfg.fleet, &cfg.robot);

    // A token for our id before ours exists: another process runs as this robot.
    let alive_key = keys::alive_agent(fleet, robot);
    match session
        .liveliness()
        .get(tkeys::concrete(alive_key.clone())?)
        .timeout(Duration::from_millis(300))
        .await
    {
        Ok(replies) => {
            let mut others = 0;
            while let Ok(r) = replies.recv_async().await {
                if r.result().is_ok() {
                    others += 1;
                }
            }
            if others > 0 {
                tracing::error!(robot = %robot, "another process already holds the liveliness token of this robot id: duplicate robot id");
            }
        }
        Err(e) => tracing::warn!(error = %e, "liveliness snapshot failed"),
    }

    let watch = Watch::declare(&session, keys::alive_agents_all(fleet)).await?;
    let io = Io {
        estimate_pub: publisher(
            &session,
            keys::estimate(fleet, robot),
            Encoding::APPLICATION_OCTET_STREAM,
            true,
        )
        .await?,
        status_pub: publisher(
            &session,
            keys::agent_status(fleet, robot),
            Encoding::APPLICATION_JSON,
            false,
        )
        .await?,
        command_pub: publisher(
            &session,
            keys::command(fleet, robot),
            Encoding::APPLICATION_JSON,
            true,
        )
        .await?,
        telemetry_pub: if simulated {
            Some(
                publisher(
                    &session,
                    keys::telemetry(fleet, robot),
                    Encoding::APPLICATION_JSON,
                    false,
                )
                .await?,
            )
        } else {
            None
        },
        estimates: subscriber(&session, keys::estimates_all(fleet), ESTIMATE_RING).await?,
        telemetry_sub: if !simulated {
            Some(subscriber(&session, keys::telemetry(fleet, robot), IO_RING).await?)
        } else {
            None
        },
        nominal_sub: if !simulated {
            Some(subscriber(&session, keys::nominal(fleet, robot), IO_RING).await?)
        } else {
            None
        },
        path_sub: if path.is_some() {
            Some(subscriber(&session, keys::path(fleet, robot), IO_RING).await?)
        } else {
            None
        },
        watch,
    };
    let token = liveliness::declare_token(&session, alive_key).await?;

    let initial_v_m = cfg.initial_v_m(&params);
    let start_position = sim.as_ref().map_or(Vec2::zeros(), |s| s.body.position);
    if let Some(p) = path.as_ref() {
        let st = p.stability();
        tracing::info!(
            e_nom = p.params().e_nom,
            v_r = st.v_r,
            v_star = st.v_star,
            u_max = st.u_max,
            disturbance_margin = st.disturbance_margin,
            per_metre = st.per_metre,
            "path mode (FW2): Lemma 12 holds; no arrival gossip"
        );
    }
    let mut d = Daemon {
        table: PeerTable::new(robot.clone(), incarnation, cfg.peer_table()),
        gossip: GossipCounters {
            max_age_s: cfg.max_age(),
            ..GossipCounters::default()
        },
        clock,
        params,
        incarnation,
        started: Instant::now(),
        agent: Some(agent),
        own: OwnState {
            position: start_position,
            voltage: 0.0,
            v_m: initial_v_m,
            phase: Phase::Mission,
        },
        last: None,
        seq: 0,
        sim,
        path,
        telemetry: None,
        nominal: None,
        control: ControlCounters::default(),
        qp_total_us: 0.0,
        latencies: VecDeque::with_capacity(LATENCY_WINDOW),
        io_rejected: BTreeMap::new(),
        last_tick_fleet: None,
        last_command: Vec2::zeros(),
        buf: Vec::with_capacity(256),
        cfg,
    };
    tracing::info!(
        fleet = %d.cfg.fleet, robot = %d.cfg.robot, incarnation, sim = d.cfg.sim.enabled,
        mode = ?d.cfg.mode,
        speedup = d.clock.speedup(), v_m = initial_v_m, "agent running"
    );

    let result = d.run_loop(&io, &mut shutdown).await;

    // Lifecycle: final estimate, token gone, session closed — within the budget.
    let close = async {
        if let Err(e) = d.publish_estimate(&io).await {
            tracing::warn!(error = %e, "final estimate not sent");
        }
        if let Err(e) = token.undeclare().await {
            tracing::warn!(error = %e, "undeclaring the liveliness token");
        }
        drop(io);
        if let Err(e) = session.close().await {
            tracing::warn!(error = %e, "closing the session");
        }
    };
    if tokio::time::timeout(CLOSE_BUDGET, close).await.is_err() {
        tracing::warn!("shutdown budget exceeded; exiting without a clean close");
    }
    tracing::info!(sent = d.gossip.sent, "agent stopped");
    result
}

impl Daemon {
    fn period(rate_hz: f64) -> Duration {
        Duration::from_secs_f64(1.0 / rate_hz)
    }

    async fn run_loop(&mut self, io: &Io, shutdown: &mut Shutdown) -> anyhow::Result<()> {
        let control_period = Self::period(self.cfg.control.rate_hz);
        let mut control = tokio::time::interval(control_period);
        control.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut gossip = tokio::time::interval(Self::period(self.cfg.gossip.rate_hz));
        gossip.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut status = tokio::time::interval(Self::period(self.cfg.status.rate_hz));
        status.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut prune = tokio::time::interval(Duration::from_secs(10));
        prune.set_missed_tick_behavior(MissedTickBehavior::Skip);

        loop {
            tokio::select! {
                biased;
                _ = shutdown.recv() => return Ok(()),
                scheduled = control.tick() => {
                    self.control_tick(io, scheduled.into_std(), control_period).await?;
                }
                _ = gossip.tick() => {
                    if self.last.is_some() {
                        self.publish_estimate(io).await?;
                    }
                }
                _ = status.tick() => self.publish_status(io).await,
                _ = prune.tick() => {
                    let now = self.clock.now();
                    self.table.prune(now, 10.0 * self.cfg.max_age());
                }
                s = io.estimates.recv_async() => {
                    let s = s.map_err(|e| anyhow!("estimate subscriber closed: {e}"))?;
                    self.on_estimate(&s);
                }
                ev = io.watch.recv() => {
                    let ev = ev.ok_or_else(|| anyhow!("liveliness watch closed"))?;
                    self.on_liveliness(&ev.key, ev.up);
                }
                s = recv_opt(io.telemetry_sub.as_ref()) => {
                    let s = s.map_err(|e| anyhow!("telemetry subscriber closed: {e}"))?;
                    self.on_telemetry(&s);
                }
                s = recv_opt(io.nominal_sub.as_ref()) => {
                    let s = s.map_err(|e| anyhow!("nominal subscriber closed: {e}"))?;
                    self.on_nominal(&s);
                }
                s = recv_opt(io.path_sub.as_ref()) => {
                    let s = s.map_err(|e| anyhow!("path subscriber closed: {e}"))?;
                    self.on_path(&s);
                }
            }
        }
    }

    fn reject_io(&mut self, input: &'static str, reason: &'static str, detail: &str) {
        let n = bump(self.io_rejected.entry(input).or_default(), reason);
        log_reject(input, reason, n, detail);
    }

    fn on_estimate(&mut self, s: &Sample) {
        let now = self.clock.now();
        let Some(robot) =
            keys::parse_robot_from_estimate_key(&self.cfg.fleet, s.key_expr().as_str())
        else {
            self.table.count(Reject::BadId);
            let n = self.table.rejected_count(Reject::BadId);
            log_reject("estimate", "bad_id", n, s.key_expr().as_str());
            return;
        };
        let bytes = s.payload().to_bytes();
        match self.table.offer_bytes(&robot, &bytes, now) {
            Ok(kind) => {
                self.gossip.accepted += 1;
                if let Some(e) = self.table.get(&robot) {
                    let latency_ms = 1e3 * (now - e.estimate.stamp) / self.clock.speedup();
                    if self.latencies.len() == LATENCY_WINDOW {
                        self.latencies.pop_front();
                    }
                    self.latencies.push_back(latency_ms);
                }
                match kind {
                    Accepted::New => tracing::info!(peer = %robot, "new peer"),
                    Accepted::Restart { previous } => {
                        self.gossip.restarts += 1;
                        tracing::info!(peer = %robot, previous, "peer restarted (new incarnation)");
                    }
                    Accepted::Update => {}
                }
            }
            Err((reason, detail)) => {
                let n = self.table.rejected_count(reason);
                if matches!(reason, Reject::OwnRobotId | Reject::IncarnationConflict) {
                    if n == 1 || n % 50 == 0 {
                        tracing::error!(robot = %robot, reason = reason.as_str(), count = n, "two processes claim this robot id: duplicate robot id");
                    }
                } else {
                    log_reject("estimate", reason.as_str(), n, &detail);
                }
            }
        }
    }

    fn on_liveliness(&mut self, key: &str, up: bool) {
        let Some(robot) = keys::parse_robot_from_alive_key(&self.cfg.fleet, key) else {
            self.reject_io("liveliness", "bad_key", key);
            return;
        };
        if robot == self.cfg.robot {
            return;
        }
        tracing::info!(peer = %robot, up, "peer liveliness");
        self.table.liveliness(&robot, up);
    }

    fn on_telemetry(&mut self, s: &Sample) {
        let bytes = s.payload().to_bytes();
        if let Some(path) = self.path.as_mut() {
            let refused = match wire::decode_json::<Telemetry>(&bytes) {
                Ok(t) => path.on_telemetry(t).err(),
                Err(e) => Some((Reject::from(&e).as_str(), e.to_string())),
            };
            if let Some((reason, detail)) = refused {
                self.reject_io("telemetry", reason, &detail);
            }
            return;
        }
        match wire::decode_json::<Telemetry>(&bytes) {
            Ok(t) if t.voltage.is_none() => {
                self.reject_io("telemetry", "missing_voltage", "FW1 needs `voltage`")
            }
            Ok(t) => match t
                .voltage
                .map(|v| self.params.battery.check_voltage("voltage", v))
            {
                Some(Err(e)) => self.reject_io("telemetry", "invalid", &e.to_string()),
                _ => self.telemetry = Some((t, Instant::now())),
            },
            Err(e) => {
                let reason = Reject::from(&e).as_str();
                self.reject_io("telemetry", reason, &e.to_string());
            }
        }
    }

    /// A planner's path (FW2): decoded strictly, then offered to Algorithm 2.
    fn on_path(&mut self, s: &Sample) {
        let now = self.clock.now();
        let bytes = s.payload().to_bytes();
        let Some(path) = self.path.as_mut() else {
            return;
        };
        let refused = match wire::decode_json::<PathMsg>(&bytes) {
            Ok(msg) => path.on_path(&msg, now).err(),
            Err(e) => Some((Reject::from(&e).as_str(), e.to_string())),
        };
        if let Some((reason, detail)) = refused {
            self.reject_io("path", reason, &detail);
        }
    }

    /// The mission's command if fresh, else zero.
    fn fresh_nominal(&self) -> Vec2 {
        let nominal_timeout = Duration::from_secs_f64(self.cfg.control.nominal_timeout_s);
        self.nominal
            .as_ref()
            .filter(|(_, at)| at.elapsed() <= nominal_timeout)
            .map_or(Vec2::zeros(), |(n, _)| Vec2::new(n.u[0], n.u[1]))
    }

    /// One FW2 tick: the homing filter, the command, and the sim's telemetry.
    async fn path_tick(&mut self, io: &Io, now: f64, dt: f64) {
        let nominal = self.fresh_nominal();
        let timeout = Duration::from_secs_f64(self.cfg.control.telemetry_timeout_s);
        let Some(path) = self.path.as_mut() else {
            return;
        };
        match path.tick(now, dt, nominal, timeout) {
            Tick::Lost { known } => {
                let v_r = path.params().v_r;
                let station = path.params().station;
                let (u, mode) = self.telemetry_lost(known, station, v_r);
                let vw = self.path.as_mut().and_then(|p| {
                    p.commanded(u, mode);
                    p.inputs(u)
                });
                self.publish_command_vw(io, now, u, vw, mode).await;
            }
            Tick::Command {
                u,
                vw,
                mode,
                telemetry,
                qp_us,
                fallback,
            } => {
                self.control.telemetry_lost = false;
                self.control.steps += 1;
                self.control.qp_us_last = qp_us;
                self.control.qp_us_max = self.control.qp_us_max.max(qp_us);
                self.qp_total_us += qp_us;
                self.control.qp_us_mean = self.qp_total_us / self.control.steps as f64;
                if fallback {
                    self.control.fallbacks += 1;
                }
                self.publish_command_vw(io, now, u, vw, mode).await;
                if let (Some(p), Some(t)) = (io.telemetry_pub.as_ref(), telemetry) {
                    match wire::encode_json(&t) {
                        Ok(bytes) => {
                            if let Err(e) = p.put(bytes).await {
                                tracing::debug!(error = %e, "telemetry put");
                            }
                        }
                        Err(e) => tracing::warn!(error = %e, "sim telemetry not encodable"),
                    }
                }
            }
        }
    }

    fn on_nominal(&mut self, s: &Sample) {
        let bytes = s.payload().to_bytes();
        match wire::decode_json::<Nominal>(&bytes) {
            Ok(n) => self.nominal = Some((n, Instant::now())),
            Err(e) => {
                let reason = Reject::from(&e).as_str();
                self.reject_io("nominal", reason, &e.to_string());
            }
        }
    }

    /// One control tick: sense, step (on the blocking pool), actuate, account the deadline.
    async fn control_tick(
        &mut self,
        io: &Io,
        scheduled: Instant,
        period: Duration,
    ) -> anyhow::Result<()> {
        let start = Instant::now();
        self.control.ticks += 1;
        let lateness = start.saturating_duration_since(scheduled);
        self.control.max_lateness_ms = self
            .control
            .max_lateness_ms
            .max(lateness.as_secs_f64() * 1e3);
        let now = self.clock.now();
        let dt = match self.last_tick_fleet {
            Some(t) if now > t => now - t,
            _ => self.clock.fleet_span(period),
        };
        self.last_tick_fleet = Some(now);
        if self.path.is_some() {
            self.path_tick(io, now, dt).await;
            self.account(start, lateness, period);
            return Ok(());
        }

        // Sense.
        let (position, voltage, u_nom) = if let Some(sim) = self.sim.as_mut() {
            sim.advance(self.last_command, dt, now);
            let v = sim.measure();
            let u = match sim.nominal(now, dt) {
                Ok(u) => u,
                Err(e) => {
                    tracing::warn!(error = %e, "mission failed; nominal set to zero");
                    Vec2::zeros()
                }
            };
            (sim.body.position, v, u)
        } else {
            let timeout = Duration::from_secs_f64(self.cfg.control.telemetry_timeout_s);
            let fresh = self
                .telemetry
                .as_ref()
                .filter(|(_, at)| at.elapsed() <= timeout)
                .map(|(t, _)| (Vec2::new(t.position[0], t.position[1]), t.voltage));
            let Some((p, Some(v))) = fresh else {
                let known = self
                    .telemetry
                    .as_ref()
                    .map(|(t, _)| Vec2::new(t.position[0], t.position[1]));
                let (u, mode) = self.telemetry_lost(known, self.params.station, self.params.v_r);
                self.publish_command(io, now, u, mode).await;
                self.account(start, lateness, period);
                return Ok(());
            };
            self.control.telemetry_lost = false;
            (p, v, self.fresh_nominal())
        };
        self.own.position = position;
        self.own.voltage = voltage;

        // Step off the runtime: the solver may take up to ~1 ms.
        let peers: Vec<(String, f64, Phase)> = {
            let mut view: Vec<PeerView<'_>> = Vec::new();
            self.table.view(now, &mut view);
            view.iter()
                .map(|p| (p.id.to_owned(), p.t_a, p.phase))
                .collect()
        };
        let Some(mut agent) = self.agent.take() else {
            return Err(anyhow!("the agent was lost by a failed step"));
        };
        let state = self.own;
        let (agent, result, elapsed) = tokio::task::spawn_blocking(move || {
            let views: Vec<PeerView<'_>> = peers
                .iter()
                .map(|(id, t_a, phase)| PeerView {
                    id,
                    t_a: *t_a,
                    phase: *phase,
                })
                .collect();
            let t0 = Instant::now();
            let r = agent.step(&StepInput {
                state,
                peers: &views,
                u_nom,
                dt,
            });
            (agent, r, t0.elapsed())
        })
        .await
        .context("the step task panicked")?;
        self.agent = Some(agent);
        let us = elapsed.as_secs_f64() * 1e6;

        let (command, mode, out) = match result {
            Ok(out) => {
                self.control.steps += 1;
                self.control.qp_us_last = us;
                self.control.qp_us_max = self.control.qp_us_max.max(us);
                self.qp_total_us += us;
                self.control.qp_us_mean = self.qp_total_us / self.control.steps as f64;
                let dg = &out.diagnostics;
                let relax = match dg.relaxation {
                    Relaxation::None => "none",
                    Relaxation::Coordination => "coordination",
                    Relaxation::UpperGuard => "upper_guard",
                    Relaxation::VmBounds => "vm_bounds",
                };
                bump(&mut self.control.relaxations, relax);
                let mode = match (dg.action, dg.resolution) {
                    (Action::Hold, _) => CommandMode::Stop,
                    (Action::Leave, _) | (_, Some(Resolution::PassedThrough)) => {
                        CommandMode::Passed
                    }
                    (_, Some(Resolution::Fallback { .. })) => {
                        self.control.fallbacks += 1;
                        CommandMode::FallbackReturn
                    }
                    _ => CommandMode::Filtered,
                };
                if self.own.phase != out.phase {
                    tracing::info!(from = ?self.own.phase, to = ?out.phase, v = voltage, v_m = out.v_m, "phase change");
                }
                self.own.v_m = out.v_m;
                self.own.phase = out.phase;
                (out.command, mode, Some(out))
            }
            Err(e) => {
                self.control.step_errors += 1;
                let n = self.control.step_errors;
                log_reject("step", "invalid_input", n, &e.to_string());
                // Never repeat an old command: the straight return is always safe (Theorem 4).
                let ret = self
                    .params
                    .station
                    .straight_return(position, self.params.v_r);
                (ret, CommandMode::FallbackReturn, None)
            }
        };
        self.last_command = command;
        self.last = Some(LastStep {
            stamp: now,
            position,
            voltage,
            out,
            command,
            mode,
        });
        self.publish_command(io, now, command, mode).await;
        if let (Some(p), Some(sim)) = (io.telemetry_pub.as_ref(), self.sim.as_ref()) {
            let t = Telemetry {
                stamp: now.max(0.0),
                position: [sim.body.position.x, sim.body.position.y],
                heading: None,
                voltage: Some(voltage),
                energy: None,
                power: None,
            };
            if let Ok(bytes) = wire::encode_json(&t) {
                if let Err(e) = p.put(bytes).await {
                    tracing::debug!(error = %e, "telemetry put");
                }
            }
        }
        self.account(start, lateness, period);
        Ok(())
    }

    fn account(&mut self, start: Instant, lateness: Duration, period: Duration) {
        let busy = start.elapsed();
        if lateness > period || busy > period {
            let skipped = (lateness.as_secs_f64() / period.as_secs_f64()).floor() as u64;
            self.control.missed_deadlines += skipped.max(1);
        }
    }

    /// The `on_telemetry_loss` command from the last known position: a stop, or the straight
    /// return to `station` at `v_r` (FW1's or FW2's).
    fn telemetry_lost(
        &mut self,
        known: Option<Vec2>,
        station: ChargingStation,
        v_r: f64,
    ) -> (Vec2, CommandMode) {
        self.control.telemetry_lost_ticks += 1;
        if !self.control.telemetry_lost {
            tracing::warn!(policy = ?self.cfg.control.on_telemetry_loss, "telemetry lost");
        }
        self.control.telemetry_lost = true;
        let (command, mode) = match (self.cfg.control.on_telemetry_loss, known) {
            (TelemetryLossPolicy::StraightReturn, Some(p)) => {
                (station.straight_return(p, v_r), CommandMode::FallbackReturn)
            }
            _ => (Vec2::zeros(), CommandMode::Stop),
        };
        self.last_command = command;
        (command, mode)
    }

    async fn publish_command(&mut self, io: &Io, now: f64, u: Vec2, mode: CommandMode) {
        let vw = self.sim.as_ref().and_then(|s| s.body.unicycle_inputs(u));
        self.publish_command_vw(io, now, u, vw, mode).await;
    }

    async fn publish_command_vw(
        &mut self,
        io: &Io,
        now: f64,
        u: Vec2,
        vw: Option<(f64, f64)>,
        mode: CommandMode,
    ) {
        let (v, omega) = match vw {
            Some((v, w)) => (Some(v), Some(w)),
            None => (None, None),
        };
        let c = Command {
            stamp: now.max(0.0),
            u: [u.x, u.y],
            v,
            omega,
            mode,
        };
        match wire::encode_json(&c) {
            Ok(bytes) => {
                if let Err(e) = io.command_pub.put(bytes).await {
                    tracing::warn!(error = %e, "command put failed");
                }
            }
            Err(e) => tracing::warn!(error = %e, "command not encodable"),
        }
    }

    /// The estimate as of now: the last step's state, its `T_a` aged to the publish time.
    fn estimate(&mut self) -> Option<Estimate> {
        let last = self.last.as_ref()?;
        let now = self.clock.now().max(last.stamp);
        let t_a_step = last.out.as_ref().map_or_else(
            || self.params.battery.arrival_time(last.voltage, self.own.v_m),
            |o| o.t_a,
        );
        self.seq += 1;
        let b = self.params.battery;
        Some(Estimate {
            robot: self.cfg.robot.clone(),
            seq: self.seq,
            incarnation: self.incarnation,
            stamp: now.max(0.0),
            position: [last.position.x, last.position.y],
            voltage: last.voltage,
            v_m: self.own.v_m,
            t_a: t_a_step - (now - last.stamp),
            phase: self.own.phase,
            discharge: Discharge {
                v0: b.v0(),
                k_b: b.k_b(),
                k_e: b.k_e(),
                v_lb: self.params.v_lb,
            },
        })
    }

    async fn publish_estimate(&mut self, io: &Io) -> anyhow::Result<()> {
        let Some(e) = self.estimate() else {
            return Ok(());
        };
        if let Err(err) = e.validate() {
            tracing::warn!(error = %err, "own estimate invalid; not sent");
            return Ok(());
        }
        wire::encode_into(&e, &mut self.buf);
        io.estimate_pub
            .put(self.buf.clone())
            .await
            .map_err(|err| anyhow!("estimate put failed: {err}"))?;
        self.gossip.sent += 1;
        Ok(())
    }

    fn status(&self) -> Status {
        let now = self.clock.now();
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
            })
            .collect::<Vec<_>>();
        let mut rejected = self.io_rejected.clone();
        rejected.insert(
            "estimate",
            self.table
                .rejected()
                .map(|(r, n)| (r.as_str(), n))
                .collect(),
        );
        let mut lat: Vec<f64> = self.latencies.iter().copied().collect();
        lat.sort_by(f64::total_cmp);
        let mut gossip = self.gossip.clone();
        gossip.latency_ms_p50 = percentile(&lat, 0.5);
        gossip.latency_ms_p99 = percentile(&lat, 0.99);
        Status {
            schema: 1,
            robot: self.cfg.robot.to_string(),
            fleet: self.cfg.fleet.to_string(),
            incarnation: self.incarnation,
            now,
            uptime_s: self.started.elapsed().as_secs_f64(),
            sim: self.cfg.sim.enabled,
            state: self.last.as_ref().map(|l| StateView {
                stamp: l.stamp,
                position: [l.position.x, l.position.y],
                voltage: l.voltage,
                v_m: self.own.v_m,
                t_a: l.out.as_ref().map_or(f64::NAN, |o| o.t_a),
                eta: l.out.as_ref().map_or(0.0, |o| o.eta),
                phase: self.own.phase,
                command: [l.command.x, l.command.y],
                mode: l.mode,
                charges: self.sim.as_ref().map(|s| s.charges),
            }),
            diagnostics: self
                .last
                .as_ref()
                .and_then(|l| l.out.as_ref())
                .map(|o| o.diagnostics.clone()),
            control: self.control.clone(),
            gossip,
            peers: PeersView {
                in_view: self.table.view_len(now),
                entries,
            },
            rejected,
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
            path: self.path.as_ref().map(PathMode::view),
        }
    }

    async fn publish_status(&mut self, io: &Io) {
        let status = self.status();
        match serde_json::to_vec(&status) {
            Ok(bytes) => {
                if let Err(e) = io.status_pub.put(bytes).await {
                    tracing::debug!(error = %e, "status put failed");
                }
            }
            Err(e) => tracing::warn!(error = %e, "status not encodable"),
        }
    }
}

/// `recv_async` on an optional subscriber; pending forever when absent.
async fn recv_opt(sub: Option<&Subscriber<RingChannelHandler<Sample>>>) -> zenoh::Result<Sample> {
    match sub {
        Some(s) => s.recv_async().await,
        None => std::future::pending().await,
    }
}

/// Parses the `<robot>` of an estimate key (re-exported for tests and tools).
pub fn robot_of_estimate_key(cfg: &AgentConfig, key: &str) -> Option<RobotId> {
    keys::parse_robot_from_estimate_key(&cfg.fleet, key)
}
