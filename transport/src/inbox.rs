//! A bounded, counted inbox on a key pattern: a sample larger than the key class allows is
//! refused in Zenoh's receive callback, before anyone copies or decodes it; the rest wait in a
//! ring of fixed length where the oldest gives way to the newest (a late estimate is worth less
//! than the next one, and a full queue must never stall Zenoh's receive task). Both losses are
//! counted, so a status feed can say what was dropped and why.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tokio::sync::broadcast;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Locality, Sample};
use zenoh::Session;

use crate::logging::worth_logging;
use crate::{keys, TransportError};

/// What an inbox received, refused and lost so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InboxStats {
    /// Samples that arrived (all of them, refused ones included).
    pub received: u64,
    /// Refused for exceeding the payload bound, undecoded.
    pub oversized: u64,
    /// Pushed out of the full ring by newer samples before they were read.
    pub dropped_full: u64,
}

impl InboxStats {
    /// The sum of two inboxes' figures.
    pub fn plus(self, o: InboxStats) -> InboxStats {
        InboxStats {
            received: self.received + o.received,
            oversized: self.oversized + o.oversized,
            dropped_full: self.dropped_full + o.dropped_full,
        }
    }
}

#[derive(Debug, Default)]
struct Counters {
    received: AtomicU64,
    oversized: AtomicU64,
    dropped_full: AtomicU64,
}

/// A subscriber whose samples wait in a bounded ring. See the [module docs](self).
pub struct Inbox {
    _sub: Subscriber<()>,
    rx: broadcast::Receiver<Sample>,
    counters: Arc<Counters>,
}

impl Inbox {
    /// Subscribes to `key` (a pattern) from `origin`, keeping at most `ring` samples of at
    /// most `max_bytes` each.
    pub async fn declare(
        session: &Session,
        key: String,
        ring: usize,
        max_bytes: usize,
        origin: Locality,
    ) -> Result<Self, TransportError> {
        let ke = keys::pattern(key)?;
        let (tx, rx) = broadcast::channel(ring.max(1));
        let counters = Arc::new(Counters::default());
        let c = counters.clone();
        let pattern = ke.to_string();
        let sub = session
            .declare_subscriber(ke.clone())
            .allowed_origin(origin)
            .callback(move |sample: Sample| {
                c.received.fetch_add(1, Ordering::Relaxed);
                let len = sample.payload().len();
                if len > max_bytes {
                    let n = c.oversized.fetch_add(1, Ordering::Relaxed) + 1;
                    if worth_logging(n) {
                        tracing::warn!(
                            pattern = %pattern,
                            bytes = len,
                            max_bytes,
                            refused = n,
                            "oversized sample refused undecoded"
                        );
                    }
                    return;
                }
                // The receiver lives as long as the inbox, which owns the subscriber.
                let _ = tx.send(sample);
            })
            .await
            .map_err(|e| TransportError::Declare {
                what: "subscriber",
                key: ke.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Self {
            _sub: sub,
            rx,
            counters,
        })
    }

    /// The next sample, oldest first; `None` once the subscriber is gone. Cancel-safe.
    pub async fn recv(&mut self) -> Option<Sample> {
        loop {
            match self.rx.recv().await {
                Ok(s) => return Some(s),
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    self.counters.dropped_full.fetch_add(n, Ordering::Relaxed);
                }
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        }
    }

    /// The figures so far.
    pub fn stats(&self) -> InboxStats {
        InboxStats {
            received: self.counters.received.load(Ordering::Relaxed),
            oversized: self.counters.oversized.load(Ordering::Relaxed),
            dropped_full: self.counters.dropped_full.load(Ordering::Relaxed),
        }
    }
}
