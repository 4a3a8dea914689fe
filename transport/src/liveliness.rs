//! Liveliness helpers: a token per process, and a membership watch (keys `alive/...`).
//!
//! The watch is declared with `history(true)`, so tokens that existed before it are reported
//! as `up` too. Zenoh's receive callback must never wait on the daemon (a full channel there
//! stalls the session, and a daemon blocked in a put on the same session then waits for it in
//! turn), so changes are coalesced per key — the latest state of each token, in the order the
//! keys first changed — in a queue of at most [`WATCH_CAPACITY`] keys. A change of a key not
//! queued while the queue is full (a flood of tokens) is dropped and counted; a dropped `down`
//! costs a peer's staleness period, never the energy guarantee.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::Notify;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use crate::{keys, TransportError};

/// The most token keys with a change waiting to be read.
pub const WATCH_CAPACITY: usize = 4096;

/// Declares the liveliness token `key` (a concrete key, e.g. `keys::alive_agent`).
pub async fn declare_token(
    session: &Session,
    key: impl Into<String>,
) -> Result<LivelinessToken, TransportError> {
    let ke = keys::concrete(key)?;
    session
        .liveliness()
        .declare_token(ke.clone())
        .await
        .map_err(|e| TransportError::Declare {
            what: "liveliness token",
            key: ke.to_string(),
            reason: e.to_string(),
        })
}

/// One membership change.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MembershipEvent {
    /// The token's key.
    pub key: String,
    /// `true`: the token appeared; `false`: it vanished (process gone, closed, or lease expired).
    pub up: bool,
}

impl From<&Sample> for MembershipEvent {
    fn from(s: &Sample) -> Self {
        Self {
            key: s.key_expr().as_str().to_owned(),
            up: s.kind() == SampleKind::Put,
        }
    }
}

/// Changes waiting to be read: the latest state per key, keys in first-change order.
#[derive(Debug, Default)]
struct Pending {
    order: VecDeque<String>,
    state: HashMap<String, bool>,
    closed: bool,
}

#[derive(Debug, Default)]
struct Shared {
    pending: Mutex<Pending>,
    notify: Notify,
    dropped: AtomicU64,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, Pending> {
        self.pending.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn push(&self, key: String, up: bool) {
        let mut p = self.lock();
        if let Some(s) = p.state.get_mut(&key) {
            *s = up;
        } else if p.order.len() < WATCH_CAPACITY {
            p.order.push_back(key.clone());
            p.state.insert(key, up);
        } else {
            drop(p);
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        drop(p);
        self.notify.notify_one();
    }
}

/// Marks the watch closed when Zenoh drops the callback (subscriber undeclared, session closed).
struct CloseOnDrop(Arc<Shared>);

impl Drop for CloseOnDrop {
    fn drop(&mut self) {
        self.0.lock().closed = true;
        self.0.notify.notify_one();
    }
}

/// A membership watch on a pattern (e.g. `keys::alive_agents_all`).
pub struct Watch {
    _sub: Subscriber<()>,
    shared: Arc<Shared>,
}

impl Watch {
    /// Declares the watch, with history.
    pub async fn declare(
        session: &Session,
        pattern: impl Into<String>,
    ) -> Result<Self, TransportError> {
        let ke = keys::pattern(pattern)?;
        let shared = Arc::new(Shared::default());
        let guard = CloseOnDrop(shared.clone());
        let sub = session
            .liveliness()
            .declare_subscriber(ke.clone())
            .history(true)
            .callback(move |s: Sample| {
                let ev = MembershipEvent::from(&s);
                guard.0.push(ev.key, ev.up);
            })
            .await
            .map_err(|e| TransportError::Declare {
                what: "liveliness subscriber",
                key: ke.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Self { _sub: sub, shared })
    }

    /// The next change (the latest state of its key); `None` once the watch is closed.
    /// Cancel-safe.
    pub async fn recv(&self) -> Option<MembershipEvent> {
        loop {
            {
                let mut p = self.shared.lock();
                if let Some(key) = p.order.pop_front() {
                    let up = p.state.remove(&key).unwrap_or(false);
                    return Some(MembershipEvent { key, up });
                }
                if p.closed {
                    return None;
                }
            }
            // A change pushed since the lock was released left a permit: no lost wake-up.
            self.shared.notify.notified().await;
        }
    }

    /// Changes dropped because [`WATCH_CAPACITY`] keys were already waiting.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}
