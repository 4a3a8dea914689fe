//! Declaring the publishers and subscribers every Homeward process uses, one way: checked keys,
//! drop-on-congestion publishers (a late sample is worth less than the next one) and
//! latest-wins ring subscribers (a full FIFO would block Zenoh's receive task).

use zenoh::bytes::Encoding;
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample};
use zenoh::Session;

use crate::{keys, TransportError};

/// A publisher on the concrete `key`, dropping under congestion; `express` skips batching.
pub async fn publisher(
    session: &Session,
    key: String,
    encoding: Encoding,
    express: bool,
) -> Result<Publisher<'static>, TransportError> {
    let ke = keys::concrete(key)?;
    session
        .declare_publisher(ke.clone())
        .encoding(encoding)
        .congestion_control(CongestionControl::Drop)
        .express(express)
        .await
        .map_err(|e| TransportError::Declare {
            what: "publisher",
            key: ke.to_string(),
            reason: e.to_string(),
        })
}

/// A subscriber on the pattern `key` keeping the latest `ring` samples from `origin`.
pub async fn ring_subscriber(
    session: &Session,
    key: String,
    ring: usize,
    origin: Locality,
) -> Result<Subscriber<RingChannelHandler<Sample>>, TransportError> {
    let ke = keys::pattern(key)?;
    session
        .declare_subscriber(ke.clone())
        .allowed_origin(origin)
        .with(RingChannel::new(ring))
        .await
        .map_err(|e| TransportError::Declare {
            what: "subscriber",
            key: ke.to_string(),
            reason: e.to_string(),
        })
}
