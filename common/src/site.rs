//! The charging station's site: where it is, how large its charging region is, and how long a
//! robot charges there. One type for the agent's `[station]`, a scenario's `[station]` and
//! the simulated robot's dock.

use serde::{Deserialize, Serialize};

use crate::cbf::ChargingStation;
use crate::Vec2;

/// s, the charging time `T_ch` of Tables 5.1 and 5.2 (the default).
pub const TABLE_5_1_T_CH: f64 = 25.0;
/// s, the charging time `T_ch` of Table 5.3 (the three-drone experiment).
pub const TABLE_5_3_T_CH: f64 = 65.0;

/// The charging station (`[station]` of the agent, the scenarios and the simulated robot).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationSite {
    /// m, centre `x_c`. Default (0, 0), the arena's centre.
    pub center: [f64; 2],
    /// m, charging radius `δ`. Default 0.3.
    pub radius: f64,
    /// s, time held inside before the battery swap, `T_ch`. Default 25. The agent also uses it
    /// to schedule the initial `V_m` (`AgentParams::initial_v_m`).
    pub t_ch: f64,
}

impl Default for StationSite {
    fn default() -> Self {
        Self {
            center: [0.0, 0.0],
            radius: 0.3,
            t_ch: TABLE_5_1_T_CH,
        }
    }
}

impl StationSite {
    /// The barrier's view of the station: centre and charging radius `δ`.
    pub fn charging_station(&self) -> ChargingStation {
        ChargingStation {
            center: Vec2::new(self.center[0], self.center[1]),
            radius: self.radius,
        }
    }
}
