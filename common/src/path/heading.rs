//! The turning reserve priced per radian of heading change still to do.
//!
//! The thesis's reserve (6.54)–(6.56) ([`super::TurnProfile`]) reserves a turning *power* over
//! a window of path around each corner. Priced that way, a right angle costs about four times
//! what the power model allows, a near U-turn (small `sin ψ`) costs almost nothing, and the
//! robot's own heading at the start of the return is not priced at all. This reserve prices
//! the *angle* instead:
//!
//! * **Per radian.** Turning by `Δψ` at rate `ω` costs `∫ (m'_u1|ω| + m'_u2 ω²) dt =
//!   (m'_u1 + m'_u2|ω|) Δψ` over the straight-line power (6.51)–(6.52), so
//!   `c_ψ = max_{0<ω≤ω_c} (m'_u1 + m'_u2 ω)` J/rad bounds any turn made at rates up to `ω_c`.
//!   Under the handle map (6.49) `|ω| ≤ |u|/ℓ`, so `ω_c = min(v_r/ℓ, ω_max)` on the way home.
//! * **What is still to turn.** `Θ(s, θ) = |θ − φ̂(s)| + Σ_i |ψ_i| R_i(s)`: the robot's heading
//!   `θ` against the path's heading `φ̂(s)`, plus every corner `ψ_i` not yet released.
//!   `R_i(s) = σ(−β(s − s'_i))` releases corner `i` once the reference is `lead` past it
//!   (`s'_i = s_i + lead/L`, `lead` = how far the robot may trail it), and `φ̂(s)` turns by the
//!   same `ψ_i (1 − R_i)`, so a corner moves from the sum into the heading term as the reference
//!   rounds it, and out of the heading term as the robot turns. `∂Θ/∂s ≤ 0` exactly: moving the
//!   reference never costs turning.
//! * **Near the first corner.** While the first waypoint follows the robot, `ψ_1` and the first
//!   leg's heading swing at `|ẇ_1|/ρ` as the distance `ρ` to the corner closes, which made the
//!   thesis's reserve drift by kilowatts. The robot turns at most `ρ/ℓ` on a leg of length `ρ`
//!   (`|θ̇| ≤ |u|/ℓ`), so `|θ − φ̂_2(s)| + 2ρ/ℓ + Σ_{i≥2} |ψ_i| R_i(s)` is a second upper bound,
//!   Lipschitz in `w_1` (`2/ℓ` per metre). `Θ` is the smaller of the two.
//! * `|·|` is smoothed, `√(w² + ε²)`, so the row's heading coefficient does not flip sign where
//!   the robot is aligned; this over-prices by at most `ε` rad. Without a measured heading the
//!   heading term is `π`, the worst case.

use super::logistic;
use super::smooth::SmoothPath;
use crate::power::UnicyclePower;
use std::f64::consts::PI;

/// rad, the smoothing `ε` of `|θ − φ̂|`.
const EPS: f64 = 0.05;

/// rad: a turn this small is a collinear waypoint, not a corner.
const COLLINEAR: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Corner {
    /// `s'_i`, where the release is half done.
    s: f64,
    /// rad, signed turning angle (counter-clockwise positive).
    psi: f64,
}

/// `c_ψ Θ(s, θ)` for one path.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HeadingReserve {
    corners: Vec<Corner>,
    /// rad, heading of the first and second legs.
    first: f64,
    second: f64,
    /// m, `ρ`: from `w_1` to the first corner.
    rho: f64,
    /// m, `ℓ`.
    handle: f64,
    /// J/rad, `c_ψ`.
    per_radian: f64,
    beta: f64,
    /// rad per unit `s`: the weave allowance times `L`.
    weave: f64,
}

/// `Θ` and its partial derivatives at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingTerms {
    /// J, `c_ψ Θ`.
    pub reserve: f64,
    /// J per unit `s`, `−c_ψ ∂Θ/∂s ≥ 0`.
    pub release: f64,
    /// J/rad, `c_ψ ∂Θ/∂θ` (0 without a heading).
    pub per_heading: f64,
}

impl HeadingReserve {
    /// `c_ψ` (J/rad) for turns at rates up to `min(v_r/ℓ, ω_max)` under `power`.
    pub fn per_radian(power: &UnicyclePower, v_r: f64, handle: f64) -> f64 {
        let omega = power.clamp_omega(v_r / handle);
        power.mw1 + (power.mw2 * omega).max(0.0)
    }

