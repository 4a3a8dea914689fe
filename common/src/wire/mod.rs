//! Wire messages: the gossiped arrival [`Estimate`] (binary, postcard) and the JSON payloads of
//! the robot I/O keys ([`Telemetry`], [`Nominal`], [`Command`], [`PathMsg`]).
//!
//! # The estimate (key `agent/<robot>/estimate`)
//!
//! Binary, [postcard](https://docs.rs/postcard/1) encoded:
//!
//! | # | field | postcard type | unit / meaning |
//! |---|---|---|---|
//! | 0 | schema version | `u16` varint | [`ESTIMATE_SCHEMA_VERSION`] (= 2) |
//! | 1 | `robot` | string (varint length + UTF-8) | sender's [`RobotId`] |
//! | 2 | `seq` | `u64` varint | increases by at least 1 per message within one incarnation |
//! | 3 | `incarnation` | `u64` varint | nonce chosen at process start |
//! | 4 | `stamp` | `f64` (8 bytes LE) | s, fleet clock, when the estimate was computed |
//! | 5 | `position` | 2 × `f64` | m, `[x, y]` |
//! | 6 | `voltage` | `f64` | V, battery voltage `V` (linear: the charge `E`) |
//! | 7 | `v_m` | `f64` | V, target arrival voltage `V_m` (linear: `E_min`) |
//! | 8 | `t_a` | `f64` | s, arrival time `T_a` (5.20) at `stamp` (linear: `T_L` (4.12)) |
//! | 9 | `phase` | varint | 0 = mission, 1 = returning, 2 = charging |
//! | 10 | `discharge` | varint + 4 × `f64` | 0 = exponential: `v0` V, `k_b` V, `k_e` 1/s, `v_lb` V; 1 = linear: `k_e` V/s, `k_ch` V/s, `e_max` V, `e_lb` V |
//!
//! The model in field 10 says how fields 6–8 read ([`DischargeModel`]); a peer table follows
//! one model and refuses the other's estimates (`other_model`).
//!
//! The version comes first so that a reader can refuse a message of another schema before
//! looking at the rest. [`decode`] is strict: other versions, trailing bytes, malformed bytes,
//! non-finite numbers, impossible values and invalid ids are all refused with a [`WireError`]
//! naming the reason. It never panics and never allocates more than the input's size on
//! arbitrary input (postcard checks every length prefix against the remaining input).
//! Senders call [`Estimate::validate`] (or [`try_encode`]) so that they never publish what a
//! peer would refuse.
//!
//! The same estimate as JSON, for dashboards and non-Rust clients, is [`EstimateJson`]
//! (`"schema": 2` plus every field by name, see [`to_json`] and [`from_json`]).
//!
//! # Robot I/O (keys `robot/<robot>/…`)
//!
//! JSON objects, unknown fields refused, decoded with [`decode_json`] and encoded with
//! [`encode_json`], both of which run the type's [`Validate`] check. Optional fields may be
//! omitted or `null`.
//!
//! # Limits
//!
//! "Impossible" values refused everywhere: stamps below 0, voltages ≤ 0, energies and powers
//! below 0, a position coordinate beyond ±[`MAX_ABS_POSITION`] m, `|t_a|` beyond
//! [`MAX_ABS_T_A`] s, a velocity component beyond ±[`MAX_ABS_SPEED`] m/s, a turn rate beyond
//! ±[`MAX_ABS_OMEGA`] rad/s.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::check::{finite, non_negative, positive, ValueError};
use crate::ids::{check_id, IdError, IdKind, RobotId};

mod estimate;
mod model;
mod robot_io;
#[cfg(test)]
mod tests;

pub use crate::battery::{Discharge, LinearDischarge};
pub use estimate::*;
pub use model::{DischargeModel, ModelKind};
pub use robot_io::*;

