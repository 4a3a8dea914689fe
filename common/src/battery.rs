//! Battery models: the exponential discharge of chapter 5 and the linear model of chapter 4.
//!
//! All parameters are validated at construction; a model that exists is a model whose
//! formulas are defined (no `ln` of a non-positive number for any voltage above the floor).

use serde::{Deserialize, Serialize};

use crate::check::{finite, positive, ValueError};

/// Why a set of battery parameters was refused. Every variant names the parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BatteryError {
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error(
        "`v_lb` = {v_lb} V must exceed the model floor `v0 - k_b` = {floor} V \
         (the exponential model never discharges below v0 - k_b)"
    )]
    LowerBoundBelowFloor { v_lb: f64, floor: f64 },
    #[error("`v_lb` = {v_lb} V must be below the full voltage `v0` = {v0} V")]
    LowerBoundAboveFull { v_lb: f64, v0: f64 },
    #[error("`e_lb` = {e_lb} must be below `e_max` = {e_max}")]
    LinearBoundsInverted { e_lb: f64, e_max: f64 },
    #[error(
        "voltage `{name}` = {value} V is at or below the model floor v0 - k_b = {floor} V, \
         where arrival times are undefined"
    )]
    VoltageBelowFloor {
        name: &'static str,
        value: f64,
        floor: f64,
    },
}

/// A robot's discharge model (5.6) with its lower bound `V_lb`: the thesis's parameter tables,
/// what an estimate advertises (so the station can compute capacity, (5.38)–(5.41)), a
/// scenario's `[battery]` and the station's `[capacity_discharge]`.
///
/// Valid parameters (checked by the wire's `Validate`, and by [`ExponentialBattery::new`] with
/// [`ExponentialBattery::check_lower_bound`]): all finite and > 0, and `v0 − k_b < v_lb < v0`.
/// Decoding is strict (every field required, none unknown); a config that lets fields default
/// to a table says so where it embeds this type.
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

/// Table 5.1 (the coverage campaign, and the defaults): `V0` 8.1 V, `k_b` 1.1911 V,
/// `k_e` 0.0012 1/s, `V_lb` 7.2 V.
pub const TABLE_5_1: Discharge = Discharge {
    v0: 8.1,
    k_b: 1.1911,
    k_e: 0.0012,
    v_lb: 7.2,
};

/// Table 5.2 (the random walk): Table 5.1 with `k_e` 0.00195 1/s.
pub const TABLE_5_2: Discharge = Discharge {
    k_e: 0.00195,
    ..TABLE_5_1
};

/// Some of a [`Discharge`]'s parameters, the rest to come from a base: a what-if query, the
/// capacity calculator's flags, a scenario's partial `[battery]` table.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DischargeOverrides {
    /// V, `V0`.
    pub v0: Option<f64>,
    /// V, `k_b`.
    pub k_b: Option<f64>,
    /// 1/s, `k_e`.
    pub k_e: Option<f64>,
    /// V, `V_lb`.
    pub v_lb: Option<f64>,
}

impl DischargeOverrides {
    /// Nothing given.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// Every parameter given: the discharge they make, without a base.
    pub fn complete(&self) -> Option<Discharge> {
        Some(Discharge {
            v0: self.v0?,
            k_b: self.k_b?,
            k_e: self.k_e?,
            v_lb: self.v_lb?,
        })
    }

    /// `base` with the given parameters replaced.
    pub fn over(&self, base: Discharge) -> Discharge {
        Discharge {
            v0: self.v0.unwrap_or(base.v0),
            k_b: self.k_b.unwrap_or(base.k_b),
            k_e: self.k_e.unwrap_or(base.k_e),
            v_lb: self.v_lb.unwrap_or(base.v_lb),
        }
    }
}

impl Discharge {
    /// The model of one of the thesis's tables (which are valid).
    pub fn battery(&self) -> ExponentialBattery {
        ExponentialBattery::new(self.v0, self.k_b, self.k_e).expect("the thesis's tables are valid")
    }

    /// The model, validated (a [`Discharge`] read from a file or the network may be invalid).
    pub fn build(&self) -> Result<ExponentialBattery, BatteryError> {
        ExponentialBattery::new(self.v0, self.k_b, self.k_e)
    }

    /// The model without its lower bound, as an agent's `[model.battery]` carries it.
    pub fn settings(&self) -> BatterySettings {
        BatterySettings {
            v0: self.v0,
            k_b: self.k_b,
            k_e: self.k_e,
        }
    }

