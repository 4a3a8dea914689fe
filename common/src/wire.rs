//! Wire messages: the gossiped arrival [`Estimate`] (binary, postcard) and the JSON payloads of
//! the robot I/O keys ([`Telemetry`], [`Nominal`], [`Command`], [`PathMsg`]).
//!
//! # The estimate (key `agent/<robot>/estimate`)
//!
//! Binary, [postcard](https://docs.rs/postcard/1) encoded:
//!
//! | # | field | postcard type | unit / meaning |
//! |---|---|---|---|
//! | 0 | schema version | `u16` varint | [`ESTIMATE_SCHEMA_VERSION`] (= 1) |
//! | 1 | `robot` | string (varint length + UTF-8) | sender's [`RobotId`] |
//! | 2 | `seq` | `u64` varint | increases by at least 1 per message within one incarnation |
//! | 3 | `incarnation` | `u64` varint | nonce chosen at process start |
//! | 4 | `stamp` | `f64` (8 bytes LE) | s, fleet clock, when the estimate was computed |
//! | 5 | `position` | 2 × `f64` | m, `[x, y]` |
//! | 6 | `voltage` | `f64` | V, battery voltage `V` |
//! | 7 | `v_m` | `f64` | V, target arrival voltage `V_m` |
//! | 8 | `t_a` | `f64` | s, arrival time `T_a` (5.20) at `stamp` |
//! | 9 | `phase` | varint | 0 = mission, 1 = returning, 2 = charging |
//! | 10 | `discharge` | 4 × `f64` | `v0` V, `k_b` V, `k_e` 1/s, `v_lb` V |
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
//! (`"schema": 1` plus every field by name, see [`to_json`] and [`from_json`]).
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

use crate::ids::{check_id, IdError, IdKind, RobotId};

/// The version of the estimate schema, the first thing in every encoded [`Estimate`] and the
/// `"schema"` field of [`EstimateJson`].
pub const ESTIMATE_SCHEMA_VERSION: u16 = 1;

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

/// A message that can check itself: finite numbers, physically possible values. Used by
/// [`decode_json`] after parsing and by [`encode_json`] before sending.
pub trait Validate {
    /// `Ok(())` if a peer would accept the message.
    fn validate(&self) -> Result<(), WireError>;
}

// ---------------------------------------------------------------------------------------------
// Field checks

fn finite(field: &'static str, x: f64) -> Result<(), WireError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(WireError::NonFinite { field })
    }
}

fn invalid(field: &'static str, reason: String) -> WireError {
    WireError::Invalid { field, reason }
}

/// Finite and > 0.
fn positive(field: &'static str, x: f64) -> Result<(), WireError> {
    finite(field, x)?;
    if x > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be > 0, got {x}")))
    }
}

/// Finite and ≥ 0.
fn non_negative(field: &'static str, x: f64) -> Result<(), WireError> {
    finite(field, x)?;
    if x >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be >= 0, got {x}")))
    }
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
    non_negative("stamp", x)
}

fn position(field: [&'static str; 2], p: [f64; 2]) -> Result<(), WireError> {
    bounded(field[0], p[0], MAX_ABS_POSITION, "m")?;
    bounded(field[1], p[1], MAX_ABS_POSITION, "m")
}

fn velocity(field: [&'static str; 2], u: [f64; 2]) -> Result<(), WireError> {
    bounded(field[0], u[0], MAX_ABS_SPEED, "m/s")?;
    bounded(field[1], u[1], MAX_ABS_SPEED, "m/s")
}

// ---------------------------------------------------------------------------------------------
// The estimate

/// What a robot is doing, as gossiped in its [`Estimate`]. JSON: `"mission"`, `"returning"`,
/// `"charging"`. postcard: the variant index 0, 1, 2 (the order is part of the schema).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Doing its mission; outside the charging region.
    Mission,
    /// Heading back to the station.
    Returning,
    /// Inside the charging region (excluded from its peers' `N'`).
    Charging,
}

/// The exponential discharge model `V(t) = V0 + k_b (e^{−k_e (t−t0)} − 1)` (5.6) the robot
/// runs with, advertised so the station can compute its capacity figures ((5.38)–(5.41)).
///
/// Valid parameters: all finite and > 0, and `v0 − k_b < v_lb < v0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Discharge {
    /// V, full-battery voltage `V0`.
    pub v0: f64,
    /// V, model amplitude `k_b`.
    pub k_b: f64,
    /// 1/s, model rate `k_e`.
    pub k_e: f64,
    /// V, lowest admissible voltage `V_lb` (the threshold never to be crossed).
    pub v_lb: f64,
}

impl Discharge {
    fn check_finite(&self) -> Result<(), WireError> {
        finite("discharge.v0", self.v0)?;
        finite("discharge.k_b", self.k_b)?;
        finite("discharge.k_e", self.k_e)?;
        finite("discharge.v_lb", self.v_lb)
    }
}

impl Validate for Discharge {
    fn validate(&self) -> Result<(), WireError> {
        self.check_finite()?;
        positive("discharge.v0", self.v0)?;
        positive("discharge.k_b", self.k_b)?;
        positive("discharge.k_e", self.k_e)?;
        positive("discharge.v_lb", self.v_lb)?;
        if self.v_lb >= self.v0 {
            return Err(invalid(
                "discharge.v_lb",
                format!("must be below v0 = {}, got {}", self.v0, self.v_lb),
            ));
        }
        if self.v_lb <= self.v0 - self.k_b {
            return Err(invalid(
                "discharge.v_lb",
                format!(
                    "must exceed v0 - k_b = {} (the model's asymptote), got {}",
                    self.v0 - self.k_b,
                    self.v_lb
                ),
            ));
        }
        Ok(())
    }
}

