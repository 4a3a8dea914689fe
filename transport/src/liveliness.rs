//! Liveliness helpers: a token per process, and a membership watch (keys `alive/...`).
//!
//! The watch is declared with `history(true)`, so tokens that existed before it are reported
//! as `up` too. Events go through a FIFO channel (membership changes must not be dropped; the
//! channel is drained by the daemon's loop).

use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use crate::{keys, TransportError};

/// Capacity of the membership event channel.
pub const WATCH_CAPACITY: usize = 1024;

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

/// A membership watch on a pattern (e.g. `keys::alive_agents_all`).
pub struct Watch {
    sub: Subscriber<FifoChannelHandler<Sample>>,
}

impl Watch {
    /// Declares the watch, with history.
    pub async fn declare(
        session: &Session,
        pattern: impl Into<String>,
    ) -> Result<Self, TransportError> {
        let ke = keys::pattern(pattern)?;
        let sub = session
            .liveliness()
            .declare_subscriber(ke.clone())
            .history(true)
            .with(FifoChannel::new(WATCH_CAPACITY))
            .await
            .map_err(|e| TransportError::Declare {
                what: "liveliness subscriber",
                key: ke.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Self { sub })
    }

    /// The next event; `None` once the session is closed. Cancel-safe.
    pub async fn recv(&self) -> Option<MembershipEvent> {
        self.sub
            .recv_async()
            .await
            .ok()
            .map(|s| MembershipEvent::from(&s))
    }
}
