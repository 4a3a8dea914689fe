//! The robot I/O payloads (JSON): telemetry, nominal velocity, command, path.

use super::*;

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