/// A robot's arrival estimate, gossiped on `agent/<robot>/estimate` at the gossip rate.
///
/// Peers age `t_a` on use: `T_a(now) = t_a − (now − stamp)` ([`Estimate::t_a_at`]).
/// `(incarnation, seq)` orders the messages of one robot: within an incarnation `seq`
/// increases; a new incarnation means the robot's process restarted.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The sender; must match the `<robot>` chunk of the key it was published on.
    pub robot: RobotId,
    /// Sequence number, increasing within one incarnation (one process run).
    pub seq: u64,
    /// Nonce chosen at process start (random or boot time). Lets peers tell a restarted robot
    /// (new incarnation, `seq` starts again) from a replay or an impostor.
    pub incarnation: u64,
    /// s, time on the fleet clock (simulated or wall) when the estimate was computed; ≥ 0.
    pub stamp: f64,
    /// m, position `[x, y]` at `stamp`; each coordinate within ±[`MAX_ABS_POSITION`].
    pub position: [f64; 2],
    /// V, battery voltage at `stamp`; > 0.
    pub voltage: f64,
    /// V, target arrival voltage `V_m`; > 0.
    pub v_m: f64,
    /// s, arrival time `T_a` (5.20) at `stamp`; may be negative (the voltage is already below
    /// `V_m`); within ±[`MAX_ABS_T_A`].
    pub t_a: f64,
    /// What the robot is doing.
    pub phase: Phase,
    /// The robot's discharge model.
    pub discharge: Discharge,
}

impl Estimate {
    /// `Ok(())` if [`decode`] would accept this estimate; the reason otherwise. Every float is
    /// first checked for finiteness (so a NaN is always reported as [`WireError::NonFinite`]
    /// naming its field), then for range.
    pub fn validate(&self) -> Result<(), WireError> {
        check_id(IdKind::Robot, self.robot.as_str())?;
        finite("stamp", self.stamp)?;
        finite("position[0]", self.position[0])?;
        finite("position[1]", self.position[1])?;
        finite("voltage", self.voltage)?;
        finite("v_m", self.v_m)?;
        finite("t_a", self.t_a)?;
        self.discharge.check_finite()?;

        stamp(self.stamp)?;
        position(["position[0]", "position[1]"], self.position)?;
        positive("voltage", self.voltage)?;
        positive("v_m", self.v_m)?;
        bounded("t_a", self.t_a, MAX_ABS_T_A, "s")?;
        self.discharge.validate()
    }

    /// The position as a [`Vec2`](crate::Vec2).
    pub fn position_vec(&self) -> crate::Vec2 {
        crate::Vec2::new(self.position[0], self.position[1])
    }

    /// The arrival time aged to `now`: `t_a − (now − stamp)`, s.
    pub fn t_a_at(&self, now: f64) -> f64 {
        self.t_a - (now - self.stamp)
    }
}

impl Validate for Estimate {
    fn validate(&self) -> Result<(), WireError> {
        Estimate::validate(self)
    }
}

/// The postcard body after the version: the single definition of the binary layout.
#[derive(Serialize, Deserialize)]
struct Body<'a> {
    robot: &'a str,
    seq: u64,
    incarnation: u64,
    stamp: f64,
    position: [f64; 2],
    voltage: f64,
    v_m: f64,
    t_a: f64,
    phase: Phase,
    discharge: Discharge,
}

impl<'a> From<&'a Estimate> for Body<'a> {
    fn from(e: &'a Estimate) -> Self {
        Body {
            robot: e.robot.as_str(),
            seq: e.seq,
            incarnation: e.incarnation,
            stamp: e.stamp,
            position: e.position,
            voltage: e.voltage,
            v_m: e.v_m,
            t_a: e.t_a,
            phase: e.phase,
            discharge: e.discharge,
        }
    }
}

/// Encodes `estimate` (version first, see the [module docs](self)) into `buf`, which is
/// cleared first; reuse one buffer across messages to avoid an allocation per message.
///
/// Does not validate: senders should call [`Estimate::validate`] first, or use [`try_encode`].
pub fn encode_into(estimate: &Estimate, buf: &mut Vec<u8>) {
    let mut out = std::mem::take(buf);
    out.clear();
    *buf = postcard::to_extend(&(ESTIMATE_SCHEMA_VERSION, Body::from(estimate)), out)
        .expect("postcard cannot fail on integers, floats, strings and unit enums into a Vec");
}

/// Encodes `estimate` into a new buffer (see [`encode_into`]). Does not validate.
pub fn encode(estimate: &Estimate) -> Vec<u8> {
    let mut buf = Vec::with_capacity(128);
    encode_into(estimate, &mut buf);
    buf
}

/// The estimate as a JSON object with the fields of the binary layout (recordings, tools).
pub fn estimate_json(estimate: &Estimate) -> Vec<u8> {
    serde_json::to_vec(&Body::from(estimate))
        .expect("JSON cannot fail on integers, finite floats, strings and unit enums")
}

/// Validates, then encodes: what an agent publishes.
pub fn try_encode(estimate: &Estimate) -> Result<Vec<u8>, WireError> {
    estimate.validate()?;
    Ok(encode(estimate))
}

fn malformed(e: impl std::fmt::Display) -> WireError {
    WireError::Malformed(e.to_string())
}

/// The schema version at the start of an encoded estimate, without decoding the rest.
pub fn peek_version(bytes: &[u8]) -> Result<u16, WireError> {
    postcard::take_from_bytes::<u16>(bytes)
        .map(|(v, _)| v)
        .map_err(|e| malformed(format_args!("schema version: {e}")))
}

