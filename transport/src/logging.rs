//! Logging initialisation: `tracing` with an env filter (`RUST_LOG`, else the configured
//! filter), as text for terminals or JSON lines for journald/log shippers, on stderr.

use serde::{Deserialize, Serialize};
use tracing_subscriber::EnvFilter;

use crate::TransportError;

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    /// Human-readable lines (default).
    #[default]
    Text,
    /// One JSON object per line (journald, Loki, ...).
    Json,
}

impl std::str::FromStr for LogFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "text" => Ok(Self::Text),
            "json" => Ok(Self::Json),
            _ => Err(format!("`{s}`: expected `text` or `json`")),
        }
    }
}

/// Log settings shared by every daemon's configuration (`[log]`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogSettings {
    /// `"text"` or `"json"`. Default `"text"`. Flag `--log-format`.
    pub format: LogFormat,
    /// `tracing` env-filter directives, e.g. `"info,zenoh=warn"`; `RUST_LOG` wins when set.
    /// Default `"info,zenoh=warn"`.
    pub filter: String,
}

impl Default for LogSettings {
    fn default() -> Self {
        Self {
            format: LogFormat::Text,
            filter: "info,zenoh=warn".to_owned(),
        }
    }
}

/// Installs the global subscriber. Fails if the filter does not parse or one is installed.
pub fn init(settings: &LogSettings) -> Result<(), TransportError> {
    let filter = match std::env::var("RUST_LOG") {
        Ok(s) if !s.is_empty() => EnvFilter::try_new(&s),
        _ => EnvFilter::try_new(&settings.filter),
    }
    .map_err(|e| TransportError::Logging(format!("bad filter: {e}")))?;
    // Colours only on a terminal: a log file or the journal gets plain text.
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr);
    let res = match settings.format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
    res.map_err(|e| TransportError::Logging(e.to_string()))
}

/// Logging for the command-line tools (`capacity`, `log`, `simulate`, `demo`, …): `RUST_LOG`,
/// else warnings only, on stderr, so that stdout stays machine-readable.
pub fn init_tool() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .try_init();
}

/// Whether the `n`th occurrence of something a remote sender controls deserves a log line:
/// the 1st, 10th, 100th, … (the others are only counted). Keeps a flood out of the journal.
pub fn worth_logging(n: u64) -> bool {
    let mut k = n;
    while k >= 10 && k.is_multiple_of(10) {
        k /= 10;
    }
    k == 1
}

#[cfg(test)]
mod tests {
    use super::worth_logging;

    #[test]
    fn logs_powers_of_ten_only() {
        let logged: Vec<u64> = (0..=1000).filter(|n| worth_logging(*n)).collect();
        assert_eq!(logged, vec![1, 10, 100, 1000]);
    }
}
