//! The daemon: one task owning the [`AgentCore`] (no locks), driven by `tokio::select!` over
//! the inputs, the watchdog, gossip and status timers and the shutdown event. The loop is
//! generic over its [`Port`] and [`Clock`], so that it runs on Zenoh and the wall clock in the
//! process and on channels and tokio's paused clock in tests.

use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use homeward_common::keys;
use homeward_common::limits::PayloadClass;
use homeward_common::wire::{self, Command, Estimate};
use homeward_transport::clock::{Clock, FleetClock};
use homeward_transport::liveliness::{self, Watch};
use homeward_transport::{keys as tkeys, pubsub, Inbox, InboxStats, Shutdown};
use tokio::time::MissedTickBehavior;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::sample::{Locality, Sample};
use zenoh::Session;

use crate::config::{AgentConfig, Mode};
use crate::core::AgentCore;
use crate::status::Status;

/// Capacity of the estimate ring (latest-wins under overload).
const ESTIMATE_RING: usize = 256;
/// Capacity of the telemetry, nominal and path rings.
const IO_RING: usize = 8;
/// Budget for the final estimate, token undeclaration and session close.
const CLOSE_BUDGET: Duration = Duration::from_millis(1200);
/// Forget peers long gone this often.
const PRUNE_PERIOD: Duration = Duration::from_secs(10);

/// One input of the agent.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Telemetry(Vec<u8>),
    Nominal(Vec<u8>),
    Estimate { key: String, bytes: Vec<u8> },
    Liveliness { key: String, up: bool },
    Path(Vec<u8>),
}

/// The agent's view of the outside world.
#[allow(async_fn_in_trait)]
pub trait Port {
    /// The next input; cancel-safe (it is raced against the timers).
    async fn next(&mut self) -> anyhow::Result<Event>;
    /// Publishes a command on `robot/<robot>/command`.
    async fn command(&mut self, c: &Command) -> anyhow::Result<()>;
    /// Publishes an estimate on `agent/<robot>/estimate`.
    async fn estimate(&mut self, e: &Estimate) -> anyhow::Result<()>;
    /// Publishes the status on `agent/<robot>/status`.
    async fn status(&mut self, s: &Status);
    /// What each input's inbox received, refused for size and dropped when full.
    fn inputs(&self) -> Vec<(&'static str, InboxStats)> {
        Vec::new()
    }
}

/// How often the estimator's fit is written to the state directory (and at shutdown).
const STATE_SAVE_PERIOD: Duration = Duration::from_secs(60);

/// The estimator's state file, when the estimator is on and a state directory is set.
pub fn state_file(cfg: &AgentConfig) -> Option<std::path::PathBuf> {
    let dir = cfg.state_dir.as_ref().filter(|_| cfg.estimator.enabled)?;
    Some(dir.join(format!("estimator-{}.json", cfg.robot)))
}

/// Write the fit atomically (a temporary file renamed over the old one); a failure is
/// counted and logged, never fatal: the fit only starts over at the next start.
pub fn save_state(core: &mut AgentCore, path: &std::path::Path) {
    let Some(text) = core.estimator_state() else {
        return;
    };
    let tmp = path.with_extension("json.tmp");
    let written = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, path));
    match written {
        Ok(()) => core.state_file.saved += 1,
        Err(e) => {
            core.state_file.save_errors += 1;
            let n = core.state_file.save_errors;
            if homeward_transport::logging::worth_logging(n) {
                tracing::warn!(path = %path.display(), error = %e, count = n, "cannot save the battery fit");
            }
        }
    }
}

