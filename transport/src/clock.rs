//! The shared fleet clock: `t = speedup × (wall − epoch)`, in seconds.
//!
//! Every process of a fleet is started with the same `speedup` and `epoch`, so that they agree
//! on time without talking to each other: in deployment `speedup = 1`, `epoch = 0` (Unix time);
//! in simulation a launcher picks `epoch = now` and, say, `speedup = 10`.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Clock settings, shared by every daemon's configuration (`[clock]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockSettings {
    /// Dimensionless, how many fleet seconds pass per wall second; finite, > 0. Default 1.
    /// Flag `--speedup`, env `HOMEWARD_CLOCK__SPEEDUP`.
    pub speedup: f64,
    /// s, Unix time (may be fractional) at which the fleet clock reads 0; finite, ≥ 0.
    /// Default 0 (the fleet clock is Unix time). Flag `--epoch`, env `HOMEWARD_CLOCK__EPOCH`.
    pub epoch: f64,
}

impl Default for ClockSettings {
    fn default() -> Self {
        Self {
            speedup: 1.0,
            epoch: 0.0,
        }
    }
}

impl ClockSettings {
    /// Checks the settings; `prefix` is the section name used in the error (e.g. `"clock"`).
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        if !(self.speedup.is_finite() && self.speedup > 0.0) {
            return Err(ConfigError::invalid(
                format!("{prefix}.speedup"),
                format!("must be finite and > 0, got {}", self.speedup),
            ));
        }
        if !(self.epoch.is_finite() && self.epoch >= 0.0) {
            return Err(ConfigError::invalid(
                format!("{prefix}.epoch"),
                format!(
                    "must be a Unix time in seconds (finite, >= 0), got {}",
                    self.epoch
                ),
            ));
        }
        Ok(())
    }
}

/// The scaled fleet clock. Cheap to copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FleetClock {
    speedup: f64,
    epoch: f64,
}

impl FleetClock {
    /// A clock from validated settings (see [`ClockSettings::validate`]).
    pub fn new(settings: ClockSettings) -> Self {
        Self {
            speedup: settings.speedup,
            epoch: settings.epoch,
        }
    }

    /// The speed-up factor.
    pub fn speedup(&self) -> f64 {
        self.speedup
    }

    /// s, fleet time for the wall time `wall` (seconds since the Unix epoch).
    pub fn at(&self, wall_unix: f64) -> f64 {
        self.speedup * (wall_unix - self.epoch)
    }

    /// s, fleet time now.
    pub fn now(&self) -> f64 {
        self.at(wall_unix_now())
    }

    /// Fleet seconds elapsing during the wall duration `d`.
    pub fn fleet_span(&self, d: Duration) -> f64 {
        self.speedup * d.as_secs_f64()
    }

    /// The wall duration during which `fleet_s` fleet seconds elapse (0 for non-positive input).
    pub fn wall_span(&self, fleet_s: f64) -> Duration {
        Duration::try_from_secs_f64(fleet_s / self.speedup).unwrap_or(Duration::ZERO)
    }
}

/// Where a daemon's loop reads the fleet time: the wall clock in every process, a clock on
/// tokio's (pausable) time in tests of the loop.
pub trait Clock {
    /// s, fleet time now.
    fn now(&self) -> f64;
}

impl Clock for FleetClock {
    fn now(&self) -> f64 {
        FleetClock::now(self)
    }
}

/// A fleet clock on tokio's monotonic time, starting at `start` fleet seconds: under
/// `tokio::time::pause` it advances only when the test advances time.
#[derive(Debug, Clone, Copy)]
pub struct TokioClock {
    origin: tokio::time::Instant,
    start: f64,
    speedup: f64,
}

impl TokioClock {
    /// A clock reading `start` now and running `speedup` times tokio's time.
    pub fn new(start: f64, speedup: f64) -> Self {
        Self {
            origin: tokio::time::Instant::now(),
            start,
            speedup,
        }
    }
}

impl Clock for TokioClock {
    fn now(&self) -> f64 {
        self.start + self.speedup * self.origin.elapsed().as_secs_f64()
    }
}

/// s, the wall clock as Unix time (0 if the system clock is before 1970).
pub fn wall_unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_and_offsets() {
        let c = FleetClock::new(ClockSettings {
            speedup: 10.0,
            epoch: 1000.0,
        });
        assert_eq!(c.at(1000.0), 0.0);
        assert_eq!(c.at(1001.5), 15.0);
        assert_eq!(c.fleet_span(Duration::from_millis(100)), 1.0);
        assert_eq!(c.wall_span(1.0), Duration::from_millis(100));
        assert_eq!(c.wall_span(-1.0), Duration::ZERO);
    }

    #[test]
    fn rejects_bad_settings_naming_the_field() {
        let bad = ClockSettings {
            speedup: 0.0,
            epoch: 0.0,
        };
        let e = bad.validate("clock").expect_err("speedup 0");
        assert!(e.to_string().contains("clock.speedup"), "{e}");
        let bad = ClockSettings {
            speedup: 1.0,
            epoch: f64::NAN,
        };
        let e = bad.validate("clock").expect_err("NaN epoch");
        assert!(e.to_string().contains("clock.epoch"), "{e}");
    }
}