    /// The table's `V0` and `k_b` with another `k_e`, validated.
    pub fn with_k_e(&self, k_e: f64) -> Result<ExponentialBattery, BatteryError> {
        ExponentialBattery::new(self.v0, self.k_b, k_e)
    }
}

/// The exponential model's parameters as configuration: the agent's `[model.battery]` (the
/// conservative model its filter uses) and the simulated robot's `[battery]` (its truth).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatterySettings {
    /// V, full voltage `V0`. Default 8.1 (Table 5.1).
    pub v0: f64,
    /// V, amplitude `k_b`. Default 1.1911 (Table 5.1).
    pub k_b: f64,
    /// 1/s, rate `k_e`. Default 0.0012 (Table 5.1).
    pub k_e: f64,
}

impl Default for BatterySettings {
    fn default() -> Self {
        Self {
            v0: TABLE_5_1.v0,
            k_b: TABLE_5_1.k_b,
            k_e: TABLE_5_1.k_e,
        }
    }
}

impl BatterySettings {
    /// The validated model.
    pub fn build(&self) -> Result<ExponentialBattery, BatteryError> {
        ExponentialBattery::new(self.v0, self.k_b, self.k_e)
    }
}

impl From<ExponentialBattery> for BatterySettings {
    fn from(b: ExponentialBattery) -> Self {
        Self {
            v0: b.v0(),
            k_b: b.k_b(),
            k_e: b.k_e(),
        }
    }
}

/// Exponential discharge model (5.6): `V(t) = V0 + k_b (e^{-k_e (t - t0)} - 1)`,
/// so `V̇ = k_e (V0 - V - k_b)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExponentialBattery {
    v0: f64,
    k_b: f64,
    k_e: f64,
}

impl ExponentialBattery {
    /// `v0`: full voltage, V. `k_b`: voltage span of the model, V. `k_e`: discharge rate, 1/s.
    pub fn new(v0: f64, k_b: f64, k_e: f64) -> Result<Self, BatteryError> {
        Ok(Self {
            v0: positive("v0", v0)?,
            k_b: positive("k_b", k_b)?,
            k_e: positive("k_e", k_e)?,
        })
    }

    pub fn v0(&self) -> f64 {
        self.v0
    }
    pub fn k_b(&self) -> f64 {
        self.k_b
    }
    pub fn k_e(&self) -> f64 {
        self.k_e
    }

    /// The asymptote `V0 - k_b` the model approaches but never reaches.
    pub fn floor(&self) -> f64 {
        self.v0 - self.k_b
    }

    /// Check that `v_lb` is a usable lower bound for this battery: `V0 - k_b < v_lb < V0`.
    pub fn check_lower_bound(&self, v_lb: f64) -> Result<f64, BatteryError> {
        positive("v_lb", v_lb)?;
        if v_lb <= self.floor() {
            return Err(BatteryError::LowerBoundBelowFloor {
                v_lb,
                floor: self.floor(),
            });
        }
        if v_lb >= self.v0 {
            return Err(BatteryError::LowerBoundAboveFull { v_lb, v0: self.v0 });
        }
        Ok(v_lb)
    }

    /// Check that a measured or target voltage lies above the floor, naming it otherwise.
    pub fn check_voltage(&self, name: &'static str, v: f64) -> Result<f64, BatteryError> {
        finite(name, v)?;
        if v <= self.floor() {
            return Err(BatteryError::VoltageBelowFloor {
                name,
                value: v,
                floor: self.floor(),
            });
        }
        Ok(v)
    }

    /// `V̇ = k_e (V0 - V - k_b)` (5.6).
    pub fn rate(&self, v: f64) -> f64 {
        self.k_e * (self.v0 - v - self.k_b)
    }

    /// Exact voltage after discharging for `dt` seconds from `v` (solution of (5.6)).
    pub fn discharge(&self, v: f64, dt: f64) -> f64 {
        self.floor() + (v - self.floor()) * (-self.k_e * dt).exp()
    }

    /// Full-discharge time from `V0` to `v_m` (5.19): `(1/k_e) ln(k_b / (k_b + v_m - V0))`.
    pub fn full_discharge_time(&self, v_m: f64) -> f64 {
        (self.k_b / (self.k_b + v_m - self.v0)).ln() / self.k_e
    }

    /// Arrival time (5.20): time left until the voltage falls from `v` to `v_m`,
    /// `(1/k_e) ln((k_b + v - V0) / (k_b + v_m - V0))`. Negative when `v < v_m`.
    pub fn arrival_time(&self, v: f64, v_m: f64) -> f64 {
        ((self.k_b + v - self.v0) / (self.k_b + v_m - self.v0)).ln() / self.k_e
    }