/// Resume the fit from the state file if there is one; a refused file is counted and left
/// for inspection (the fit starts from its prior).
pub fn restore_state(core: &mut AgentCore, path: &std::path::Path) {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return,
        Err(e) => {
            core.state_file.refused += 1;
            tracing::warn!(path = %path.display(), error = %e, "cannot read the battery fit; starting from the prior");
            return;
        }
    };
    match core.restore_estimator(&text) {
        Ok(()) => {
            core.state_file.restored += 1;
            tracing::info!(path = %path.display(), "battery fit restored");
        }
        Err(e) => {
            core.state_file.refused += 1;
            tracing::warn!(path = %path.display(), error = %e, "battery fit refused; starting from the prior");
        }
    }
}

fn interval(period: Duration) -> tokio::time::Interval {
    let mut i = tokio::time::interval(period);
    i.set_missed_tick_behavior(MissedTickBehavior::Skip);
    i
}

fn period(rate_hz: f64) -> Duration {
    Duration::from_secs_f64(1.0 / rate_hz)
}

/// Runs the agent's loop until `shutdown` fires (then returns `Ok`) or an input closes.
pub async fn run_loop<P: Port, C: Clock>(
    core: &mut AgentCore,
    port: &mut P,
    clock: &C,
    shutdown: &mut Shutdown,
) -> anyhow::Result<()> {
    let cfg = core.config().clone();
    let started = Instant::now();
    let watchdog_period = period(cfg.control.rate_hz);
    let mut watchdog = interval(watchdog_period);
    let mut gossip = interval(period(cfg.gossip.rate_hz));
    let mut status = interval(period(cfg.status.rate_hz));
    let mut prune = interval(PRUNE_PERIOD);
    let state = state_file(&cfg);
    let mut save = interval(STATE_SAVE_PERIOD);
    loop {
        tokio::select! {
            biased;
            _ = shutdown.recv() => {
                if let Some(path) = &state {
                    save_state(core, path);
                }
                return Ok(());
            }
            ev = port.next() => {
                let received = Instant::now();
                let now = clock.now();
                match ev? {
                    Event::Telemetry(b) => {
                        if let Some(c) = core.on_telemetry(now, &b) {
                            port.command(&c).await?;
                            core.note_latency(received.elapsed().as_secs_f64() * 1e6);
                        }
                    }
                    Event::Nominal(b) => core.on_nominal(now, &b),
                    Event::Estimate { key, bytes } => core.on_estimate(now, &key, &bytes),
                    Event::Liveliness { key, up } => core.on_liveliness(&key, up),
                    Event::Path(b) => core.on_path(now, &b),
                }
            }
            scheduled = watchdog.tick() => {
                let lateness = scheduled.elapsed();
                core.note_tick_lateness(lateness.as_secs_f64() * 1e3, watchdog_period.as_secs_f64() * 1e3);
                if let Some(c) = core.watchdog(clock.now()) {
                    port.command(&c).await?;
                }
            }
            _ = gossip.tick() => {
                if let Some(e) = core.estimate() {
                    port.estimate(&e).await?;
                }
            }
            _ = status.tick() => {
                for (input, stats) in port.inputs() {
                    core.note_inputs(input, stats);
                }
                port.status(&core.status(clock.now(), started.elapsed().as_secs_f64())).await;
            }
            _ = prune.tick() => core.prune(clock.now()),
            _ = save.tick(), if state.is_some() => {
                if let Some(path) = &state {
                    save_state(core, path);
                }
            }
        }
    }
}

/// The Zenoh side of the agent.
struct ZenohPort {
    estimate_pub: Publisher<'static>,
    status_pub: Publisher<'static>,
    command_pub: Publisher<'static>,
    estimates: Inbox,
    telemetry: Inbox,
    nominal: Inbox,
    path: Option<Inbox>,
    watch: Watch,
    buf: Vec<u8>,
}

async fn publisher(
    session: &Session,
    key: String,
    encoding: Encoding,
    express: bool,
) -> anyhow::Result<Publisher<'static>> {
    Ok(pubsub::publisher(session, key, encoding, express).await?)
}

async fn subscriber(
    session: &Session,
    key: String,
    ring: usize,
    class: PayloadClass,
) -> anyhow::Result<Inbox> {
    Ok(Inbox::declare(session, key, ring, class.max_bytes(), Locality::Remote).await?)
}

