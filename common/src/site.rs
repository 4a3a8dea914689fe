//! The charging station's site: where it is, how large its charging region is, and how long a
//! robot charges there. One type for the agent's `[station]`, a scenario's `[station]` and
//! the simulated robot's dock.

use serde::{Deserialize, Serialize};

use crate::cbf::ChargingStation;
use crate::check::{finite, non_negative, positive, ValueError};
use crate::Vec2;

/// s, the charging time `T_ch` of Tables 5.1 and 5.2 (the default).
pub const TABLE_5_1_T_CH: f64 = 25.0;
/// s, the charging time `T_ch` of Table 5.3 (the three-drone experiment).
pub const TABLE_5_3_T_CH: f64 = 65.0;

/// s, the separation of arrivals `δ_t` of section 5.7's coverage campaign (Table 5.1's
/// fleet): the default of a scenario and of the station.
pub const COVERAGE_DELTA_T: f64 = 165.0;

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

/// The one rule for a charging time `T_ch`, s: finite and ≥ 0, the capacity formulas' domain
/// (0 is an instant swap). `name` is the field as its config spells it.
pub fn check_charging_time(name: &'static str, t_ch: f64) -> Result<f64, ValueError> {
    non_negative(name, t_ch)
}

impl StationSite {
    /// Check a `[station]` table: a finite centre, a radius > 0, [`check_charging_time`].
    pub fn validate(&self) -> Result<(), ValueError> {
        finite("station.center", self.center[0])?;
        finite("station.center", self.center[1])?;
        positive("station.radius", self.radius)?;
        check_charging_time("station.t_ch", self.t_ch)?;
        Ok(())
    }

    /// The barrier's view of the station: centre and charging radius `δ`.
    pub fn charging_station(&self) -> ChargingStation {
        ChargingStation {
            center: Vec2::new(self.center[0], self.center[1]),
            radius: self.radius,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_site_names_its_bad_field() {
        assert_eq!(StationSite::default().validate(), Ok(()));
        let bad = |site: StationSite| site.validate().expect_err("invalid").name;
        let d = StationSite::default();
        assert_eq!(bad(StationSite { radius: 0.0, ..d }), "station.radius");
        assert_eq!(bad(StationSite { t_ch: -1.0, ..d }), "station.t_ch");
        assert_eq!(
            bad(StationSite {
                center: [f64::NAN, 0.0],
                ..d
            }),
            "station.center"
        );
        // An instant swap is a valid site.
        assert_eq!(StationSite { t_ch: 0.0, ..d }.validate(), Ok(()));
    }
}