/// Decodes and validates an estimate: the schema version must be
/// [`ESTIMATE_SCHEMA_VERSION`], the body must use every byte, every number must be finite and
/// possible, and the robot id valid. Never panics.
pub fn decode(bytes: &[u8]) -> Result<Estimate, WireError> {
    let (version, rest) = postcard::take_from_bytes::<u16>(bytes)
        .map_err(|e| malformed(format_args!("schema version: {e}")))?;
    if version != ESTIMATE_SCHEMA_VERSION {
        return Err(WireError::Version {
            found: version,
            expected: ESTIMATE_SCHEMA_VERSION,
        });
    }
    let (body, rest) = postcard::take_from_bytes::<Body<'_>>(rest).map_err(malformed)?;
    if !rest.is_empty() {
        return Err(WireError::TrailingBytes { count: rest.len() });
    }
    let estimate = Estimate {
        robot: RobotId::new(body.robot)?,
        seq: body.seq,
        incarnation: body.incarnation,
        stamp: body.stamp,
        position: body.position,
        voltage: body.voltage,
        v_m: body.v_m,
        t_a: body.t_a,
        phase: body.phase,
        discharge: body.discharge,
    };
    estimate.validate()?;
    Ok(estimate)
}

/// The JSON form of an [`Estimate`], for dashboards and clients without Homeward's code:
///
/// ```json
/// {"schema": 1, "robot": "r1", "seq": 42, "incarnation": 17, "stamp": 12.5,
///  "position": [3.0, -4.0], "voltage": 7.9, "v_m": 7.4, "t_a": 310.2, "phase": "mission",
///  "discharge": {"v0": 8.1, "k_b": 1.1911, "k_e": 0.0012, "v_lb": 7.2}}
/// ```
///
/// Unknown fields are refused; every field is required. `seq` and `incarnation` are JSON
/// integers up to 2⁶⁴ − 1: JavaScript clients should parse them as `BigInt` (or treat
/// `incarnation` as an opaque token), since a `Number` is exact only up to 2⁵³.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimateJson {
    /// Schema version, [`ESTIMATE_SCHEMA_VERSION`].
    pub schema: u16,
    /// The sender's robot id.
    pub robot: String,
    /// Sequence number, increasing within one incarnation.
    pub seq: u64,
    /// Nonce chosen at process start.
    pub incarnation: u64,
    /// s, fleet clock, when the estimate was computed.
    pub stamp: f64,
    /// m, `[x, y]`.
    pub position: [f64; 2],
    /// V, battery voltage.
    pub voltage: f64,
    /// V, target arrival voltage `V_m`.
    pub v_m: f64,
    /// s, arrival time `T_a` at `stamp`.
    pub t_a: f64,
    /// `"mission"`, `"returning"` or `"charging"`.
    pub phase: Phase,
    /// Discharge model: `v0` V, `k_b` V, `k_e` 1/s, `v_lb` V.
    pub discharge: Discharge,
}

impl From<&Estimate> for EstimateJson {
    fn from(e: &Estimate) -> Self {
        EstimateJson {
            schema: ESTIMATE_SCHEMA_VERSION,
            robot: e.robot.as_str().to_owned(),
            seq: e.seq,
            incarnation: e.incarnation,
            stamp: e.stamp,
            position: e.position,
            voltage: e.voltage,
            v_m: e.v_m,
            t_a: e.t_a,
            phase: e.phase,
            discharge: e.discharge,
        }
    }
}

impl TryFrom<EstimateJson> for Estimate {
    type Error = WireError;

    /// Checks the schema version, the id and every value.
    fn try_from(j: EstimateJson) -> Result<Self, WireError> {
        if j.schema != ESTIMATE_SCHEMA_VERSION {
            return Err(WireError::Version {
                found: j.schema,
                expected: ESTIMATE_SCHEMA_VERSION,
            });
        }
        let e = Estimate {
            robot: RobotId::new(j.robot)?,
            seq: j.seq,
            incarnation: j.incarnation,
            stamp: j.stamp,
            position: j.position,
            voltage: j.voltage,
            v_m: j.v_m,
            t_a: j.t_a,
            phase: j.phase,
            discharge: j.discharge,
        };
        e.validate()?;
        Ok(e)
    }
}

impl Validate for EstimateJson {
    fn validate(&self) -> Result<(), WireError> {
        Estimate::try_from(self.clone()).map(drop)
    }
}

/// The JSON form of `estimate` ([`EstimateJson`], with `"schema": 1`). A non-finite number
/// becomes `null` (JSON has no NaN), which [`from_json`] refuses: validate before sending.
pub fn to_json(estimate: &Estimate) -> serde_json::Value {
    serde_json::to_value(EstimateJson::from(estimate))
        .expect("a struct of numbers and strings always converts to a JSON value")
}

/// Parses and validates the JSON form of an estimate: unknown or missing fields, another
/// `"schema"`, an invalid id and impossible values are refused like in [`decode`].
pub fn from_json(bytes: &[u8]) -> Result<Estimate, WireError> {
    let j: EstimateJson = serde_json::from_slice(bytes).map_err(malformed)?;
    Estimate::try_from(j)
}

/// [`from_json`] for an already parsed JSON value.
pub fn from_json_value(value: serde_json::Value) -> Result<Estimate, WireError> {
    let j: EstimateJson = serde_json::from_value(value).map_err(malformed)?;
    Estimate::try_from(j)
}

// ---------------------------------------------------------------------------------------------
// Robot I/O (JSON)

