//! `homeward-station run`: the charging-station service.
//!
//! One task owns the [`StationCore`] and the [`EventLog`]; Zenoh delivers estimates (ring
//! channel: latest samples win under overload), liveliness changes (FIFO), and capacity
//! queries (FIFO) to it, and a timer drives the status feed. Every occupancy event is appended
//! to the log and fsync'ed *before* it is published on the events feed; an event that cannot
//! be logged yet (a full disk) is held, in order, and retried every status tick
//! ([`journal::Journal`]): published late, never unlogged.

pub mod capacity;
pub mod config;
pub mod core;
pub mod journal;
pub mod selector;
pub mod status;

use std::time::Duration;

use anyhow::Context as _;
use homeward_common::ids::{FleetId, StationId};
use homeward_common::keys;
use homeward_common::limits::PayloadClass;
use homeward_common::occupancy::OccupancyEvent;
use homeward_transport::logging::worth_logging;
use homeward_transport::{liveliness, session, FleetClock, Inbox, Shutdown};
use zenoh::bytes::Encoding;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};
use zenoh::sample::Locality;
use zenoh::Session;

use self::config::StationConfig;
use self::core::{FeasibilityChange, StationCore};
use self::journal::Journal;
use crate::dashboard::board::Board;
use crate::dashboard::{FeedItem, FeedSender};
use crate::eventlog::{quarantine_path, EventLog, Opened};

/// Capacity of the estimate ring channel (samples).
const ESTIMATE_RING: usize = 1024;

/// The station's Zenoh endpoints, declared once at start.
struct Endpoints {
    status_key: String,
    capacity_key: String,
    status_pub: Publisher<'static>,
    events_pub: Publisher<'static>,
    estimates: Inbox,
    members: liveliness::Watch,
    queryable: Queryable<FifoChannelHandler<Query>>,
    _token: LivelinessToken,
}

impl Endpoints {
    async fn declare(
        session: &Session,
        fleet: &FleetId,
        station: &StationId,
    ) -> anyhow::Result<Self> {
        let status_key = keys::station_status(fleet, station);
        let events_key = keys::station_events(fleet, station);
        let capacity_key = keys::station_capacity(fleet, station);
        // `anyhow!` of zenoh's boxed error keeps it as the source, under our context.
        let declare = |what: &'static str, key: &str, e: zenoh::Error| {
            anyhow::anyhow!(e).context(format!("declaring the {what} on `{key}` failed"))
        };
        let status_pub = session
            .declare_publisher(homeward_transport::keys::concrete(status_key.clone())?)
            .encoding(Encoding::APPLICATION_JSON)
            .await
            .map_err(|e| declare("status publisher", &status_key, e))?;
        let events_pub = session
            .declare_publisher(homeward_transport::keys::concrete(events_key.clone())?)
            .encoding(Encoding::APPLICATION_JSON)
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| declare("events publisher", &events_key, e))?;
        let estimates = Inbox::declare(
            session,
            keys::estimates_all(fleet),
            ESTIMATE_RING,
            PayloadClass::Estimate.max_bytes(),
            Locality::Any,
        )
        .await?;
        let members = liveliness::Watch::declare(session, keys::alive_agents_all(fleet)).await?;
        let queryable = session
            .declare_queryable(homeward_transport::keys::concrete(capacity_key.clone())?)
            .await
            .map_err(|e| declare("capacity queryable", &capacity_key, e))?;
        let _token =
            liveliness::declare_token(session, keys::alive_station(fleet, station)).await?;
        Ok(Self {
            status_key,
            capacity_key,
            status_pub,
            events_pub,
            estimates,
            members,
            queryable,
            _token,
        })
    }
}

/// Opens the durable log and replays it into `core`; the dashboard's board, restored from
/// the same records, if the dashboard is on.
fn open_log(
    cfg: &StationConfig,
    core: &mut StationCore,
    now: f64,
    fleet: &FleetId,
    station: &StationId,
) -> anyhow::Result<(Journal, Option<Board>)> {
    let log_path = cfg.log_file();
    let (log, opened) =
        EventLog::open(&log_path, station.as_str()).context("opening the durable event log")?;
    report_opened(&log_path, &opened);
    let mismatches = core.restore(now, &opened.recovered.records);
    if mismatches > 0 {
        tracing::warn!(
            mismatches,
            "replaying the event log did not reproduce every event (configuration changed?)"
        );
    }
    let journal = Journal::new(log, &opened);
    let board = cfg.dashboard.enabled().then(|| {
        crate::dashboard::restored_board(
            &cfg.dashboard,
            fleet,
            cfg.max_robots,
            &opened.recovered.records,
        )
    });
    Ok((journal, board))
}

