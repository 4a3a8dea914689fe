//! The unicycle's turning reserve `δ̃(s)` (6.54)–(6.56), Theorem 9.
//!
//! Around each interior waypoint `w_i` the robot spins; the energy barrier reserves
//! `δ̃(s) = (L/v_r)(Σ P_i σ̃_i(s) + Δ_ε)` (6.69), in joules per unit of `s`, so that
//! `δ̃ η` is a power. Each bump's height is the turning power at the largest turn rate of
//! Lemma 15, `ω_i = (v_r/ℓ) sin ψ_i` (6.58), with `d̃_a = ℓ (π/2) ln(ψ_i/ε_ω)` (6.67).
//!
//! Choices:
//! * The bump starts `max(d̃_a, d)` before the waypoint, as in Theorem 9's `d̃ = 2 max(d̃_a, d)`,
//!   but ends `d̃_a + trail` after it: the robot trails the reference by up to `d` (more when a
//!   unicycle is turning at its limit), so it starts its turn that much later than the
//!   reference passes `w_i`, and needs `d̃_a` of its own travel to attenuate it. The symmetric
//!   window let the reserve end while the robot was still turning.
//! * `P_i` is the turning *excess* `P_u(v, ω_i) − P_u(v, 0) = m'_u1|ω_i| + m'_u2 ω_i²`, which is
//!   `Δ_ω` as (6.52) defines it; (6.62) writes `P_u(0, ω_i)`, which also counts the idle power
//!   `m_u0` that the straight-line term `P(v_r)/v_r` already pays for.
//! * `∫_s^1 δ̃` (6.56) is computed in closed form: a double sigmoid with a common slope is a
//!   difference of two logistics, `σ(a(x−l)) σ(−a(x−r)) = (σ(a(x−l)) − σ(a(x−r)))/(1 − e^{−a(r−l)})`,
//!   whose integral is a difference of softplus terms. The tests check it against quadrature.

use super::smooth::SmoothPath;
use super::spc::turning_angles;
use super::{logistic, softplus, PathError};
use crate::power::UnicyclePower;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// How the turning reserve is priced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReserveScheme {
    /// Per radian of heading change still to do, the robot's own heading included
    /// ([`super::HeadingReserve`]).
    #[default]
    Heading,
    /// The thesis's (6.54)–(6.56): turning power over a window of path around each corner
    /// ([`TurnProfile`]), with `eps_omega` and `sharpness`.
    Thesis,
}

/// Parameters of the reserve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurningReserve {
    /// m, the handle distance `ℓ` of (6.49).
    pub handle: f64,
    /// `ε_ω` of Proposition 5: the turn rate counts as attenuated below `(v_r/ℓ) ε_ω`
    /// (`scheme = "thesis"` only).
    pub eps_omega: f64,
    /// 1/m, `b̃` in `β̃ = b̃ L` (6.55) (`scheme = "thesis"` only).
    pub sharpness: f64,
    /// `"heading"` (default) or `"thesis"`.
    #[serde(default)]
    pub scheme: ReserveScheme,
    /// rad/s, `scheme = "heading"` only: heading changes beyond the path's own corners that
    /// tracking the reference costs, per second of the return still to go at `v_r` (the
    /// analogue of the thesis's `Δ_ε` floor; measured, see docs/fw2.md). Default 0.04.
    #[serde(default = "default_weave")]
    pub weave: f64,
}

fn default_weave() -> f64 {
    0.04
}

impl Default for TurningReserve {
    fn default() -> Self {
        Self {
            handle: 0.3,
            eps_omega: 0.05,
            sharpness: 5.0,
            scheme: ReserveScheme::default(),
            weave: default_weave(),
        }
    }
}

impl TurningReserve {
    pub fn validate(&self) -> Result<(), PathError> {
        for (name, value) in [
            ("turning.handle", self.handle),
            ("turning.eps_omega", self.eps_omega),
            ("turning.sharpness", self.sharpness),
        ] {
            crate::check::positive(name, value)?;
        }
        crate::check::non_negative("turning.weave", self.weave)?;
        Ok(())
    }

    /// `d̃_a = ℓ (π/2) ln(ψ/ε_ω)` (6.67), m; zero for turns already below `ε_ω`.
    pub fn attenuation_distance(&self, psi: f64) -> f64 {
        (self.handle * FRAC_PI_2 * (psi / self.eps_omega).ln()).max(0.0)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Bump {
    lo: f64,
    hi: f64,
    /// W, `P_i`.
    power: f64,
    /// `1/(β̃ (1 − e^{−β̃ (hi − lo)}))`.
    norm: f64,
}

/// `δ̃(s)` for one path.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TurnProfile {
    bumps: Vec<Bump>,
    /// W, `Δ_ε`.
    floor: f64,
    /// s, `L / v_r`.
    scale: f64,
    beta: f64,
}

impl TurnProfile {
    /// The reserve for `path` at return speed `v_r`, tracking distance `d`, for a robot that
    /// trails the reference by up to `trail ≥ d`.
    pub fn new(
        path: &SmoothPath,
        power: &UnicyclePower,
        reserve: &TurningReserve,
        v_r: f64,
        d: f64,
        trail: f64,
    ) -> Self {
        let mut profile = Self::default();
        profile.rebuild(path, power, reserve, v_r, d, trail);
        profile
    }