/// Parses a JSON payload strictly (unknown fields, trailing garbage and type mismatches are
/// [`WireError::Malformed`]), then runs its [`Validate`] check.
pub fn decode_json<T: DeserializeOwned + Validate>(bytes: &[u8]) -> Result<T, WireError> {
    let msg: T = serde_json::from_slice(bytes).map_err(malformed)?;
    msg.validate()?;
    Ok(msg)
}

/// Validates, then serialises a JSON payload: a sender never publishes what [`decode_json`]
/// would refuse.
pub fn encode_json<T: Serialize + Validate>(msg: &T) -> Result<Vec<u8>, WireError> {
    msg.validate()?;
    serde_json::to_vec(msg).map_err(malformed)
}

/// Key `robot/<robot>/telemetry`, written by the robot stack (or a simulated robot):
///
/// ```json
/// {"stamp": 12.5, "position": [3.0, -4.0], "heading": 0.3, "voltage": 7.9}
/// {"stamp": 12.5, "position": [3.0, -4.0], "heading": 0.3, "energy": 812.0, "power": 43.1}
/// ```
///
/// An FW1 agent needs `voltage`, an FW2 agent `energy` (a sample without it is refused as
/// `missing_voltage` / `missing_energy`). `position` is the
/// controlled point (the handle point for a unicycle). `power` is optional: without it an FW2
/// agent prices the energy row (6.36) with its power model at the last command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Telemetry {
    /// s, fleet clock, when the measurement was taken; ≥ 0.
    pub stamp: f64,
    /// m, position `[x, y]`.
    pub position: [f64; 2],
    /// rad, heading counter-clockwise from +x (unicycles); any finite value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<f64>,
    /// V, battery voltage (FW1); > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voltage: Option<f64>,
    /// J, energy consumed since the last full charge (FW2); ≥ 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy: Option<f64>,
    /// W, power drawn now, `P` of the energy row (6.36) (FW2); finite, ≥ 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub power: Option<f64>,
}

impl Validate for Telemetry {
    fn validate(&self) -> Result<(), WireError> {
        stamp(self.stamp)?;
        position(["position[0]", "position[1]"], self.position)?;
        if let Some(h) = self.heading {
            finite("heading", h)?;
        }
        if let Some(v) = self.voltage {
            positive("voltage", v)?;
        }
        if let Some(e) = self.energy {
            non_negative("energy", e)?;
        }
        if let Some(p) = self.power {
            non_negative("power", p)?;
        }
        Ok(())
    }
}

/// Key `robot/<robot>/nominal`, written by the mission controller: the velocity it would like,
/// `u_nom`.
///
/// ```json
/// {"stamp": 12.5, "u": [0.5, 0.0]}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Nominal {
    /// s, fleet clock; ≥ 0.
    pub stamp: f64,
    /// m/s, nominal velocity `[u_x, u_y]`; each within ±[`MAX_ABS_SPEED`].
    pub u: [f64; 2],
}

impl Validate for Nominal {
    fn validate(&self) -> Result<(), WireError> {
        stamp(self.stamp)?;
        velocity(["u[0]", "u[1]"], self.u)
    }
}

/// What produced a [`Command`]. JSON: `"filtered"`, `"passed"`, `"fallback_return"`, `"hold"`,
/// `"lost_stop"`, `"lost_return"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandMode {
    /// The safety filter changed the nominal command (some constraint active).
    Filtered,
    /// The nominal command was already safe and passes unchanged.
    Passed,
    /// The straight return to the station at the fastest admissible speed: the robot is short
    /// of energy, or the QP failed even after relaxing coordination.
    FallbackReturn,
    /// Inside the station, charging: hold still.
    Hold,
    /// The robot's input (telemetry) is missing, stale or implausible: stop.
    LostStop,
    /// The robot's input is missing, stale or implausible: straight return from the last
    /// known position (`control.on_telemetry_loss = "straight_return"`).
    LostReturn,
}

impl CommandMode {
    /// Every mode.
    pub const ALL: [CommandMode; 6] = [
        CommandMode::Filtered,
        CommandMode::Passed,
        CommandMode::FallbackReturn,
        CommandMode::Hold,
        CommandMode::LostStop,
        CommandMode::LostReturn,
    ];

    /// The snake_case name, as in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            CommandMode::Filtered => "filtered",
            CommandMode::Passed => "passed",
            CommandMode::FallbackReturn => "fallback_return",
            CommandMode::Hold => "hold",
            CommandMode::LostStop => "lost_stop",
            CommandMode::LostReturn => "lost_return",
        }
    }
}

/// Key `robot/<robot>/command`, written by the agent: the safe command.
///
/// ```json
/// {"stamp": 12.5, "telemetry_stamp": 12.48, "valid_until": 13.0, "u": [0.4, 0.1],
///  "v": 0.41, "omega": 0.2, "mode": "filtered"}
/// ```
///
/// The robot stack must stop once its fleet clock passes `valid_until` without a newer
/// command: a frozen or crashed agent then leaves a stopped robot, not one driving on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Command {
    /// s, fleet clock, when the command was computed; ≥ 0.
    pub stamp: f64,
    /// s, fleet clock, the `stamp` of the telemetry this command answers; absent when it
    /// answers none (no telemetry, or the last one is stale).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub telemetry_stamp: Option<f64>,
    /// s, fleet clock, after which the command is void and the robot must stop; ≥ `stamp`.
    pub valid_until: f64,
    /// m/s, safe velocity `[u_x, u_y]`; each within ±[`MAX_ABS_SPEED`].
    pub u: [f64; 2],
    /// m/s, forward speed for unicycle robots; within ±[`MAX_ABS_SPEED`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v: Option<f64>,
    /// rad/s, turn rate for unicycle robots; within ±[`MAX_ABS_OMEGA`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omega: Option<f64>,
    /// What produced the command.
    pub mode: CommandMode,
}