/// The version of the estimate schema, the first thing in every encoded [`Estimate`] and the
/// `"schema"` field of [`EstimateJson`].
/// Version 2: `discharge` is a [`DischargeModel`] (exponential or linear); version 1 carried
/// the exponential parameters only.
pub const ESTIMATE_SCHEMA_VERSION: u16 = 2;

/// The largest accepted absolute value of a position coordinate, m.
pub const MAX_ABS_POSITION: f64 = 1e6;

/// The largest accepted absolute value of an arrival time `T_a`, s.
pub const MAX_ABS_T_A: f64 = 1e9;

/// The largest accepted absolute value of a velocity component (`u`, `v`), m/s.
pub const MAX_ABS_SPEED: f64 = 1e3;

/// The largest accepted absolute value of a turn rate `ω`, rad/s.
pub const MAX_ABS_OMEGA: f64 = 1e3;

/// The fewest waypoints of a [`PathMsg`].
pub const MIN_PATH_WAYPOINTS: usize = 2;

/// The most waypoints of a [`PathMsg`].
pub const MAX_PATH_WAYPOINTS: usize = 1024;

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The message is of another schema version.
    #[error("schema version {found}, expected {expected}")]
    Version {
        /// The version the message carries.
        found: u16,
        /// The version this build reads ([`ESTIMATE_SCHEMA_VERSION`]).
        expected: u16,
    },
    /// A complete message was followed by extra bytes.
    #[error("{count} trailing byte(s) after the message")]
    TrailingBytes {
        /// How many bytes were left over.
        count: usize,
    },
    /// The bytes are not a message of the expected type (truncated, bad varint, bad UTF-8,
    /// unknown enum variant, bad JSON, unknown or missing JSON field, …).
    #[error("malformed payload: {0}")]
    Malformed(String),
    /// A number is NaN or infinite.
    #[error("field `{field}` is not finite")]
    NonFinite {
        /// The field, e.g. `"voltage"`, `"position[1]"`, `"discharge.k_e"`.
        field: &'static str,
    },
    /// A number is finite but impossible (negative voltage, position beyond the limits, …).
    #[error("field `{field}` is invalid: {reason}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// The rule broken, with the offending value.
        reason: String,
    },
    /// The robot id is not a valid id.
    #[error(transparent)]
    Id(#[from] IdError),
}

/// A NaN or ∞ is [`WireError::NonFinite`] (its own refusal reason); any other value out of
/// range is [`WireError::Invalid`].
impl From<ValueError> for WireError {
    fn from(e: ValueError) -> Self {
        if !e.value.is_finite() {
            WireError::NonFinite { field: e.name }
        } else {
            invalid(e.name, format!("{}, got {}", e.rule, e.value))
        }
    }
}

/// A message that can check itself: finite numbers, physically possible values. Used by
/// [`decode_json`] after parsing and by [`encode_json`] before sending.
pub trait Validate {
    /// `Ok(())` if a peer would accept the message.
    fn validate(&self) -> Result<(), WireError>;
}

// ---------------------------------------------------------------------------------------------
// Field checks

fn invalid(field: &'static str, reason: String) -> WireError {
    WireError::Invalid { field, reason }
}

/// Finite and |x| ≤ max.
fn bounded(field: &'static str, x: f64, max: f64, unit: &str) -> Result<(), WireError> {
    finite(field, x)?;
    if x.abs() <= max {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("|{x}| exceeds the limit of {max:e} {unit}"),
        ))
    }
}

fn stamp(x: f64) -> Result<(), WireError> {
    non_negative("stamp", x)?;
    Ok(())
}

fn position(field: [&'static str; 2], p: [f64; 2]) -> Result<(), WireError> {
    bounded(field[0], p[0], MAX_ABS_POSITION, "m")?;
    bounded(field[1], p[1], MAX_ABS_POSITION, "m")
}

fn velocity(field: [&'static str; 2], u: [f64; 2]) -> Result<(), WireError> {
    bounded(field[0], u[0], MAX_ABS_SPEED, "m/s")?;
    bounded(field[1], u[1], MAX_ABS_SPEED, "m/s")
}