    /// Voltage needed to return from distance `d` at speed `v_r` to a station of radius
    /// `delta` (5.8): `Γ(D) = k_b (1 - e^{-(k_e/v_r)(D - δ)})`.
    pub fn return_voltage(&self, d: f64, delta: f64, v_r: f64) -> f64 {
        self.k_b * (1.0 - (-(self.k_e / v_r) * (d - delta)).exp())
    }

    /// `dΓ/dD = (k_b k_e / v_r) e^{-(k_e/v_r)(D - δ)}`, the gain on `Ḋ` in (5.31).
    pub fn return_voltage_slope(&self, d: f64, delta: f64, v_r: f64) -> f64 {
        self.k_b * self.k_e / v_r * (-(self.k_e / v_r) * (d - delta)).exp()
    }

    /// The `V_m` at which the arrival time is `t_a` seconds shorter than at `v_m_ref`
    /// when both start from the same voltage: inverse of (5.20) in `V_m`.
    /// `V0 - k_b + e^{k_e t}(k_b + v_m_ref - V0)`.
    pub fn v_m_for_advance(&self, v_m_ref: f64, advance: f64) -> f64 {
        self.floor() + (self.k_e * advance).exp() * (self.k_b + v_m_ref - self.v0)
    }
}

/// Linear battery model of chapter 4 (4.6): `Ė = -k_e` outside the station, `+k_ch` inside.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinearBattery {
    k_e: f64,
    k_ch: f64,
    e_max: f64,
    e_lb: f64,
}

/// The linear model's parameters as an estimate advertises them and a configuration gives
/// them: `k_e`, `k_ch` (V/s), `E_max`, `E_lb` (V). Plain numbers, checked by
/// [`LinearDischarge::build`] (a value read from a file or the network may be invalid).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearDischarge {
    /// V/s, discharge rate `k_e` outside the charging region.
    pub k_e: f64,
    /// V/s, charge rate `k_ch` inside it.
    pub k_ch: f64,
    /// V, full charge `E_max`.
    pub e_max: f64,
    /// V, lowest admissible charge `E_lb`.
    pub e_lb: f64,
}

impl LinearDischarge {
    /// The model, validated.
    pub fn build(&self) -> Result<LinearBattery, BatteryError> {
        LinearBattery::new(self.k_e, self.k_ch, self.e_max, self.e_lb)
    }
}

impl From<LinearBattery> for LinearDischarge {
    fn from(b: LinearBattery) -> Self {
        Self {
            k_e: b.k_e,
            k_ch: b.k_ch,
            e_max: b.e_max,
            e_lb: b.e_lb,
        }
    }
}

impl Default for LinearDischarge {
    /// Table 4.1.
    fn default() -> Self {
        TABLE_4_1.into()
    }
}

/// Table 4.1: `k_e` 0.012 V/s, `k_ch` 0.5 V/s, `E_max` 13.2 V, `E_lb` 10 V (the §4.5.1
/// simulation, seven robots).
pub const TABLE_4_1: LinearBattery = LinearBattery {
    k_e: 0.012,
    k_ch: 0.5,
    e_max: 13.2,
    e_lb: 10.0,
};

impl LinearBattery {
    /// `k_e`: discharge rate, `k_ch`: charge rate (units of E per second);
    /// `e_max`: full charge; `e_lb`: lowest admissible charge on arrival.
    pub fn new(k_e: f64, k_ch: f64, e_max: f64, e_lb: f64) -> Result<Self, BatteryError> {
        let s = Self {
            k_e: positive("k_e", k_e)?,
            k_ch: positive("k_ch", k_ch)?,
            e_max: positive("e_max", e_max)?,
            e_lb: positive("e_lb", e_lb)?,
        };
        if s.e_lb >= s.e_max {
            return Err(BatteryError::LinearBoundsInverted {
                e_lb: s.e_lb,
                e_max: s.e_max,
            });
        }
        Ok(s)
    }

    pub fn k_e(&self) -> f64 {
        self.k_e
    }
    pub fn k_ch(&self) -> f64 {
        self.k_ch
    }
    pub fn e_max(&self) -> f64 {
        self.e_max
    }
    pub fn e_lb(&self) -> f64 {
        self.e_lb
    }

    /// `Ė` (4.6): `-k_e` while discharging, `+k_ch` while charging.
    pub fn rate(&self, charging: bool) -> f64 {
        if charging {
            self.k_ch
        } else {
            -self.k_e
        }
    }