impl Command {
    /// Whether the command still holds at fleet time `now`.
    pub fn is_valid_at(&self, now: f64) -> bool {
        now <= self.valid_until
    }
}

impl Validate for Command {
    fn validate(&self) -> Result<(), WireError> {
        stamp(self.stamp)?;
        if let Some(t) = self.telemetry_stamp {
            stamp(t)?;
        }
        finite("valid_until", self.valid_until)?;
        if self.valid_until < self.stamp {
            return Err(invalid(
                "valid_until",
                format!(
                    "{} s is before the command's stamp {} s",
                    self.valid_until, self.stamp
                ),
            ));
        }
        velocity(["u[0]", "u[1]"], self.u)?;
        if let Some(v) = self.v {
            bounded("v", v, MAX_ABS_SPEED, "m/s")?;
        }
        if let Some(w) = self.omega {
            bounded("omega", w, MAX_ABS_OMEGA, "rad/s")?;
        }
        Ok(())
    }
}

/// Key `robot/<robot>/path`, written by the path planner (FW2): the path back to the station,
/// from near the robot to the station.
///
/// ```json
/// {"stamp": 12.5, "waypoints": [[3.0, -4.0], [1.0, -1.0], [0.0, 0.0]]}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathMsg {
    /// s, fleet clock, when the path was planned; ≥ 0.
    pub stamp: f64,
    /// m, waypoints `[x, y]`, [`MIN_PATH_WAYPOINTS`] to [`MAX_PATH_WAYPOINTS`] of them; each
    /// coordinate within ±[`MAX_ABS_POSITION`].
    pub waypoints: Vec<[f64; 2]>,
}

