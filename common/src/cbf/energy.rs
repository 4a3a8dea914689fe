//! The energy-sufficiency barrier `h_s` (5.7)–(5.9) with a moving `V_m` (5.31).

use super::{Barrier, CbfError};
use crate::battery::ExponentialBattery;
use crate::check::{finite, positive};
use crate::Vec2;
use serde::{Deserialize, Serialize};

/// A charging station: centre `x_c` (m) and charging radius `δ` (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChargingStation {
    pub center: Vec2,
    pub radius: f64,
}

impl ChargingStation {
    pub fn new(center: Vec2, radius: f64) -> Result<Self, CbfError> {
        finite("station.center.x", center.x)?;
        finite("station.center.y", center.y)?;
        positive("station.radius", radius)?;
        Ok(Self { center, radius })
    }

    /// `D = ‖x − x_c‖`.
    pub fn distance(&self, x: Vec2) -> f64 {
        (x - self.center).norm()
    }

    /// Inside the charging region, `D ≤ δ`.
    pub fn contains(&self, x: Vec2) -> bool {
        self.distance(x) <= self.radius
    }

    /// Unit vector from the station centre to `x`, `(x − x_c)/D`; `None` at the centre.
    pub fn outward(&self, x: Vec2) -> Option<Vec2> {
        let r = x - self.center;
        let d = r.norm();
        (d > f64::EPSILON * (1.0 + self.center.norm())).then(|| r / d)
    }

    /// The straight return at speed `v_r`: `u = −v_r (x − x_c)/D`.
    pub fn straight_return(&self, x: Vec2, v_r: f64) -> Vec2 {
        self.outward(x).map_or(Vec2::zeros(), |n| -v_r * n)
    }
}

/// The distance `D` to the station's centre and the outward unit vector `(x − x_c)/D` that
/// both energy barriers' gains point along; refused for a non-finite position or at `D = 0`.
fn radial(station: &ChargingStation, x: Vec2) -> Result<(f64, Vec2), CbfError> {
    finite("position.x", x.x)?;
    finite("position.y", x.y)?;
    let d = station.distance(x);
    let n = station
        .outward(x)
        .ok_or(CbfError::ZeroDistance { distance: d })?;
    Ok((d, n))
}

/// The `[u, η]` gain of a barrier `V − V_m − f(D)` with `f' = slope`: `[−slope n, −1]`.
fn radial_gain(slope: f64, n: Vec2) -> [f64; 3] {
    [-slope * n.x, -slope * n.y, -1.0]
}

/// `h_s = V − V_m − Γ(D)` (5.7) and its Lie derivatives along `z = [u, η]` (5.31):
/// `ḣ_s = k_e (V0 − V − k_b) − η − (k_b k_e / v_r) e^{−(k_e/v_r)(D−δ)} (x − x_c)ᵀ/D · u`.
///
/// Meant for `D > δ`; it is still evaluated inside (for diagnostics) but fails at `D = 0`.
pub fn energy_barrier(
    battery: &ExponentialBattery,
    station: &ChargingStation,
    v_r: f64,
    x: Vec2,
    voltage: f64,
    v_m: f64,
) -> Result<Barrier, CbfError> {
    positive("voltage", voltage)?;
    positive("v_m", v_m)?;
    positive("v_r", v_r)?;
    let (d, n) = radial(station, x)?;
    let delta = station.radius;
    let gamma = battery.return_voltage(d, delta, v_r);
    let slope = battery.return_voltage_slope(d, delta, v_r);
    Ok(Barrier {
        h: voltage - v_m - gamma,
        drift: battery.rate(voltage),
        gain: radial_gain(slope, n),
    })
}

/// A bound on how fast the robot can drain its pack, for packs the exponential model (5.6)
/// does not describe (a motor-driven pack drains with its current, fastest where the robot
/// turns and accelerates). With a current limit `I_t ≤ I_max` the terminal voltage falls at
/// most at `rate ≈ I_max/C` and sags at most by the pack's resistance times `I_max` (Appendix
/// A, (A.16)–(A.17)); the barrier is (A.18)'s: `h_d = V − V_m − (rate/v_r)(D − δ)`, with the
/// worst drift `−rate` (A.20). The `sag` is kept below `V_m` (its floor,
/// `AgentParams::v_m_floor`), so the robot arrives at `V_m` as (5.20) says.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrainBound {
    /// V/s, the fastest the (unloaded) pack voltage can fall.
    pub rate: f64,
    /// V, kept for what the rate does not see: the terminal sag at the current limit and the
    /// drain while the body turns to the command.
    pub sag: f64,
}

impl DrainBound {
    /// `rate > 0` and `sag ≥ 0`, both finite; the error names the field.
    pub fn validate(&self) -> Result<(), crate::check::ValueError> {
        positive("drain_bound.rate", self.rate)?;
        crate::check::non_negative("drain_bound.sag", self.sag)?;
        Ok(())
    }

