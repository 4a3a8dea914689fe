//! The dashboard task: the service's feed and the agents' statuses (and estimates, when
//! recording) in; the [`Board`] updated, one frame per station status broadcast to the page's
//! streams, and everything recorded.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use homeward_common::ids::{FleetId, StationId};
use homeward_common::keys;
use homeward_common::limits::PayloadClass;
use homeward_common::peers::Reject;
use homeward_common::wire;
use homeward_transport::logging::worth_logging;
use homeward_transport::{clock::wall_unix_now, Inbox};
use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, mpsc};
use zenoh::sample::Locality;
use zenoh::Session;

use super::board::Board;
use super::record::{Kind, Recorder, RecordingStatus};
use super::FeedItem;

/// Agent statuses and estimates queued before the oldest are pushed out (counted).
const INBOX_RING: usize = 1024;
/// Messages the page streams may fall behind by before a client skips ahead (counted).
pub const STREAM_BACKLOG: usize = 64;

/// A message to every open event stream: the SSE event name and its JSON.
#[derive(Debug, Clone)]
pub struct StreamMessage {
    pub event: &'static str,
    pub data: Arc<str>,
}

/// The dashboard's own counters (in every frame's `dashboard`).
#[derive(Debug, Default)]
pub struct Counters {
    pub agent_statuses: AtomicU64,
    pub feed_dropped: Arc<AtomicU64>,
    pub streams_open: AtomicU64,
    pub streams_refused: AtomicU64,
    pub stream_skipped: AtomicU64,
    pub stream_bytes: AtomicU64,
    pub unauthorised: AtomicU64,
    pub what_ifs: AtomicU64,
    pub what_if_errors: AtomicU64,
    /// Agent statuses and estimates refused, by reason.
    pub refused: Mutex<BTreeMap<String, u64>>,
}

/// The counters as JSON.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct CountersView {
    pub agent_statuses: u64,
    pub feed_dropped: u64,
    pub streams_open: u64,
    pub streams_refused: u64,
    pub stream_skipped: u64,
    /// Bytes of frames and events sent to the streams since start.
    pub stream_bytes: u64,
    pub unauthorised: u64,
    pub what_ifs: u64,
    pub what_if_errors: u64,
    pub refused: BTreeMap<String, u64>,
}

impl Counters {
    pub fn view(&self) -> CountersView {
        let n = |c: &AtomicU64| c.load(Ordering::Relaxed);
        CountersView {
            agent_statuses: n(&self.agent_statuses),
            feed_dropped: n(&self.feed_dropped),
            streams_open: n(&self.streams_open),
            streams_refused: n(&self.streams_refused),
            stream_skipped: n(&self.stream_skipped),
            stream_bytes: n(&self.stream_bytes),
            unauthorised: n(&self.unauthorised),
            what_ifs: n(&self.what_ifs),
            what_if_errors: n(&self.what_if_errors),
            refused: self.refused.lock().map(|m| m.clone()).unwrap_or_default(),
        }
    }

    pub fn refuse(&self, reason: &str) -> u64 {
        let mut m = self.refused.lock().unwrap_or_else(|p| p.into_inner());
        let n = m.entry(reason.to_owned()).or_default();
        *n += 1;
        *n
    }
}

/// What the task and the HTTP handlers share.
#[derive(Debug)]
pub struct Shared {
    pub board: Mutex<Board>,
    pub stream: broadcast::Sender<StreamMessage>,
    pub counters: Counters,
    pub recording: Mutex<Option<RecordingStatus>>,
}

impl Shared {
    pub fn new(board: Board, feed_dropped: Arc<AtomicU64>) -> Self {
        Self {
            board: Mutex::new(board),
            stream: broadcast::channel(STREAM_BACKLOG).0,
            counters: Counters {
                feed_dropped,
                ..Counters::default()
            },
            recording: Mutex::new(None),
        }
    }

    /// The board, even after a panic elsewhere (it holds plain data).
    pub fn board(&self) -> std::sync::MutexGuard<'_, Board> {
        self.board.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn broadcast(&self, event: &'static str, json: String) {
        // No receiver: no page open; nothing to do.
        let _ = self.stream.send(StreamMessage {
            event,
            data: json.into(),
        });
    }
}

/// A frame as the page receives it: the board's and the dashboard's own figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameMessage {
    #[serde(flatten)]
    pub frame: super::board::Frame,
    pub dashboard: CountersView,
    pub recording: Option<RecordingStatus>,
}

/// `/api/snapshot`: the current frame and the history behind it, for a page that just opened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotMessage {
    pub frame: FrameMessage,
    pub history: BTreeMap<String, Vec<super::board::Sample>>,
    pub intervals: Vec<super::board::Interval>,
}

/// The task's inputs.
pub struct Inputs {
    pub fleet: FleetId,
    pub station: StationId,
    pub feed: mpsc::Receiver<FeedItem>,
    pub recorder: Option<Recorder>,
}