    /// Recompute for `path`; corners are released `lead` m after the reference passes them,
    /// and `weave` rad/m is allowed on top along the rest of the path.
    pub fn rebuild(
        &mut self,
        path: &SmoothPath,
        per_radian: f64,
        handle: f64,
        lead: f64,
        weave: f64,
    ) {
        let (w, knots, l) = (path.waypoints(), path.knots(), path.length());
        self.per_radian = per_radian;
        self.weave = weave * l;
        self.handle = handle;
        self.beta = path.beta();
        self.corners.clear();
        let heading = |k: usize| {
            let d = w[k + 1] - w[k];
            d.y.atan2(d.x)
        };
        // Collinear waypoints (SPC inserts them, (6.43)) are not corners: skipping them keeps
        // the reserve unchanged when the path is extended, as Lemma 14 keeps its turning.
        self.first = heading(0);
        self.second = self.first;
        self.rho = l;
        let mut along = 0.0;
        for k in 1..w.len().saturating_sub(1) {
            along += (w[k] - w[k - 1]).norm();
            let psi = wrap(heading(k) - heading(k - 1));
            if psi.abs() <= COLLINEAR {
                continue;
            }
            if self.corners.is_empty() {
                self.second = heading(k);
                self.rho = along;
            }
            self.corners.push(Corner {
                s: knots[k] + lead / l,
                psi,
            });
        }
    }

    /// `c_ψ Θ(s, θ)` and its derivatives; `heading` is the robot's, if measured.
    pub fn terms(&self, s: f64, heading: Option<f64>) -> HeadingTerms {
        let a = self.bound(s, heading, 0, self.first);
        match self.corners.len() {
            0 => a,
            _ => {
                let mut b = self.bound(s, heading, 1, self.second);
                b.reserve += self.per_radian * 2.0 * self.rho / self.handle;
                if b.reserve < a.reserve {
                    b
                } else {
                    a
                }
            }
        }
    }

    /// `c_ψ (|θ − φ̂(s)| + Σ_{i≥from} |ψ_i| R_i(s))` with `φ̂` starting at `start`.
    fn bound(&self, s: f64, heading: Option<f64>, from: usize, start: f64) -> HeadingTerms {
        let (mut pending, mut phi, mut dphi, mut dpending) = (0.0, start, 0.0, 0.0);
        for c in &self.corners[from..] {
            let done = logistic(self.beta * (s - c.s));
            let slope = self.beta * done * (1.0 - done);
            pending += c.psi.abs() * (1.0 - done);
            dpending -= c.psi.abs() * slope;
            phi += c.psi * done;
            dphi += c.psi * slope;
        }
        let (align, dalign_ds, dalign_dtheta) = match heading {
            Some(theta) => {
                let w = wrap(theta - phi);
                let r = w.hypot(EPS);
                (r, -(w / r) * dphi, w / r)
            }
            None => (PI, 0.0, 0.0),
        };
        HeadingTerms {
            reserve: self.per_radian * (align + pending + self.weave * (1.0 - s)),
            release: -self.per_radian * (dalign_ds + dpending - self.weave),
            per_heading: self.per_radian * dalign_dtheta,
        }
    }
}

