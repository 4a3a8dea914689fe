//! Power models of FW2 (chapter 6): the single-integrator model (6.5), the unicycle model
//! (6.51) with the fitted Scout Mini surface (6.75), and the stability checks of Lemma 12 and
//! Remark 13.

use serde::{Deserialize, Serialize};

use crate::check::{finite, positive, ValueError};

/// Why a power model or a return speed was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PowerError {
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error(
        "return speed v_r = {v_r} m/s exceeds sqrt(m0/m2) = {v_star:.4} m/s (Lemma 12): the \
         robot could not keep up with the reference point; lower v_r"
    )]
    ReturnSpeedUnstable { v_r: f64, v_star: f64 },
    #[error(
        "sqrt(m0/m2) = {v_star:.4} m/s exceeds the speed limit u_max = {u_max} m/s (Lemma 12): \
         raise the speed limit or check the power model"
    )]
    SpeedLimitTooLow { v_star: f64, u_max: f64 },
    #[error(
        "the turning power is not increasing up to omega_max = {omega_max} rad/s \
         (m'_u1 + 2 m'_u2 omega_max = {slope:.4}): lower `omega_max` to the fit's valid range"
    )]
    TurningPowerDecreasing { omega_max: f64, slope: f64 },
}

/// `P(u) = m0 + m1‖u‖ + m2‖u‖²` (6.5), watts, with every coefficient positive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PowerModel {
    /// W, idle and payload power.
    pub m0: f64,
    /// W·s/m, viscous term.
    pub m1: f64,
    /// W·s²/m², drag term.
    pub m2: f64,
}

impl PowerModel {
    pub fn new(m0: f64, m1: f64, m2: f64) -> Result<Self, PowerError> {
        let model = Self { m0, m1, m2 };
        model.validate()?;
        Ok(model)
    }

    pub fn validate(&self) -> Result<(), PowerError> {
        positive("power.m0", self.m0)?;
        positive("power.m1", self.m1)?;
        positive("power.m2", self.m2)?;
        Ok(())
    }

    /// `P(‖u‖)`, W.
    pub fn power(&self, speed: f64) -> f64 {
        let v = speed.abs();
        self.m0 + self.m1 * v + self.m2 * v * v
    }

    /// `P(v_r)/v_r`, J/m: the energy per metre of the return at `v_r` (6.15).
    pub fn per_metre(&self, v_r: f64) -> f64 {
        self.power(v_r) / v_r
    }

    /// `v_r* = sqrt(m0/m2)` (Lemma 12): the fastest return the reference point can sustain.
    pub fn stable_speed(&self) -> f64 {
        (self.m0 / self.m2).sqrt()
    }

    /// `Δ_p* = ((m0 − m2 v_r²)/(2 v_r sqrt(m2)))²` (6.28), W: power above the model by more
    /// than this leaves (6.26) without roots and destabilises the return.
    pub fn disturbance_margin(&self, v_r: f64) -> f64 {
        let q = (self.m0 - self.m2 * v_r * v_r) / (2.0 * v_r * self.m2.sqrt());
        q * q
    }

    /// The speeds the robot converges to on the return, the roots (6.25): `(v_r, m0/(m2 v_r))`.
    pub fn return_roots(&self, v_r: f64) -> (f64, f64) {
        (v_r, self.m0 / (self.m2 * v_r))
    }

    /// Lemma 12's condition `v_r ≤ sqrt(m0/m2) ≤ u_max`, checked at configuration time.
    pub fn check_return(&self, v_r: f64, u_max: f64) -> Result<ReturnStability, PowerError> {
        positive("v_r", v_r)?;
        positive("u_max", u_max)?;
        let v_star = self.stable_speed();
        if v_r > v_star {
            return Err(PowerError::ReturnSpeedUnstable { v_r, v_star });
        }
        if v_star > u_max {
            return Err(PowerError::SpeedLimitTooLow { v_star, u_max });
        }
        Ok(ReturnStability {
            v_r,
            v_star,
            u_max,
            disturbance_margin: self.disturbance_margin(v_r),
            per_metre: self.per_metre(v_r),
        })
    }
}

/// What [`PowerModel::check_return`] found, for logs and status feeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReturnStability {
    /// m/s, the configured return speed.
    pub v_r: f64,
    /// m/s, `sqrt(m0/m2)`.
    pub v_star: f64,
    /// m/s, the speed limit.
    pub u_max: f64,
    /// W, `Δ_p*` (6.28).
    pub disturbance_margin: f64,
    /// J/m, `P(v_r)/v_r`.
    pub per_metre: f64,
}

/// Unicycle power (6.51): `P_u(v, ω) = m_u0 + m_u1|v| + m_u2 v² + m'_u1|ω| + m'_u2 ω²`, with `|ω|`
/// clamped to `omega_max`, the range over which the model holds. A fitted surface such as
/// (6.75) may have `m'_u2 < 0`; it is accepted as long as the turning power still increases
/// up to `omega_max`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnicyclePower {
    /// W.
    pub m0: f64,
    /// W·s/m.
    pub m1: f64,
    /// W·s²/m².
    pub m2: f64,
    /// W·s/rad.
    pub mw1: f64,
    /// W·s²/rad².
    pub mw2: f64,
    /// rad/s, the largest turn rate of the model's valid range.
    pub omega_max: f64,
}