/// `recv` on an optional inbox; pending forever when absent.
async fn recv_opt(inbox: Option<&mut Inbox>) -> Option<Sample> {
    match inbox {
        Some(i) => i.recv().await,
        None => std::future::pending().await,
    }
}

fn bytes(s: &Sample) -> Vec<u8> {
    s.payload().to_bytes().into_owned()
}

impl ZenohPort {
    async fn declare(session: &Session, cfg: &AgentConfig) -> anyhow::Result<Self> {
        let (fleet, robot) = (&cfg.fleet, &cfg.robot);
        let json = Encoding::APPLICATION_JSON;
        Ok(Self {
            estimate_pub: publisher(
                session,
                keys::estimate(fleet, robot),
                Encoding::APPLICATION_OCTET_STREAM,
                true,
            )
            .await?,
            status_pub: publisher(
                session,
                keys::agent_status(fleet, robot),
                json.clone(),
                false,
            )
            .await?,
            command_pub: publisher(session, keys::command(fleet, robot), json, true).await?,
            estimates: subscriber(
                session,
                keys::estimates_all(fleet),
                ESTIMATE_RING,
                PayloadClass::Estimate,
            )
            .await?,
            telemetry: subscriber(
                session,
                keys::telemetry(fleet, robot),
                IO_RING,
                PayloadClass::RobotIo,
            )
            .await?,
            nominal: subscriber(
                session,
                keys::nominal(fleet, robot),
                IO_RING,
                PayloadClass::RobotIo,
            )
            .await?,
            path: if cfg.mode == Mode::Path {
                Some(
                    subscriber(
                        session,
                        keys::path(fleet, robot),
                        IO_RING,
                        PayloadClass::Path,
                    )
                    .await?,
                )
            } else {
                None
            },
            watch: Watch::declare(session, keys::alive_agents_all(fleet)).await?,
            buf: Vec::with_capacity(256),
        })
    }
}

impl Port for ZenohPort {
    async fn next(&mut self) -> anyhow::Result<Event> {
        // The nominal before the telemetry: a robot stack sends its nominal first, so that the
        // step its telemetry triggers uses the freshest one.
        tokio::select! {
            biased;
            s = self.nominal.recv() => {
                Ok(Event::Nominal(bytes(&s.ok_or_else(|| anyhow!("nominal subscriber closed"))?)))
            }
            s = self.telemetry.recv() => {
                Ok(Event::Telemetry(bytes(&s.ok_or_else(|| anyhow!("telemetry subscriber closed"))?)))
            }
            s = self.estimates.recv() => {
                let s = s.ok_or_else(|| anyhow!("estimate subscriber closed"))?;
                Ok(Event::Estimate { key: s.key_expr().as_str().to_owned(), bytes: bytes(&s) })
            }
            ev = self.watch.recv() => {
                let ev = ev.ok_or_else(|| anyhow!("liveliness watch closed"))?;
                Ok(Event::Liveliness { key: ev.key, up: ev.up })
            }
            s = recv_opt(self.path.as_mut()) => {
                Ok(Event::Path(bytes(&s.ok_or_else(|| anyhow!("path subscriber closed"))?)))
            }
        }
    }

    fn inputs(&self) -> Vec<(&'static str, InboxStats)> {
        let mut v = vec![
            ("estimate", self.estimates.stats()),
            ("telemetry", self.telemetry.stats()),
            ("nominal", self.nominal.stats()),
        ];
        if let Some(p) = &self.path {
            v.push(("path", p.stats()));
        }
        // Token changes the watch could not queue (a flood of tokens).
        v.push((
            "liveliness",
            InboxStats {
                dropped_full: self.watch.dropped(),
                ..InboxStats::default()
            },
        ));
        v
    }