    /// Recompute for a changed path, reusing the buffer.
    pub fn rebuild(
        &mut self,
        path: &SmoothPath,
        power: &UnicyclePower,
        reserve: &TurningReserve,
        v_r: f64,
        d: f64,
        trail: f64,
    ) {
        let l = path.length();
        self.scale = l / v_r;
        self.beta = reserve.sharpness * l;
        self.floor = power.turning(reserve.eps_omega * v_r / reserve.handle);
        self.bumps.clear();
        let knots = path.knots();
        for (k, psi) in turning_angles(path.waypoints()).into_iter().enumerate() {
            let p_i = power.turning(v_r / reserve.handle * psi.sin());
            if p_i <= 0.0 {
                continue;
            }
            let d_a = reserve.attenuation_distance(psi);
            let s_i = knots[k + 1];
            let (lo, hi) = (s_i - d_a.max(d) / l, s_i + (d_a + trail) / l);
            let norm = 1.0 / (self.beta * -(-self.beta * (hi - lo)).exp_m1());
            self.bumps.push(Bump {
                lo,
                hi,
                power: p_i,
                norm,
            });
        }
    }

    /// `Σ P_i σ̃_i(s) + Δ_ε`, W: the turning power reserved at `s`.
    pub fn power(&self, s: f64) -> f64 {
        self.floor
            + self
                .bumps
                .iter()
                .map(|b| {
                    b.power * logistic(self.beta * (s - b.lo)) * logistic(-self.beta * (s - b.hi))
                })
                .sum::<f64>()
    }

    /// `δ̃(s) = (L/v_r)(Σ P_i σ̃_i(s) + Δ_ε)` (6.69), J per unit `s`.
    pub fn value(&self, s: f64) -> f64 {
        self.scale * self.power(s)
    }

    /// `∫_s^1 δ̃(τ) dτ` (6.56), J.
    pub fn integral(&self, s: f64) -> f64 {
        let bumps: f64 = self
            .bumps
            .iter()
            .map(|b| {
                let f = |x: f64| {
                    (softplus(self.beta * (x - b.lo)) - softplus(self.beta * (x - b.hi))) * b.norm
                };
                b.power * (f(1.0) - f(s))
            })
            .sum();
        self.scale * (bumps + self.floor * (1.0 - s))
    }

    /// W, the largest `P_i`.
    pub fn peak(&self) -> f64 {
        self.bumps.iter().map(|b| b.power).fold(0.0, f64::max) + self.floor
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::Smoothing;
    use crate::Vec2;

    fn path() -> SmoothPath {
        SmoothPath::new(
            &[
                Vec2::new(0.0, 0.0),
                Vec2::new(10.0, 0.0),
                Vec2::new(10.0, 8.0),
                Vec2::new(2.0, 14.0),
            ],
            Smoothing::default(),
        )
        .expect("valid test input")
    }

    #[test]
    fn bumps_sit_on_the_corners_with_lemma_15_heights() {
        let p = path();
        let power = UnicyclePower::default();
        let r = TurningReserve::default();
        let v_r = 0.5;
        let t = TurnProfile::new(&p, &power, &r, v_r, 0.5, 0.5);
        assert_eq!(t.bumps.len(), 2);
        // At the right-angle corner: ω = (v_r/ℓ) sin(π/2) = 1.67 rad/s, clamped to 0.8.
        let s1 = p.knots()[1];
        let expect = power.turning(0.8) + t.floor;
        assert!((t.power(s1) - expect).abs() < 1e-3 * expect);
        // Far from corners only the floor Δ_ε remains.
        assert!((t.power(0.1) - t.floor).abs() < 1e-9);
        // The bump covers max(d̃_a, d) before the knot and d̃_a + trail after it.
        let da = r.attenuation_distance(FRAC_PI_2);
        let (before, after) = (da.max(0.5) / p.length(), (da + 0.5) / p.length());
        for (inside, outside) in [
            (s1 - 0.5 * before, s1 - 1.5 * before),
            (s1 + 0.7 * after, s1 + 1.3 * after),
        ] {
            assert!(t.power(inside) > 0.9 * expect);
            assert!(t.power(outside) - t.floor < 0.1 * (expect - t.floor));
        }
    }

    #[test]
    fn closed_form_integral_matches_quadrature() {
        let p = path();
        let t = TurnProfile::new(
            &p,
            &UnicyclePower::default(),
            &TurningReserve::default(),
            0.3,
            0.5,
            0.8,
        );
        for s in [0.0, 0.2, p.knots()[1], 0.7, 0.99, 1.0] {
            // Composite Simpson on a fine grid.
            let n = 20_000;
            let h = (1.0 - s) / n as f64;
            let mut acc = t.value(s) + t.value(1.0);
            for k in 1..n {
                let w = if k % 2 == 1 { 4.0 } else { 2.0 };
                acc += w * t.value(s + k as f64 * h);
            }
            let simpson = acc * h / 3.0;
            let exact = t.integral(s);
            assert!(
                (simpson - exact).abs() <= 1e-6 * (1.0 + exact.abs()),
                "s = {s}: {simpson} vs {exact}"
            );
        }
        assert_eq!(t.integral(1.0), 0.0);
    }
}