impl Default for UnicyclePower {
    fn default() -> Self {
        Self::scout_mini_with_payload()
    }
}

impl UnicyclePower {
    /// W, the payload power the thesis adds to (6.75) in section 6.7.
    pub const PAYLOAD: f64 = 20.0;

    /// The fitted AgileX Scout Mini surface (6.75) plus the 20 W payload. The fit's `ω²`
    /// coefficient is negative; its turning power peaks at `ω = 179.91/(2·107.73) ≈ 0.835`
    /// rad/s, so the valid range is taken as `|ω| ≤ 0.8` rad/s.
    pub fn scout_mini_with_payload() -> Self {
        Self {
            m0: 1.234 + Self::PAYLOAD,
            m1: 31.4578,
            m2: 27.8126,
            mw1: 179.9095,
            mw2: -107.7343,
            omega_max: 0.8,
        }
    }

    pub fn validate(&self) -> Result<(), PowerError> {
        self.linear().validate()?;
        positive("power.mw1", self.mw1)?;
        finite("power.mw2", self.mw2)?;
        positive("power.omega_max", self.omega_max)?;
        let slope = self.mw1 + 2.0 * self.mw2 * self.omega_max;
        if slope < 0.0 {
            return Err(PowerError::TurningPowerDecreasing {
                omega_max: self.omega_max,
                slope,
            });
        }
        Ok(())
    }

    /// `P_u(v, 0)`: the straight-line part, which is the single-integrator model (Remark 14).
    pub fn linear(&self) -> PowerModel {
        PowerModel {
            m0: self.m0,
            m1: self.m1,
            m2: self.m2,
        }
    }

    /// `|ω|` clamped to the model's valid range.
    pub fn clamp_omega(&self, omega: f64) -> f64 {
        omega.abs().min(self.omega_max)
    }

    /// `P_u(v, ω)` (6.51), W.
    pub fn power(&self, v: f64, omega: f64) -> f64 {
        self.linear().power(v) + self.turning(omega)
    }

    /// `m'_u1|ω| + m'_u2 ω²`: the excess over straight motion, `Δ_ω` of (6.52). The model has
    /// no coupling between `v` and `ω`, so this is exactly `P_u(v, ω) − P_u(v, 0)`.
    pub fn turning(&self, omega: f64) -> f64 {
        let w = self.clamp_omega(omega);
        self.mw1 * w + self.mw2 * w * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lemma_12_roots_meet_at_v_star() {
        let p = PowerModel::new(20.0, 5.0, 10.0).expect("valid test input");
        let v_star = p.stable_speed();
        let (a, b) = p.return_roots(v_star);
        assert!((a - b).abs() < 1e-12);
        // Each root solves (6.24): ‖u‖ = P(u) v_r / P(v_r).
        let v_r = 0.5;
        for u in [p.return_roots(v_r).0, p.return_roots(v_r).1] {
            assert!((u - p.power(u) * v_r / p.power(v_r)).abs() < 1e-12);
        }
    }

    #[test]
    fn disturbance_margin_is_where_the_roots_vanish() {
        // (6.27): D² = (m0 − m2 v_r²)² − 4 m2 v_r² Δ_p vanishes at Δ_p*.
        let p = PowerModel::new(21.234, 31.4578, 27.8126).expect("valid test input");
        let v_r = 0.3;
        let dp = p.disturbance_margin(v_r);
        let d2 = (p.m0 - p.m2 * v_r * v_r).powi(2) - 4.0 * p.m2 * v_r * v_r * dp;
        assert!(d2.abs() < 1e-9, "{d2}");
        assert!(p.disturbance_margin(p.stable_speed()) < 1e-20);
    }

    #[test]
    fn check_return_refuses_unstable_choices() {
        let p = UnicyclePower::default().linear();
        let v_star = p.stable_speed();
        assert!((v_star - (21.234f64 / 27.8126).sqrt()).abs() < 1e-12);
        let ok = p.check_return(0.5, 1.0).expect("valid test input");
        assert!(ok.disturbance_margin > 0.0);
        assert!(matches!(
            p.check_return(0.9, 1.0),
            Err(PowerError::ReturnSpeedUnstable { .. })
        ));
        assert!(matches!(
            p.check_return(0.5, 0.8),
            Err(PowerError::SpeedLimitTooLow { .. })
        ));
        assert!(matches!(
            p.check_return(-0.1, 1.0),
            Err(PowerError::Value(ValueError { name: "v_r", .. }))
        ));
    }

    #[test]
    fn scout_mini_fit_is_clamped_to_its_valid_range() {
        let u = UnicyclePower::scout_mini_with_payload();
        u.validate().expect("valid test input");
        // (6.75) + 20 W at v = 0.5, ω = 0.4.
        let expect = 27.8126 * 0.25 - 107.7343 * 0.16 + 31.4578 * 0.5 + 179.9095 * 0.4 + 21.234;
        assert!((u.power(0.5, -0.4) - expect).abs() < 1e-9);
        assert_eq!(u.power(0.0, 3.0), u.power(0.0, 0.8));
        let bad = UnicyclePower {
            omega_max: 1.0,
            ..u
        };
        assert!(matches!(
            bad.validate(),
            Err(PowerError::TurningPowerDecreasing { .. })
        ));
    }
}