    async fn command(&mut self, c: &Command) -> anyhow::Result<()> {
        match wire::encode_json(c) {
            Ok(bytes) => {
                if let Err(e) = self.command_pub.put(bytes).await {
                    tracing::warn!(error = %e, "command put failed");
                }
            }
            Err(e) => tracing::error!(error = %e, "command not encodable; not sent"),
        }
        Ok(())
    }

    async fn estimate(&mut self, e: &Estimate) -> anyhow::Result<()> {
        wire::encode_into(e, &mut self.buf);
        self.estimate_pub
            .put(self.buf.clone())
            .await
            .map_err(|err| anyhow!("estimate put failed: {err}"))
    }

    async fn status(&mut self, s: &Status) {
        match serde_json::to_vec(s) {
            Ok(bytes) => {
                if let Err(e) = self.status_pub.put(bytes).await {
                    tracing::debug!(error = %e, "status put failed");
                }
            }
            Err(e) => tracing::warn!(error = %e, "status not encodable"),
        }
    }
}

/// Logs an error if another process already holds this robot's liveliness token.
async fn check_duplicate_id(session: &Session, alive_key: &str) -> anyhow::Result<()> {
    match session
        .liveliness()
        .get(tkeys::concrete(alive_key.to_owned())?)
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
                tracing::error!(key = alive_key, "another process already holds the liveliness token of this robot id: duplicate robot id");
            }
        }
        Err(e) => tracing::warn!(error = %e, "liveliness snapshot failed"),
    }
    Ok(())
}

/// Runs the agent on `session` until `shutdown` fires (then exits cleanly) or a runtime failure.
pub async fn run(cfg: AgentConfig, session: Session, mut shutdown: Shutdown) -> anyhow::Result<()> {
    let incarnation: u64 = rand::random();
    let mut core = AgentCore::new(&cfg, incarnation).context("building the agent")?;
    if let Some(path) = state_file(&cfg) {
        restore_state(&mut core, &path);
    }
    let alive_key = keys::alive_agent(&cfg.fleet, &cfg.robot);
    check_duplicate_id(&session, &alive_key).await?;
    let mut port = ZenohPort::declare(&session, &cfg).await?;
    let token = liveliness::declare_token(&session, alive_key).await?;
    if let Some(p) = core.path() {
        let st = p.stability();
        tracing::info!(
            e_nom = p.params().settings.e_nom,
            v_r = st.v_r,
            v_star = st.v_star,
            u_max = st.u_max,
            disturbance_margin = st.disturbance_margin,
            per_metre = st.per_metre,
            "path mode (FW2): Lemma 12 holds; no arrival gossip"
        );
    }
    let resolved = core.config();
    tracing::info!(
        fleet = %resolved.fleet, robot = %resolved.robot, incarnation, mode = ?resolved.mode,
        speedup = resolved.clock.speedup, v_m = resolved.model.initial_v_m,
        "agent running: waiting for robot/{}/telemetry", resolved.robot
    );
    if cfg.members().is_none() {
        tracing::warn!("no fleet members configured (peers.members or [access]): estimates of any robot id are accepted, up to peers.max_robots");
    }
    let clock = FleetClock::new(cfg.clock);
    let result = run_loop(&mut core, &mut port, &clock, &mut shutdown).await;

    // Lifecycle: final estimate, token gone, session closed — within the budget.
    let close = async {
        if let Some(e) = core.estimate() {
            if let Err(err) = port.estimate(&e).await {
                tracing::warn!(error = %err, "final estimate not sent");
            }
        }
        if let Err(e) = token.undeclare().await {
            tracing::warn!(error = %e, "undeclaring the liveliness token");
        }
        drop(port);
        if let Err(e) = session.close().await {
            tracing::warn!(error = %e, "closing the session");
        }
    };
    if tokio::time::timeout(CLOSE_BUDGET, close).await.is_err() {
        tracing::warn!("shutdown budget exceeded; exiting without a clean close");
    }
    tracing::info!("agent stopped");
    result
}
