//! The operators' dashboard and the run recorder, both read-only observers inside the
//! station service.
//!
//! The service hands its own status and every logged event to the dashboard task through a
//! bounded channel it never waits on ([`FeedSender`]); the task also subscribes to the agents'
//! statuses (and, when recording, their estimates), keeps the [`board::Board`], and
//! broadcasts one [`board::Frame`] per station status to the page's event streams
//! ([`http`]). Nothing here can hold up the station's loop or its durable log.

pub mod board;
#[cfg(test)]
mod board_tests;
pub mod feed;
pub mod http;
pub mod record;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use std::time::Duration;

use anyhow::Context as _;
use homeward_common::ids::FleetId;
use homeward_transport::{ConfigError, Shutdown};
use serde::{Deserialize, Serialize};
use tokio::sync::{mpsc, Semaphore};
use tokio::task::JoinHandle;
use zenoh::Session;

use self::board::{Board, BoardConfig};
use self::feed::{Inputs, Shared};
use self::record::{Recorder, RecordingStatus};
use crate::eventlog::LogRecord;
use crate::service::config::StationConfig;
use crate::service::status::StationStatus;

/// `[dashboard]` of the station's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DashboardSettings {
    /// `IP:PORT` the dashboard's page and API are served on; unset (default): no dashboard.
    /// Flag `--http`.
    pub listen: Option<String>,
    /// Access token the page and API require (`?token=` or `Authorization: Bearer`); at least
    /// 16 characters. Required when `listen` is not a loopback address. Default none. Prefer
    /// the environment (`HOMEWARD_DASHBOARD__TOKEN`) to a file or flag.
    pub token: Option<String>,
    /// MCAP file to record every estimate, status and event to; unset (default): none.
    /// Truncated at start. Flag `--record`.
    pub record: Option<PathBuf>,
    /// `V`/`V_m` samples kept per robot for the plots (one per station status); in
    /// [1, 100000]. Default 300.
    pub history_points: usize,
    /// Wall s after which a robot whose agent status stopped is shown stale; > 0. Default 3.
    pub stale_after_s: f64,
    /// V, a margin `V − V_lb` below this on a mission is an alarm; ≥ 0. Default 0.05.
    pub low_margin_v: f64,
    /// Event streams served at once (more are refused, 503); ≥ 1. Default 32.
    pub max_clients: usize,
}

impl Default for DashboardSettings {
    fn default() -> Self {
        Self {
            listen: None,
            token: None,
            record: None,
            history_points: 300,
            stale_after_s: 3.0,
            low_margin_v: 0.05,
            max_clients: 32,
        }
    }
}

/// The shortest token accepted.
pub const MIN_TOKEN_LEN: usize = 16;

impl DashboardSettings {
    /// Checks every field (names them as `dashboard.<field>`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad =
            |field: &str, why: String| ConfigError::invalid(format!("dashboard.{field}"), why);
        if let Some(t) = &self.token {
            if t.chars().count() < MIN_TOKEN_LEN || t.chars().any(|c| c.is_control() || c == ' ') {
                return Err(bad(
                    "token",
                    format!("must be at least {MIN_TOKEN_LEN} characters without spaces"),
                ));
            }
        }
        if let Some(addr) = self.listen_addr()? {
            if !addr.ip().is_loopback() && self.token.is_none() {
                return Err(bad(
                    "listen",
                    format!("{addr} is reachable beyond this host: set dashboard.token (HOMEWARD_DASHBOARD__TOKEN) to serve it there"),
                ));
            }
        }
        if !(1..=100_000).contains(&self.history_points) {
            return Err(bad(
                "history_points",
                format!("must be in [1, 100000], got {}", self.history_points),
            ));
        }
        if !(self.stale_after_s.is_finite() && self.stale_after_s > 0.0) {
            return Err(bad(
                "stale_after_s",
                format!("must be finite and > 0 s, got {}", self.stale_after_s),
            ));
        }
        if !(self.low_margin_v.is_finite() && self.low_margin_v >= 0.0) {
            return Err(bad(
                "low_margin_v",
                format!("must be finite and >= 0 V, got {}", self.low_margin_v),
            ));
        }
        if self.max_clients == 0 {
            return Err(bad("max_clients", "must be at least 1".into()));
        }
        Ok(())
    }

    /// The parsed `listen` address.
    pub fn listen_addr(&self) -> Result<Option<SocketAddr>, ConfigError> {
        self.listen
            .as_deref()
            .map(|s| {
                s.parse::<SocketAddr>().map_err(|e| {
                    ConfigError::invalid("dashboard.listen", format!("`{s}` is not IP:PORT ({e})"))
                })
            })
            .transpose()
    }

    /// The dashboard or the recorder is on.
    pub fn enabled(&self) -> bool {
        self.listen.is_some() || self.record.is_some()
    }
}

/// What the service hands the dashboard task.
#[derive(Debug, Clone)]
pub enum FeedItem {
    Status(Box<StationStatus>),
    Event(LogRecord),
}

/// Items the channel holds before the service's sends are dropped (counted).
pub const FEED_QUEUE: usize = 1024;

/// The service's end of the feed: never waits; a full queue drops the item, counted.
#[derive(Debug, Clone)]
pub struct FeedSender {
    tx: mpsc::Sender<FeedItem>,
    dropped: Arc<AtomicU64>,
}