/// Runs until the service drops its end of the feed (after its last status and event);
/// returns how the recording went.
pub async fn run(
    session: Session,
    shared: Arc<Shared>,
    mut inputs: Inputs,
) -> anyhow::Result<Option<RecordingStatus>> {
    let fleet = inputs.fleet.clone();
    let mut statuses = Inbox::declare(
        &session,
        keys::agent_status_all(&fleet),
        INBOX_RING,
        PayloadClass::Status.max_bytes(),
        Locality::Any,
    )
    .await?;
    let mut estimates = match inputs.recorder {
        Some(_) => Some(
            Inbox::declare(
                &session,
                keys::estimates_all(&fleet),
                INBOX_RING,
                PayloadClass::Estimate.max_bytes(),
                Locality::Any,
            )
            .await?,
        ),
        None => None,
    };
    let station_status_topic = format!("/station/{}/status", inputs.station);
    let station_events_topic = format!("/station/{}/events", inputs.station);
    loop {
        tokio::select! {
            item = inputs.feed.recv() => {
                let Some(item) = item else { break };
                let wall = wall_unix_now();
                match item {
                    FeedItem::Status(st) => {
                        if let Some(r) = inputs.recorder.as_mut() {
                            if let Ok(json) = serde_json::to_vec(&*st) {
                                r.write(Kind::StationStatus, &station_status_topic, &json, wall, st.stamp);
                            }
                        }
                        shared.board().on_station_status(*st);
                        publish_frame(&shared, inputs.recorder.as_ref(), wall);
                    }
                    FeedItem::Event(record) => {
                        let json = serde_json::to_string(&record).unwrap_or_default();
                        if let Some(r) = inputs.recorder.as_mut() {
                            r.write(Kind::Event, &station_events_topic, json.as_bytes(), wall, record.event.t());
                        }
                        shared.board().on_event(&record);
                        shared.broadcast("event", json);
                    }
                }
            }
            sample = statuses.recv() => {
                let Some(sample) = sample else { break };
                on_agent_status(&fleet, &shared, inputs.recorder.as_mut(), &sample);
            }
            sample = next(&mut estimates) => {
                let Some(sample) = sample else { break };
                if let Some(r) = inputs.recorder.as_mut() {
                    on_estimate(&fleet, &shared, r, &sample);
                }
            }
        }
    }
    Ok(inputs.recorder.map(Recorder::finish))
}

async fn next(inbox: &mut Option<Inbox>) -> Option<zenoh::sample::Sample> {
    match inbox {
        Some(i) => i.recv().await,
        None => std::future::pending().await,
    }
}

fn publish_frame(shared: &Shared, recorder: Option<&Recorder>, wall: f64) {
    let recording = recorder.map(|r| r.status().clone());
    if let Ok(mut slot) = shared.recording.lock() {
        slot.clone_from(&recording);
    }
    if shared.stream.receiver_count() == 0 {
        return; // no page open: nothing to build
    }
    let frame = shared.board().frame(wall);
    let msg = FrameMessage {
        frame,
        dashboard: shared.counters.view(),
        recording,
    };
    match serde_json::to_string(&msg) {
        Ok(json) => shared.broadcast("frame", json),
        Err(e) => tracing::error!("dashboard frame does not serialise: {e}"),
    }
}

fn refused(shared: &Shared, reason: &str, detail: &dyn std::fmt::Display) {
    let n = shared.counters.refuse(reason);
    if worth_logging(n) {
        tracing::info!(reason, refused = n, "dashboard input refused: {detail}");
    }
}

fn on_agent_status(
    fleet: &FleetId,
    shared: &Shared,
    recorder: Option<&mut Recorder>,
    sample: &zenoh::sample::Sample,
) {
    let key = sample.key_expr().as_str();
    let Some(robot) = keys::parse_robot_from_agent_status_key(fleet, key) else {
        return refused(shared, "status_bad_key", &key);
    };
    let payload = sample.payload().to_bytes();
    let wall = wall_unix_now();
    let stamp = match shared
        .board()
        .on_agent_status(wall, robot.as_str(), &payload)
    {
        Ok(stamp) => stamp,
        Err(e) => return refused(shared, &format!("status_{}", e.reason()), &e),
    };
    shared
        .counters
        .agent_statuses
        .fetch_add(1, Ordering::Relaxed);
    if let Some(r) = recorder {
        let topic = format!("/agent/{robot}/status");
        r.write(Kind::AgentStatus, &topic, &payload, wall, stamp);
    }
}

fn on_estimate(
    fleet: &FleetId,
    shared: &Shared,
    recorder: &mut Recorder,
    sample: &zenoh::sample::Sample,
) {
    let key = sample.key_expr().as_str();
    let Some(robot) = keys::parse_robot_from_estimate_key(fleet, key) else {
        return refused(shared, "estimate_bad_key", &key);
    };
    match wire::decode(&sample.payload().to_bytes()) {
        Ok(e) if e.robot == robot => {
            let topic = format!("/agent/{robot}/estimate");
            recorder.write(
                Kind::Estimate,
                &topic,
                &wire::estimate_json(&e),
                wall_unix_now(),
                e.stamp,
            );
        }
        Ok(e) => refused(shared, "estimate_key_mismatch", &e.robot),
        Err(e) => refused(
            shared,
            &format!("estimate_{}", Reject::from(&e).as_str()),
            &e,
        ),
    }
}