/// Runs the service until `shutdown` fires. Errors are setup or runtime failures (exit 1).
pub async fn run(cfg: StationConfig, mut shutdown: Shutdown) -> anyhow::Result<()> {
    let clock = FleetClock::new(cfg.clock);
    let core_cfg = cfg.core()?;
    let (fleet, station) = (core_cfg.fleet.clone(), core_cfg.station.clone());
    let mut core = StationCore::new(core_cfg);
    let (mut journal, board) = open_log(&cfg, &mut core, clock.now(), &fleet, &station)?;

    if cfg.member_set().is_none() {
        tracing::warn!("no fleet members configured (members or [access]): estimates of any robot id are accepted, up to max_robots");
    }
    let session = session::open(&cfg.session_settings()?).await?;
    let mut io = Endpoints::declare(&session, &fleet, &station).await?;
    let dashboard = match board {
        Some(board) => Some(
            crate::dashboard::start(&cfg, board, &session, &io.capacity_key, shutdown.clone())
                .await?,
        ),
        None => None,
    };
    let feed = dashboard.as_ref().map(|d| d.feed.clone());
    // Robots need the lease and a gossip period or two to be heard again.
    let window = cfg.reconnect_window();
    core.hold_departures_until(clock.now() + window);
    tracing::info!(
        fleet = fleet.as_str(),
        station = station.as_str(),
        status = %io.status_key,
        reconnect_window_s = window,
        "station up"
    );

    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.status_rate_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut events: Vec<OccupancyEvent> = Vec::new();
    let result: anyhow::Result<()> = loop {
        events.clear();
        tokio::select! {
            _ = shutdown.recv() => break Ok(()),
            sample = io.estimates.recv() => {
                let Some(sample) = sample else { break Err(anyhow::anyhow!("estimate subscriber closed")) };
                let payload = sample.payload().to_bytes();
                if let Err(r) = core.on_estimate(clock.now(), sample.key_expr().as_str(), &payload, &mut events) {
                    tracing::debug!(reason = r.reason(), "estimate rejected: {r}");
                }
            }
            change = io.members.recv() => {
                let Some(change) = change else { break Err(anyhow::anyhow!("liveliness watch closed")) };
                on_liveliness(&mut core, clock.now(), &fleet, &change, &mut events);
            }
            query = io.queryable.recv_async() => {
                let Ok(query) = query else { break Err(anyhow::anyhow!("capacity queryable closed")) };
                answer(&mut core, clock.now(), &io.capacity_key, &query).await;
            }
            _ = tick.tick() => {
                on_tick(&mut core, clock.now(), &mut journal, &io, &mut events, feed.as_ref()).await;
            }
        }
        if !events.is_empty() {
            publish_events(
                &mut core,
                &mut journal,
                &io.events_pub,
                &mut events,
                feed.as_ref(),
            )
            .await;
        }
    };
    tracing::info!("station shutting down");
    drop(feed);
    if let Some(d) = dashboard {
        d.stop().await;
    }
    close(session).await;
    result
}

/// An agent's liveliness token appeared or vanished.
fn on_liveliness(
    core: &mut StationCore,
    now: f64,
    fleet: &FleetId,
    change: &liveliness::MembershipEvent,
    events: &mut Vec<OccupancyEvent>,
) {
    match keys::parse_robot_from_alive_key(fleet, &change.key) {
        Some(robot) => {
            let changes = core.on_liveliness(now, &robot, change.up, events);
            if worth_logging(changes) {
                tracing::info!(
                    robot = robot.as_str(),
                    up = change.up,
                    changes,
                    "agent liveliness"
                );
            }
        }
        None => tracing::debug!(key = %change.key, "ignoring liveliness key"),
    }
}

