//! # homeward-transport
//!
//! Everything the Homeward daemons (`homeward-agent`, `homeward-station`) share around the
//! sans-IO core: opening a Zenoh session from typed settings ([`session`]), checking key
//! expressions at the edge ([`keys`]), the layered configuration machinery ([`config`]), the
//! shared scaled fleet clock ([`clock`]), publishers and subscribers ([`pubsub`], bounded inboxes [`inbox`]), the common flags
//! and the daemon start-up ([`flags`]), logging ([`logging`]), signals and shutdown
//! ([`shutdown`]), process exit codes ([`exit`]) and liveliness membership ([`liveliness`]).
//!
//! A daemon's `main` is expected to look like:
//!
//! ```text
//! let cfg = config::Loader::new("HOMEWARD_").file(path).env(std::env::vars()).overrides(flags).load::<MyConfig>()?;
//! logging::init(&cfg.log)?;
//! let shutdown = shutdown::install()?;
//! let session = session::open(&cfg.zenoh).await?;
//! run(session, cfg, shutdown).await
//! ```

pub mod clock;
pub mod config;
pub mod exit;
pub mod flags;
pub mod inbox;
pub mod keys;
pub mod liveliness;
pub mod logging;
pub mod pubsub;
pub mod security;
pub mod session;
pub mod shutdown;

pub use clock::{ClockSettings, FleetClock};
pub use config::{ConfigError, Loader, Override};
pub use exit::Exit;
pub use inbox::{Inbox, InboxStats};
pub use security::TlsSettings;
pub use session::{ZenohMode, ZenohSettings};
pub use shutdown::Shutdown;

/// Why a transport operation failed (Zenoh configuration, session, declarations, keys).
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A key expression was refused before it reached Zenoh.
    #[error("invalid key expression `{key}`: {reason}")]
    InvalidKey {
        /// The key as given.
        key: String,
        /// Why Zenoh (or the edge check) refused it.
        reason: String,
    },
    /// The Zenoh JSON5 configuration file could not be read or parsed.
    #[error("zenoh config file `{path}`: {reason}")]
    ConfigFile {
        /// The file.
        path: String,
        /// The parser's message.
        reason: String,
    },
    /// A Zenoh configuration value was refused (`--zenoh-cfg KEY:VALUE` or a typed setting).
    #[error("zenoh config `{key}`: {reason} (the value must be JSON5, e.g. `scouting/multicast/enabled:false` or `connect/endpoints:[\"tcp/127.0.0.1:7450\"]`)")]
    ConfigValue {
        /// The Zenoh configuration path, e.g. `scouting/multicast/enabled`.
        key: String,
        /// Zenoh's message.
        reason: String,
    },
    /// A setting asks for what this build cannot enforce.
    #[error(transparent)]
    Unenforceable(#[from] crate::security::Unenforceable),
    /// Opening the session failed (bad endpoint, port in use, unreachable client seed, ...).
    #[error("opening the zenoh session failed: {0}")]
    Open(String),
    /// Declaring a publisher, subscriber or token failed.
    #[error("declaring the {what} on `{key}` failed: {reason}")]
    Declare {
        /// "publisher", "subscriber", "liveliness token", ...
        what: &'static str,
        /// The key expression.
        key: String,
        /// Zenoh's message.
        reason: String,
    },
    /// A signal handler could not be installed.
    #[error("installing the {signal} handler failed: {source}")]
    Signal {
        /// "SIGINT" or "SIGTERM".
        signal: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Logging could not be initialised.
    #[error("logging: {0}")]
    Logging(String),
}