impl FeedSender {
    /// A feed and the task's end of it.
    pub fn channel() -> (Self, mpsc::Receiver<FeedItem>, Arc<AtomicU64>) {
        let (tx, rx) = mpsc::channel(FEED_QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        (
            Self {
                tx,
                dropped: dropped.clone(),
            },
            rx,
            dropped,
        )
    }

    pub fn send(&self, item: FeedItem) {
        if self.tx.try_send(item).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A board that starts from the last events of the durable log.
pub fn restored_board(
    settings: &DashboardSettings,
    fleet: &FleetId,
    max_robots: usize,
    records: &[LogRecord],
) -> Board {
    let mut board = Board::new(board_config(settings, max_robots), fleet.as_str());
    let skip = records.len().saturating_sub(TIMELINE_LEN);
    for r in &records[skip..] {
        board.on_event(r);
    }
    board
}

/// Past intervals and separations a board keeps.
const TIMELINE_LEN: usize = 200;

fn board_config(s: &DashboardSettings, max_robots: usize) -> BoardConfig {
    BoardConfig {
        history_points: s.history_points,
        timeline_len: TIMELINE_LEN,
        stale_after_s: s.stale_after_s,
        low_margin_v: s.low_margin_v,
        max_agents: max_robots,
    }
}

/// The running dashboard task and page server.
pub struct Running {
    /// The service's end of the feed.
    pub feed: FeedSender,
    feed_task: JoinHandle<anyhow::Result<Option<RecordingStatus>>>,
    http_task: Option<JoinHandle<std::io::Result<()>>>,
}

/// How long stopping waits for the tasks (a page's stream, the recording's summary).
const STOP_WAIT: Duration = Duration::from_secs(5);

impl Running {
    /// Ends the feed (after the service's last item), closes the recording and the server.
    pub async fn stop(self) {
        drop(self.feed);
        match tokio::time::timeout(STOP_WAIT, self.feed_task).await {
            Ok(Ok(Ok(Some(rec)))) => tracing::info!(
                path = %rec.path,
                messages = rec.messages.values().sum::<u64>(),
                topics = rec.messages.len(),
                dropped = rec.dropped,
                error = rec.error.as_deref().unwrap_or(""),
                "recording closed"
            ),
            Ok(Ok(Ok(None))) => {}
            Ok(Ok(Err(e))) => tracing::warn!("dashboard task failed: {e:#}"),
            Ok(Err(e)) => tracing::warn!("dashboard task panicked: {e}"),
            Err(_) => tracing::warn!("the dashboard task did not stop in time"),
        }
        if let Some(t) = self.http_task {
            match tokio::time::timeout(STOP_WAIT, t).await {
                Ok(Ok(Ok(()))) => {}
                Ok(Ok(Err(e))) => tracing::warn!("dashboard server failed: {e}"),
                Ok(Err(e)) => tracing::warn!("dashboard server panicked: {e}"),
                Err(_) => tracing::warn!("the dashboard server did not stop in time"),
            }
        }
    }
}

/// Starts the recorder, the dashboard task and (with `listen`) the page server. Opening the
/// recording or binding the address are start-up errors.
pub async fn start(
    cfg: &StationConfig,
    board: Board,
    session: &Session,
    capacity_key: &str,
    shutdown: Shutdown,
) -> anyhow::Result<Running> {
    let d = &cfg.dashboard;
    let core = cfg.core()?;
    // A topic per robot and kind, and the station's two.
    let max_channels = 2 * cfg.max_robots + 2;
    let recorder = match &d.record {
        Some(p) => Some(Recorder::create(p, max_channels).context("starting the recording")?),
        None => None,
    };
    if let Some(p) = &d.record {
        tracing::info!(path = %p.display(), "recording estimates, statuses and events (MCAP)");
    }
    let listener = match d.listen_addr()? {
        Some(addr) => Some(
            tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("binding the dashboard on {addr} (dashboard.listen)"))?,
        ),
        None => None,
    };
    let (feed, rx, dropped) = FeedSender::channel();
    let shared = Arc::new(Shared::new(board, dropped));
    let inputs = Inputs {
        fleet: core.fleet.clone(),
        station: core.station.clone(),
        feed: rx,
        recorder,
    };
    let feed_task = tokio::spawn(feed::run(session.clone(), shared.clone(), inputs));
    let http_task = match listener {
        Some(l) => {
            let addr = l.local_addr().context("the dashboard's bound address")?;
            if addr.ip().is_loopback() {
                tracing::info!(url = %format!("http://{addr}/"), "dashboard up (loopback only)");
            } else {
                tracing::warn!(url = %format!("http://{addr}/?token=…"), "dashboard up beyond loopback: every request needs the token; put TLS in front of it on an untrusted network");
            }
            let app = http::App {
                shared,
                session: session.clone(),
                capacity_key: capacity_key.to_owned(),
                token: d.token.as_deref().map(Arc::from),
                streams: Arc::new(Semaphore::new(d.max_clients)),
                shutdown: shutdown.clone(),
            };
            Some(tokio::spawn(http::serve(l, app, shutdown)))
        }
        None => None,
    };
    Ok(Running {
        feed,
        feed_task,
        http_task,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(e: ConfigError) -> String {
        match e {
            ConfigError::Invalid { field, .. } => field,
            other => panic!("not a field error: {other}"),
        }
    }

    #[test]
    fn beyond_loopback_needs_a_token() {
        let mut s = DashboardSettings {
            listen: Some("0.0.0.0:8080".into()),
            ..DashboardSettings::default()
        };
        assert_eq!(
            field(s.validate().expect_err("no token")),
            "dashboard.listen"
        );
        s.token = Some("short".into());
        assert_eq!(field(s.validate().expect_err("short")), "dashboard.token");
        s.token = Some("a-token-of-24-characters".into());
        s.validate().expect("a token beyond loopback");
        s.listen = Some("127.0.0.1:8080".into());
        s.token = None;
        s.validate().expect("loopback without a token");
        s.listen = Some("localhost:80".into());
        assert_eq!(field(s.validate().expect_err("name")), "dashboard.listen");
    }
}