/// An angle in `(−π, π]`.
fn wrap(a: f64) -> f64 {
    let r = (a + PI).rem_euclid(2.0 * PI) - PI;
    if r <= -PI {
        r + 2.0 * PI
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::Smoothing;
    use crate::Vec2;
    use std::f64::consts::FRAC_PI_2;

    fn l_path(first: f64) -> SmoothPath {
        SmoothPath::new(
            &[
                Vec2::new(-first, 0.0),
                Vec2::new(0.0, 0.0),
                Vec2::new(0.0, 10.0),
            ],
            Smoothing::default(),
        )
        .expect("valid test input")
    }

    fn reserve(path: &SmoothPath) -> HeadingReserve {
        let mut r = HeadingReserve::default();
        r.rebuild(path, 180.0, 0.3, 0.8, 0.0);
        r
    }

    #[test]
    fn per_radian_is_the_largest_turning_energy_per_radian() {
        let p = UnicyclePower::scout_mini_with_payload();
        // m'_u2 < 0: the energy per radian is largest at slow turns, m'_u1.
        assert_eq!(HeadingReserve::per_radian(&p, 0.5, 0.3), p.mw1);
        let rising = UnicyclePower { mw2: 10.0, ..p };
        let c = HeadingReserve::per_radian(&rising, 0.1, 0.3);
        assert!((c - (p.mw1 + 10.0 * 0.1 / 0.3)).abs() < 1e-12);
    }

    #[test]
    fn a_right_angle_ahead_costs_its_angle_and_is_released_after_the_turn() {
        let p = l_path(10.0);
        let r = reserve(&p);
        // Aligned with the first leg, far from the corner: the corner's π/2.
        let t = r.terms(0.0, Some(0.0));
        assert!(
            (t.reserve - 180.0 * (FRAC_PI_2 + EPS)).abs() < 1e-6,
            "{t:?}"
        );
        // Facing back: π more for the turn-around, and the heading term's slope is ±c_ψ.
        let back = r.terms(0.0, Some(PI - 1e-9));
        assert!(
            (back.reserve - t.reserve - 180.0 * PI).abs() < 180.0 * EPS,
            "{back:?}"
        );
        assert!((back.per_heading.abs() - 180.0).abs() < 0.1);
        // Reference well past the corner, robot turned onto the second leg: nothing left.
        let end = r.terms(0.9, Some(FRAC_PI_2));
        assert!(end.reserve < 180.0 * 1.01 * EPS, "{end:?}");
        // Reference past the corner, robot not yet turned: the corner moved to the heading term.
        let lagging = r.terms(0.9, Some(0.0));
        assert!(
            (lagging.reserve - t.reserve).abs() < 180.0 * EPS,
            "{lagging:?}"
        );
    }

    #[test]
    fn moving_the_reference_never_costs_turning() {
        let p = SmoothPath::new(
            &[
                Vec2::new(0.0, 0.0),
                Vec2::new(4.0, 0.0),
                Vec2::new(4.0, 0.3),
                Vec2::new(0.5, 0.5),
                Vec2::new(2.0, 5.0),
            ],
            Smoothing::default(),
        )
        .expect("valid test input");
        let r = reserve(&p);
        for theta in [-3.0, -1.0, 0.0, 0.4, 2.0, 3.1] {
            let mut last = f64::INFINITY;
            for k in 0..=2000 {
                let s = k as f64 / 2000.0;
                let t = r.terms(s, Some(theta));
                assert!(t.release >= -1e-9, "θ {theta}, s {s}: {t:?}");
                assert!(t.reserve <= last + 1e-9, "θ {theta}, s {s}");
                last = t.reserve;
            }
        }
    }

    #[test]
    fn close_to_the_first_corner_the_reserve_is_lipschitz_in_the_first_waypoint() {
        // w_1 passes 5 cm beside the corner: the first leg's heading swings through π within
        // a few centimetres, yet the reserve moves by at most `2 c_ψ/ℓ` per metre of w_1.
        let (step, mut last, mut worst): (f64, Option<f64>, f64) = (0.001, None, 0.0);
        for k in 0..2000 {
            let w1 = Vec2::new(-1.0 + k as f64 * step, -0.05);
            let p = SmoothPath::new(
                &[w1, Vec2::zeros(), Vec2::new(10.0, 0.0)],
                Smoothing::default(),
            )
            .expect("valid test input");
            let t = reserve(&p).terms(0.0, Some(0.0));
            if let Some(r0) = last {
                worst = worst.max((t.reserve - r0).abs() / step);
            }
            last = Some(t.reserve);
        }
        assert!(worst <= 180.0 * 2.0 / 0.3 * 1.05, "{worst} J/m");
    }

    #[test]
    fn an_spc_extension_leaves_the_reserve_unchanged() {
        // Near the first corner, where the second bound is the smaller: SPC's collinear point
        // (6.43) must not be taken for the corner.
        let raw = [
            Vec2::new(-0.4, -0.05),
            Vec2::zeros(),
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 8.0),
        ];
        let spc = crate::path::sequential_path(&raw, 0.9);
        assert_eq!(spc.len(), raw.len() + 1);
        let smooth = |w: &[Vec2]| SmoothPath::new(w, Smoothing::default()).expect("valid");
        let (before, after) = (reserve(&smooth(&raw)), reserve(&smooth(&spc)));
        for s in [0.0, 0.01, 0.3, 0.9] {
            for theta in [-2.0, 0.0, 1.0, 3.0] {
                let (a, b) = (before.terms(s, Some(theta)), after.terms(s, Some(theta)));
                assert!(
                    (a.reserve - b.reserve).abs() < 1e-6,
                    "s {s} θ {theta}: {a:?} {b:?}"
                );
            }
        }
    }

    #[test]
    fn without_a_heading_the_worst_turn_around_is_priced() {
        let p = l_path(10.0);
        let r = reserve(&p);
        let t = r.terms(0.0, None);
        assert!((t.reserve - 180.0 * (PI + FRAC_PI_2)).abs() < 1e-6);
        assert_eq!(t.per_heading, 0.0);
    }

    #[test]
    fn wrap_lands_in_the_half_open_interval() {
        for a in [-7.0, -PI, -1.0, 0.0, PI, 4.0, 10.0] {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "{a} → {w}");
            let turns = (a - w) / (2.0 * PI);
            assert!((turns - turns.round()).abs() < 1e-9, "{a} → {w}");
        }
    }
}
