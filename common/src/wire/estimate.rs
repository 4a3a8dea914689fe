//! The gossiped arrival estimate: postcard encoding, strict decoding and its JSON form.

use super::model::model_finite;
use super::*;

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

impl Validate for Discharge {
    fn validate(&self) -> Result<(), WireError> {
        model_finite(&DischargeModel::Exponential(*self))?;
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
    /// V, battery voltage at `stamp` (the charge `E` with the linear model); > 0.
    pub voltage: f64,
    /// V, target arrival voltage `V_m` (`E_min` with the linear model); > 0.
    pub v_m: f64,
    /// s, arrival time `T_a` (5.20) at `stamp` (`T_L` (4.12) with the linear model); may be
    /// negative (the voltage is already below `V_m`); within ±[`MAX_ABS_T_A`].
    pub t_a: f64,
    /// What the robot is doing.
    pub phase: Phase,
    /// The robot's battery model, which says how to read the numbers above.
    pub discharge: DischargeModel,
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
        model_finite(&self.discharge)?;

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
pub(super) struct Body<'a> {
    robot: &'a str,
    seq: u64,
    incarnation: u64,
    stamp: f64,
    position: [f64; 2],
    voltage: f64,
    v_m: f64,
    t_a: f64,
    phase: Phase,
    discharge: DischargeModel,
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

pub(super) fn malformed(e: impl std::fmt::Display) -> WireError {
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
/// {"schema": 2, "robot": "r1", "seq": 42, "incarnation": 17, "stamp": 12.5,
///  "position": [3.0, -4.0], "voltage": 7.9, "v_m": 7.4, "t_a": 310.2, "phase": "mission",
///  "discharge": {"exponential": {"v0": 8.1, "k_b": 1.1911, "k_e": 0.0012, "v_lb": 7.2}}}
/// ```
///
/// A linear-battery robot's `discharge` is `{"linear": {"k_e": 0.012, "k_ch": 0.5,
/// "e_max": 13.2, "e_lb": 10.0}}`, and its `voltage`, `v_m`, `t_a` are `E`, `E_min`, `T_L`.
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
    /// Battery model: `{"exponential": {v0 V, k_b V, k_e 1/s, v_lb V}}` or
    /// `{"linear": {k_e V/s, k_ch V/s, e_max V, e_lb V}}`.
    pub discharge: DischargeModel,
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

/// The JSON form of `estimate` ([`EstimateJson`], with `"schema"` [`ESTIMATE_SCHEMA_VERSION`]). A non-finite number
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