    /// V, the lowest voltage this bound allows on reaching the region's edge from distance
    /// `d` at `speed`, the sag included.
    pub fn arrival_voltage(
        &self,
        station: &ChargingStation,
        voltage: f64,
        d: f64,
        speed: f64,
    ) -> f64 {
        voltage - self.sag - self.rate * (d - station.radius).max(0.0) / speed
    }

    /// `h_d` (A.18) and its Lie derivatives along `z = [u, η]`:
    /// `ḣ_d ≥ −rate − η − (rate/v_r)(x − x_c)ᵀ/D · u` (A.20).
    pub fn barrier(
        &self,
        station: &ChargingStation,
        v_r: f64,
        x: Vec2,
        voltage: f64,
        v_m: f64,
    ) -> Result<Barrier, CbfError> {
        positive("v_r", v_r)?;
        let (d, n) = radial(station, x)?;
        let slope = self.rate / v_r;
        Ok(Barrier {
            h: voltage - v_m - slope * (d - station.radius),
            drift: -self.rate,
            gain: radial_gain(slope, n),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::battery::TABLE_5_1;

    fn setup() -> (ExponentialBattery, ChargingStation) {
        (
            TABLE_5_1.battery(),
            ChargingStation::new(Vec2::new(0.0, 0.0), 0.3).expect("valid"),
        )
    }

    #[test]
    fn gain_matches_finite_difference() {
        let (b, s) = setup();
        let x = Vec2::new(1.5, -0.7);
        let (v, v_m, v_r) = (7.9, 7.3, 0.1);
        let bar = energy_barrier(&b, &s, v_r, x, v, v_m).expect("valid");
        let h = |x: Vec2, v: f64, v_m: f64| v - v_m - b.return_voltage(s.distance(x), 0.3, v_r);
        let e = 1e-6;
        let dh_dx =
            (h(x + Vec2::new(e, 0.0), v, v_m) - h(x - Vec2::new(e, 0.0), v, v_m)) / (2.0 * e);
        let dh_dy =
            (h(x + Vec2::new(0.0, e), v, v_m) - h(x - Vec2::new(0.0, e), v, v_m)) / (2.0 * e);
        assert!((bar.gain[0] - dh_dx).abs() < 1e-8);
        assert!((bar.gain[1] - dh_dy).abs() < 1e-8);
        assert_eq!(bar.gain[2], -1.0);
        assert!((bar.drift - b.rate(v)).abs() < 1e-15);
        assert!((bar.h - h(x, v, v_m)).abs() < 1e-15);
    }

    #[test]
    fn zero_distance_is_an_error() {
        let (b, s) = setup();
        assert!(matches!(
            energy_barrier(&b, &s, 0.1, Vec2::zeros(), 7.9, 7.3),
            Err(CbfError::ZeroDistance { .. })
        ));
        assert!(matches!(
            energy_barrier(&b, &s, 0.1, Vec2::new(f64::NAN, 0.0), 7.9, 7.3),
            Err(CbfError::Value(crate::check::ValueError {
                name: "position.x",
                ..
            }))
        ));
        assert!(matches!(
            energy_barrier(&b, &s, 0.1, Vec2::new(1.0, 0.0), -1.0, 7.3),
            Err(CbfError::Value(crate::check::ValueError {
                name: "voltage",
                ..
            }))
        ));
    }

    #[test]
    fn the_drain_bound_prices_the_straight_return_at_its_rate() {
        let (_, s) = setup();
        let bound = DrainBound {
            rate: 2e-3,
            sag: 5e-3,
        };
        let (x, v, v_m, v_r) = (Vec2::new(3.0, 4.0), 7.8, 7.3, 0.1);
        let b = bound.barrier(&s, v_r, x, v, v_m).expect("valid");
        // 4.7 m to the edge at 0.1 m/s is 47 s at 2 mV/s.
        assert!((b.h - (0.5 - 0.094)).abs() < 1e-12);
        // The sag is not in h_d (it sits below V_m's floor) but is in the arrival test.
        assert!((bound.arrival_voltage(&s, v, 5.0, v_r) - v_m - b.h + 5e-3).abs() < 1e-12);
        // The straight return at v_r with V falling at the rate keeps h_d constant.
        let u = s.straight_return(x, v_r);
        let h_dot = b.drift + b.gain[0] * u.x + b.gain[1] * u.y;
        assert!(h_dot.abs() < 1e-15, "{h_dot}");
        assert_eq!(b.gain[2], -1.0);
        assert!(DrainBound {
            rate: 0.0,
            sag: 0.0
        }
        .validate()
        .is_err());
        assert!(DrainBound {
            rate: 1e-3,
            sag: -1e-3
        }
        .validate()
        .is_err());
    }
}