impl Validate for PathMsg {
    fn validate(&self) -> Result<(), WireError> {
        stamp(self.stamp)?;
        let n = self.waypoints.len();
        if !(MIN_PATH_WAYPOINTS..=MAX_PATH_WAYPOINTS).contains(&n) {
            return Err(invalid(
                "waypoints",
                format!("{n} waypoints, expected {MIN_PATH_WAYPOINTS} to {MAX_PATH_WAYPOINTS}"),
            ));
        }
        for (i, p) in self.waypoints.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(WireError::NonFinite { field: "waypoints" });
            }
            if p[0].abs() > MAX_ABS_POSITION || p[1].abs() > MAX_ABS_POSITION {
                return Err(invalid(
                    "waypoints",
                    format!(
                        "waypoint {i} ({}, {}) beyond ±{MAX_ABS_POSITION:e} m",
                        p[0], p[1]
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn sample() -> Estimate {
        Estimate {
            robot: RobotId::new("r1").expect("valid id"),
            seq: 42,
            incarnation: 0xDEAD_BEEF_0000_0001,
            stamp: 12.5,
            position: [3.0, -4.0],
            voltage: 7.9,
            v_m: 7.4,
            t_a: 310.2,
            phase: Phase::Mission,
            discharge: Discharge {
                v0: 8.1,
                k_b: 1.1911,
                k_e: 0.0012,
                v_lb: 7.2,
            },
        }
    }

    /// Every float field of an estimate, by the name `NonFinite` uses.
    fn float_field<'a>(e: &'a mut Estimate, name: &str) -> &'a mut f64 {
        match name {
            "stamp" => &mut e.stamp,
            "position[0]" => &mut e.position[0],
            "position[1]" => &mut e.position[1],
            "voltage" => &mut e.voltage,
            "v_m" => &mut e.v_m,
            "t_a" => &mut e.t_a,
            "discharge.v0" => &mut e.discharge.v0,
            "discharge.k_b" => &mut e.discharge.k_b,
            "discharge.k_e" => &mut e.discharge.k_e,
            "discharge.v_lb" => &mut e.discharge.v_lb,
            other => panic!("no field {other}"),
        }
    }

    const FLOAT_FIELDS: [&str; 10] = [
        "stamp",
        "position[0]",
        "position[1]",
        "voltage",
        "v_m",
        "t_a",
        "discharge.v0",
        "discharge.k_b",
        "discharge.k_e",
        "discharge.v_lb",
    ];

    #[test]
    fn round_trip() {
        let e = sample();
        e.validate().expect("sample is valid");
        let bytes = encode(&e);
        assert_eq!(bytes[0], 1, "version first, varint 1");
        assert_eq!(decode(&bytes).expect("decodes"), e);
        assert_eq!(try_encode(&e).expect("valid"), bytes);
        assert_eq!(peek_version(&bytes).expect("version"), 1);
    }

    #[test]
    fn encode_into_reuses_and_clears() {
        let e = sample();
        let mut buf = vec![9u8; 500];
        encode_into(&e, &mut buf);
        assert_eq!(buf, encode(&e));
        let cap = buf.capacity();
        encode_into(&e, &mut buf);
        assert_eq!(buf, encode(&e));
        assert_eq!(buf.capacity(), cap);
    }

    #[test]
    fn layout_is_as_documented() {
        let e = sample();
        let bytes = encode(&e);
        // version 1, string length 2, "r1", seq 42, incarnation, then the floats.
        assert_eq!(&bytes[..5], &[1, 2, b'r', b'1', 42]);
        // 0xDEADBEEF00000001 >= 2^63 needs 10 varint bytes.
        let floats_start = 5 + 10;
        assert_eq!(
            &bytes[floats_start..floats_start + 8],
            &12.5f64.to_le_bytes()
        );
        // stamp 8, position 16, voltage/v_m/t_a 24, phase 1, discharge 32.
        assert_eq!(bytes.len(), floats_start + 8 + 16 + 24 + 1 + 32);
        assert_eq!(
            &bytes[bytes.len() - 32..bytes.len() - 24],
            &8.1f64.to_le_bytes()
        );
        assert_eq!(bytes[bytes.len() - 33], 0, "phase mission = 0");
    }

    #[test]
    fn other_versions_are_refused() {
        let mut bytes = encode(&sample());
        bytes[0] = 2;
        assert_eq!(
            decode(&bytes),
            Err(WireError::Version {
                found: 2,
                expected: 1
            })
        );
        bytes[0] = 0;
        assert_eq!(
            decode(&bytes),
            Err(WireError::Version {
                found: 0,
                expected: 1
            })
        );
        // A version that does not fit a u16 is malformed.
        assert!(matches!(
            decode(&[0xFF, 0xFF, 0xFF, 0x01]),
            Err(WireError::Malformed(_))
        ));
        assert!(matches!(decode(&[]), Err(WireError::Malformed(_))));
    }

    #[test]
    fn trailing_bytes_are_refused() {
        let mut bytes = encode(&sample());
        bytes.push(0);
        assert_eq!(decode(&bytes), Err(WireError::TrailingBytes { count: 1 }));
        bytes.extend_from_slice(&[1, 2, 3]);
        assert_eq!(decode(&bytes), Err(WireError::TrailingBytes { count: 4 }));
    }

    #[test]
    fn non_finite_fields_are_named() {
        for field in FLOAT_FIELDS {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut e = sample();
                *float_field(&mut e, field) = bad;
                let expected = Err(WireError::NonFinite { field });
                assert_eq!(e.validate(), expected, "{field} = {bad}");
                assert_eq!(decode(&encode(&e)).map(drop), expected, "{field} = {bad}");
                assert_eq!(try_encode(&e).map(drop), expected);
            }
        }
    }

    #[test]
    fn nan_is_reported_before_range_errors() {
        let mut e = sample();
        e.voltage = -1.0;
        e.discharge.k_e = f64::NAN;
        assert_eq!(
            e.validate(),
            Err(WireError::NonFinite {
                field: "discharge.k_e"
            })
        );
    }

    #[test]
    fn impossible_values_are_refused() {
        let cases: Vec<(&str, f64)> = vec![
            ("voltage", 0.0),
            ("voltage", -7.9),
            ("v_m", 0.0),
            ("v_m", -1.0),
            ("stamp", -0.001),
            ("position[0]", 1e6 + 1.0),
            ("position[1]", -2e6),
            ("t_a", 1e9 + 1.0),
            ("t_a", -1e10),
            ("discharge.v0", 0.0),
            ("discharge.k_b", -1.0),
            ("discharge.k_e", 0.0),
            ("discharge.v_lb", -7.2),
            ("discharge.v_lb", 8.1), // = v0
            ("discharge.v_lb", 6.9), // < v0 - k_b
            ("discharge.v0", 9.5),   // v_lb 7.2 <= 9.5 - 1.1911
        ];
        for (field, value) in cases {
            let mut e = sample();
            *float_field(&mut e, field) = value;
            let err = e.validate().expect_err("accepted an impossible value");
            let reported = match &err {
                WireError::Invalid { field, .. } => *field,
                other => panic!("{field} = {value}: unexpected {other:?}"),
            };
            let expected = if field == "discharge.v0" && value > 0.0 {
                "discharge.v_lb"
            } else {
                field
            };
            assert_eq!(reported, expected, "{field} = {value}: {err}");
            assert_eq!(decode(&encode(&e)), Err(err));
        }
    }

    #[test]
    fn edge_values_are_accepted() {
        let mut e = sample();
        e.stamp = 0.0;
        e.position = [1e6, -1e6];
        e.t_a = -1e9;
        e.voltage = 1e-9;
        e.phase = Phase::Charging;
        e.seq = u64::MAX;
        e.incarnation = 0;
        assert_eq!(decode(&encode(&e)).expect("valid"), e);
    }

    #[test]
    fn invalid_robot_id_is_an_id_error() {
        // Hand-craft a body with the id "a/b".
        let e = sample();
        let mut bytes = encode(&e);
        assert_eq!(&bytes[1..4], &[2, b'r', b'1']);
        bytes.splice(1..4, [3, b'a', b'/', b'b']);
        match decode(&bytes) {
            Err(WireError::Id(err)) => assert_eq!(err.id, "a/b"),
            other => panic!("unexpected {other:?}"),
        }
        // Invalid UTF-8 is malformed.
        let mut bytes = encode(&e);
        bytes[2] = 0xFF;
        assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
    }

    #[test]
    fn huge_length_prefixes_do_not_allocate_or_panic() {
        // version 1, then a string length of u64::MAX (10-byte varint), then a few bytes.
        let mut bytes = vec![1u8];
        bytes.extend_from_slice(&[0xFF; 9]);
        bytes.push(0x01);
        bytes.extend_from_slice(b"abc");
        assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
        // Length just above what is left.
        let e = sample();
        let mut bytes = encode(&e);
        bytes[1] = 0x7F;
        assert!(decode(&bytes).is_err());
        // Overlong varint (11 bytes).
        let mut bytes = vec![1u8];
        bytes.extend_from_slice(&[0x80; 10]);
        bytes.push(0x00);
        assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
    }

    #[test]
    fn unknown_phase_is_malformed() {
        let mut bytes = encode(&sample());
        let phase_at = bytes.len() - 33;
        bytes[phase_at] = 3;
        assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
    }

    #[test]
    fn json_round_trip_and_shape() {
        let e = sample();
        let v = to_json(&e);
        assert_eq!(v["schema"], 1);
        assert_eq!(v["robot"], "r1");
        assert_eq!(v["phase"], "mission");
        assert_eq!(v["discharge"]["k_b"], 1.1911);
        let bytes = serde_json::to_vec(&v).expect("serialise");
        assert_eq!(from_json(&bytes).expect("decodes"), e);
        assert_eq!(from_json_value(v).expect("decodes"), e);
    }

    #[test]
    fn json_is_strict() {
        let v = to_json(&sample());
        let mut extra = v.clone();
        extra["extra"] = 1.into();
        assert!(
            matches!(from_json_value(extra), Err(WireError::Malformed(m)) if m.contains("unknown field"))
        );
        let mut extra = v.clone();
        extra["discharge"]["k_x"] = 1.into();
        assert!(matches!(
            from_json_value(extra),
            Err(WireError::Malformed(_))
        ));
        let mut missing = v.clone();
        missing
            .as_object_mut()
            .expect("object")
            .remove("incarnation");
        assert!(matches!(
            from_json_value(missing),
            Err(WireError::Malformed(_))
        ));
        let mut v2 = v.clone();
        v2["schema"] = 2.into();
        assert_eq!(
            from_json_value(v2),
            Err(WireError::Version {
                found: 2,
                expected: 1
            })
        );
        let mut bad_id = v.clone();
        bad_id["robot"] = "a b".into();
        assert!(matches!(from_json_value(bad_id), Err(WireError::Id(_))));
        let mut bad_phase = v.clone();
        bad_phase["phase"] = "Mission".into();
        assert!(matches!(
            from_json_value(bad_phase),
            Err(WireError::Malformed(_))
        ));
        let mut neg = v.clone();
        neg["voltage"] = (-1.0).into();
        assert!(matches!(
            from_json_value(neg),
            Err(WireError::Invalid {
                field: "voltage",
                ..
            })
        ));
        let mut null = v.clone();
        null["t_a"] = serde_json::Value::Null;
        assert!(matches!(
            from_json_value(null),
            Err(WireError::Malformed(_))
        ));
        let text = serde_json::to_string(&v).expect("serialise");
        assert!(from_json(format!("{text} x").as_bytes()).is_err());
        assert!(from_json(text.replace("7.9", "NaN").as_bytes()).is_err());
        assert!(from_json(text.replace("7.9", "1e400").as_bytes()).is_err());
    }

    #[test]
    fn telemetry_examples() {
        let t: Telemetry = decode_json(
            br#"{"stamp": 12.5, "position": [3.0, -4.0], "heading": 0.3, "voltage": 7.9}"#,
        )
        .expect("valid");
        assert_eq!(t.voltage, Some(7.9));
        assert_eq!(t.energy, None);
        let t: Telemetry =
            decode_json(br#"{"stamp": 0, "position": [0, 0], "energy": 10.0, "voltage": null}"#)
                .expect("valid");
        assert_eq!(t.energy, Some(10.0));
        let bytes = encode_json(&t).expect("valid");
        assert_eq!(
            std::str::from_utf8(&bytes).expect("utf-8"),
            r#"{"stamp":0.0,"position":[0.0,0.0],"energy":10.0}"#
        );
        assert_eq!(decode_json::<Telemetry>(&bytes).expect("valid"), t);

        // Which of voltage and energy is required depends on the framework: the agent decides.
        let bare: Telemetry =
            decode_json(br#"{"stamp": 1, "position": [0, 0]}"#).expect("well-formed");
        assert_eq!((bare.voltage, bare.energy), (None, None));
        assert!(matches!(
            decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0], "voltage": 7, "x": 1}"#),
            Err(WireError::Malformed(_))
        ));
        assert!(matches!(
            decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0], "voltage": -7}"#),
            Err(WireError::Invalid {
                field: "voltage",
                ..
            })
        ));
        assert!(matches!(
            decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0], "energy": -7}"#),
            Err(WireError::Invalid {
                field: "energy",
                ..
            })
        ));
        assert!(matches!(
            decode_json::<Telemetry>(br#"{"stamp": -1, "position": [0, 0], "voltage": 7}"#),
            Err(WireError::Invalid { field: "stamp", .. })
        ));
        assert!(matches!(
            decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0, 0], "voltage": 7}"#),
            Err(WireError::Malformed(_))
        ));
        let mut t = Telemetry {
            stamp: 1.0,
            position: [0.0, 0.0],
            heading: Some(f64::NAN),
            voltage: Some(7.0),
            energy: None,
            power: None,
        };
        assert_eq!(t.validate(), Err(WireError::NonFinite { field: "heading" }));
        assert_eq!(
            encode_json(&t),
            Err(WireError::NonFinite { field: "heading" })
        );
        t.heading = None;
        t.position[1] = f64::INFINITY;
        assert_eq!(
            t.validate(),
            Err(WireError::NonFinite {
                field: "position[1]"
            })
        );
        t.position[1] = 0.0;
        t.voltage = Some(f64::NAN);
        assert_eq!(t.validate(), Err(WireError::NonFinite { field: "voltage" }));
        t.voltage = None;
        t.energy = Some(f64::INFINITY);
        assert_eq!(t.validate(), Err(WireError::NonFinite { field: "energy" }));
        t.energy = Some(1.0);
        t.power = Some(f64::NAN);
        assert_eq!(t.validate(), Err(WireError::NonFinite { field: "power" }));
        t.power = Some(-1.0);
        assert!(matches!(
            t.validate(),
            Err(WireError::Invalid { field: "power", .. })
        ));
        t.power = Some(40.0);
        let bytes = encode_json(&t).expect("valid");
        assert!(std::str::from_utf8(&bytes)
            .expect("utf-8")
            .ends_with(r#""energy":1.0,"power":40.0}"#));
        assert_eq!(decode_json::<Telemetry>(&bytes).expect("valid"), t);
        t.power = None;
        t.stamp = f64::NAN;
        assert_eq!(t.validate(), Err(WireError::NonFinite { field: "stamp" }));
    }

    #[test]
    fn nominal_examples() {
        let n: Nominal = decode_json(br#"{"stamp": 12.5, "u": [0.5, 0.0]}"#).expect("valid");
        assert_eq!(n.u, [0.5, 0.0]);
        assert!(matches!(
            decode_json::<Nominal>(br#"{"stamp": 12.5, "u": [0.5, 0.0], "v": 1}"#),
            Err(WireError::Malformed(_))
        ));
        assert!(matches!(
            decode_json::<Nominal>(br#"{"stamp": 12.5, "u": [5000, 0.0]}"#),
            Err(WireError::Invalid { field: "u[0]", .. })
        ));
        let n = Nominal {
            stamp: 1.0,
            u: [0.0, f64::NAN],
        };
        assert_eq!(n.validate(), Err(WireError::NonFinite { field: "u[1]" }));
    }

    #[test]
    fn command_examples() {
        let c: Command = decode_json(
            br#"{"stamp": 12.5, "telemetry_stamp": 12.48, "valid_until": 13.0, "u": [0.4, 0.1], "v": 0.41, "omega": 0.2, "mode": "filtered"}"#,
        )
        .expect("valid");
        assert_eq!(c.mode, CommandMode::Filtered);
        assert_eq!(c.telemetry_stamp, Some(12.48));
        assert!(c.is_valid_at(13.0) && !c.is_valid_at(13.01));
        for mode in CommandMode::ALL {
            let text = mode.as_str();
            let json =
                format!(r#"{{"stamp": 1, "valid_until": 2, "u": [0, 0], "mode": "{text}"}}"#);
            let c: Command = decode_json(json.as_bytes()).expect("valid");
            assert_eq!(c.mode, mode);
            assert_eq!(
                serde_json::to_value(mode).expect("serialise"),
                serde_json::Value::from(text)
            );
        }
        assert!(matches!(
            decode_json::<Command>(
                br#"{"stamp": 1, "valid_until": 2, "u": [0, 0], "mode": "stop"}"#
            ),
            Err(WireError::Malformed(_))
        ));
        assert!(matches!(
            decode_json::<Command>(br#"{"stamp": 1, "u": [0, 0], "mode": "hold"}"#),
            Err(WireError::Malformed(_))
        ));
        assert!(matches!(
            decode_json::<Command>(
                br#"{"stamp": 2, "valid_until": 1, "u": [0, 0], "mode": "hold"}"#
            ),
            Err(WireError::Invalid {
                field: "valid_until",
                ..
            })
        ));
        let mut c = Command {
            stamp: 1.0,
            telemetry_stamp: None,
            valid_until: 1.5,
            u: [0.0, 0.0],
            v: Some(f64::NAN),
            omega: None,
            mode: CommandMode::Passed,
        };
        assert_eq!(c.validate(), Err(WireError::NonFinite { field: "v" }));
        c.v = None;
        c.omega = Some(f64::NEG_INFINITY);
        assert_eq!(c.validate(), Err(WireError::NonFinite { field: "omega" }));
        c.omega = Some(1e4);
        assert!(matches!(
            c.validate(),
            Err(WireError::Invalid { field: "omega", .. })
        ));
        c.omega = None;
        let bytes = encode_json(&c).expect("valid");
        assert_eq!(
            std::str::from_utf8(&bytes).expect("utf-8"),
            r#"{"stamp":1.0,"valid_until":1.5,"u":[0.0,0.0],"mode":"passed"}"#
        );
    }

    #[test]
    fn path_examples() {
        let p: PathMsg =
            decode_json(br#"{"stamp": 12.5, "waypoints": [[3.0, -4.0], [1.0, -1.0], [0, 0]]}"#)
                .expect("valid");
        assert_eq!(p.waypoints.len(), 3);
        assert!(matches!(
            decode_json::<PathMsg>(br#"{"stamp": 12.5, "waypoints": [[3.0, -4.0]]}"#),
            Err(WireError::Invalid {
                field: "waypoints",
                ..
            })
        ));
        let mut p = PathMsg {
            stamp: 0.0,
            waypoints: vec![[0.0, 0.0]; MAX_PATH_WAYPOINTS],
        };
        p.validate().expect("1024 waypoints are fine");
        p.waypoints.push([0.0, 0.0]);
        assert!(matches!(
            p.validate(),
            Err(WireError::Invalid {
                field: "waypoints",
                ..
            })
        ));
        p.waypoints.truncate(2);
        p.waypoints[1] = [f64::NAN, 0.0];
        assert_eq!(
            p.validate(),
            Err(WireError::NonFinite { field: "waypoints" })
        );
        p.waypoints[1] = [0.0, 2e6];
        assert!(matches!(
            p.validate(),
            Err(WireError::Invalid {
                field: "waypoints",
                ..
            })
        ));
    }

    #[test]
    fn ageing() {
        let e = sample();
        assert_eq!(e.t_a_at(e.stamp), e.t_a);
        assert!((e.t_a_at(e.stamp + 10.0) - (e.t_a - 10.0)).abs() < 1e-12);
        assert_eq!(e.position_vec(), crate::Vec2::new(3.0, -4.0));
    }
}