    /// Arrival time (4.12): `T_L ≈ (E - E_min) / k_e`.
    pub fn arrival_time(&self, e: f64, e_min: f64) -> f64 {
        (e - e_min) / self.k_e
    }

    /// Time to recharge from `e_lb` to `e_max`: the lower end of the window (4.39).
    pub fn recharge_time(&self) -> f64 {
        (self.e_max - self.e_lb) / self.k_ch
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table_5_1() -> ExponentialBattery {
        ExponentialBattery::new(8.1, 1.1911, 0.0012).expect("valid")
    }

    #[test]
    fn overrides_replace_only_what_they_give() {
        let none = DischargeOverrides::default();
        assert!(none.is_empty());
        assert_eq!(none.over(TABLE_5_1), TABLE_5_1);
        assert_eq!(none.complete(), None);
        let k_e = DischargeOverrides {
            k_e: Some(0.00195),
            ..none
        };
        assert_eq!(k_e.over(TABLE_5_1), TABLE_5_2);
        assert_eq!(k_e.complete(), None);
        let all = DischargeOverrides {
            v0: Some(8.19),
            k_b: Some(1.2411),
            k_e: Some(0.00193),
            v_lb: Some(7.2),
        };
        let fig_5_1 = all.complete().expect("every field given");
        assert_eq!(all.over(TABLE_5_1), fig_5_1);
        assert_eq!((fig_5_1.v0, fig_5_1.k_b), (8.19, 1.2411));
        let toml_err = serde_json::from_str::<DischargeOverrides>(r#"{"k_e": 0.1, "kb": 1}"#);
        assert!(toml_err.is_err(), "an unknown parameter is refused");
    }

    #[test]
    fn discharge_matches_closed_form() {
        let b = table_5_1();
        // V(t) = V0 + k_b (e^{-k_e t} - 1) from V0.
        let t = 300.0;
        let expected = 8.1 + 1.1911 * ((-0.0012f64 * t).exp() - 1.0);
        assert!((b.discharge(8.1, t) - expected).abs() < 1e-12);
        // Discharging in two halves equals discharging at once.
        let half = b.discharge(b.discharge(8.1, t / 2.0), t / 2.0);
        assert!((half - expected).abs() < 1e-12);
    }

    #[test]
    fn arrival_time_is_difference_of_full_discharge_times() {
        // (5.20) = T(V0, V_m) - T(V0, V).
        let b = table_5_1();
        let (v, v_m) = (7.9, 7.3);
        let lhs = b.arrival_time(v, v_m);
        let rhs = b.full_discharge_time(v_m) - b.full_discharge_time(v);
        assert!((lhs - rhs).abs() < 1e-9);
        // The discharge takes exactly that long.
        assert!((b.discharge(v, lhs) - v_m).abs() < 1e-9);
    }

    #[test]
    fn return_voltage_vanishes_at_the_station_edge() {
        let b = table_5_1();
        assert_eq!(b.return_voltage(0.3, 0.3, 0.1), 0.0);
        assert!(b.return_voltage(2.0, 0.3, 0.1) > 0.0);
        assert!(b.return_voltage(1e9, 0.3, 0.1) <= b.k_b());
    }

    #[test]
    fn advance_inverts_the_arrival_time() {
        let b = table_5_1();
        let v_m = b.v_m_for_advance(7.2, 100.0);
        let dt = b.arrival_time(8.0, 7.2) - b.arrival_time(8.0, v_m);
        assert!((dt - 100.0).abs() < 1e-9);
    }

    #[test]
    fn invalid_parameters_are_named() {
        assert_eq!(
            ExponentialBattery::new(8.1, 1.1911, 0.0),
            Err(BatteryError::Value(ValueError {
                name: "k_e",
                value: 0.0,
                rule: crate::check::POSITIVE,
            }))
        );
        assert!(matches!(
            ExponentialBattery::new(f64::NAN, 1.0, 0.1),
            Err(BatteryError::Value(ValueError { name: "v0", .. }))
        ));
        let b = table_5_1();
        assert!(matches!(
            b.check_lower_bound(6.5),
            Err(BatteryError::LowerBoundBelowFloor { .. })
        ));
        assert!(matches!(
            b.check_lower_bound(-1.0),
            Err(BatteryError::Value(ValueError { name: "v_lb", .. }))
        ));
        assert!(matches!(
            b.check_voltage("voltage", 6.0),
            Err(BatteryError::VoltageBelowFloor {
                name: "voltage",
                ..
            })
        ));
        assert!(matches!(
            LinearBattery::new(0.012, 0.5, 10.0, 13.2),
            Err(BatteryError::LinearBoundsInverted { .. })
        ));
    }
}