/// The status tick: the core's timers, the events they make, and the status.
async fn on_tick(
    core: &mut StationCore,
    now: f64,
    journal: &mut Journal,
    io: &Endpoints,
    events: &mut Vec<OccupancyEvent>,
    feed: Option<&FeedSender>,
) {
    core.counters_mut().estimate_inbox = io.estimates.stats();
    core.tick(now, events);
    publish_events(core, journal, &io.events_pub, events, feed).await;
    let (st, change) = core.status(now, journal.status());
    match change {
        Some(FeasibilityChange::BecameInfeasible(alarms)) => tracing::warn!(
            alarms = ?alarms,
            "INFEASIBLE: the configured delta_t cannot be kept by the fleet the station sees"
        ),
        Some(FeasibilityChange::BecameFeasible) => {
            tracing::info!("the configured delta_t is feasible again");
        }
        None => {}
    }
    match serde_json::to_vec(&st) {
        Ok(bytes) => {
            if let Err(e) = io.status_pub.put(bytes).await {
                core.counters_mut().publish_errors += 1;
                tracing::warn!("status put failed: {e}");
            }
        }
        Err(e) => tracing::error!("status does not serialise: {e}"),
    }
    if let Some(f) = feed {
        f.send(FeedItem::Status(Box::new(st)));
    }
}

/// Says what opening the log found (WARN for anything lost or refused).
fn report_opened(path: &std::path::Path, opened: &Opened) {
    let r = &opened.recovered;
    for finding in &r.findings {
        tracing::warn!(path = %path.display(), "event log: {finding}");
    }
    if let Some(m) = &opened.moved {
        tracing::warn!(
            quarantine = %quarantine_path(path).display(),
            records = m.records,
            after_seq = m.after_seq,
            "event log: bad tail moved to the quarantine file; its sequence numbers are spent"
        );
    }
    tracing::info!(
        path = %path.display(),
        restored = r.records.len(),
        lost_records = r.lost_records(),
        "event log open"
    );
}

/// Queues `events` (drained) behind any held ones, then logs (fsync) and publishes, in order,
/// every event the disk takes.
async fn publish_events(
    core: &mut StationCore,
    journal: &mut Journal,
    publisher: &zenoh::pubsub::Publisher<'_>,
    events: &mut Vec<OccupancyEvent>,
    feed: Option<&FeedSender>,
) {
    journal.push(events.drain(..));
    for (record, line) in journal.flush() {
        tracing::info!(seq = record.seq, event = ?record.event, "station event");
        if let Some(f) = feed {
            f.send(FeedItem::Event(record.clone()));
        }
        match publisher.put(line.trim_end().to_owned()).await {
            Ok(()) => core.counters_mut().events_published += 1,
            Err(e) => {
                core.counters_mut().publish_errors += 1;
                tracing::warn!(seq = record.seq, "event put failed: {e}");
            }
        }
    }
}

/// The longest selector a refusal quotes back (the whole one is the sender's to know).
const QUOTED_SELECTOR: usize = 120;

/// Answers one capacity query on the concrete capacity key. A selector longer than its class
/// allows is refused unparsed; refusals are logged rate-limited (the sender controls them).
async fn answer(core: &mut StationCore, now: f64, key: &str, query: &Query) {
    let params = query.parameters().as_str();
    let max = PayloadClass::CapacityQuery.max_bytes();
    let reply = if params.len() > max {
        Err(format!("selector of {} bytes, at most {max}", params.len()))
    } else {
        selector::parse(params)
            .map_err(|e| e.to_string())
            .and_then(|w| core.capacity(now, &w).map_err(|e| e.to_string()))
            .and_then(|r| serde_json::to_vec(&r).map_err(|e| e.to_string()))
    };
    let sent = match reply {
        Ok(bytes) => {
            core.counters_mut().queries += 1;
            query
                .reply(key, bytes)
                .encoding(Encoding::APPLICATION_JSON)
                .await
        }
        Err(message) => {
            let counters = core.counters_mut();
            counters.query_errors += 1;
            let quoted: String = params.chars().take(QUOTED_SELECTOR).collect();
            if worth_logging(counters.query_errors) {
                tracing::info!(
                    selector = %quoted,
                    refused = counters.query_errors,
                    "capacity query refused: {message}"
                );
            }
            let refusal = status::CapacityRefusal {
                error: message,
                selector: quoted,
            };
            // Two strings: serialising cannot fail.
            let body = serde_json::to_vec(&refusal).unwrap_or_default();
            query
                .reply_err(body)
                .encoding(Encoding::APPLICATION_JSON)
                .await
        }
    };
    if let Err(e) = sent {
        tracing::warn!("capacity reply failed: {e}");
    }
}

async fn close(session: Session) {
    match tokio::time::timeout(Duration::from_secs(5), session.close()).await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => tracing::warn!("closing the zenoh session: {e}"),
        Err(_) => tracing::warn!("closing the zenoh session timed out"),
    }
}
