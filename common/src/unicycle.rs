//! The unicycle adaptation of FW2 (6.48)–(6.50): the single-integrator command `u` of the
//! handle point mapped to `(v, ω)`, with reversing, and the exact pose update.

use crate::Vec2;
use serde::{Deserialize, Serialize};

/// The handle-point map (6.49) with the reversing of (6.50) and a turn-rate limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandleMap {
    /// m, `ℓ`, from the wheel centre to the handle point.
    pub handle: f64,
    /// Turn with `ω v/|v|` when `v < 0` (6.50). That makes the point `ℓ` *behind* the wheel
    /// centre follow `u` while reversing, so the controlled point jumps by `2ℓ`; off by
    /// default, and the handle point then follows `u` exactly in both directions.
    pub reversing: bool,
    /// rad/s, the largest `|ω|` the drive delivers.
    pub omega_max: f64,
}

impl Default for HandleMap {
    fn default() -> Self {
        Self {
            handle: 0.3,
            reversing: false,
            omega_max: 2.5,
        }
    }
}

impl HandleMap {
    /// `(v, ω)` for the command `u` at heading `θ`: (6.49), then (6.50), then `|ω| ≤ ω_max`.
    pub fn inputs(&self, heading: f64, u: Vec2) -> (f64, f64) {
        let (s, c) = heading.sin_cos();
        let v = c * u.x + s * u.y;
        let mut w = (-s * u.x + c * u.y) / self.handle;
        if self.reversing && v < 0.0 {
            w = -w;
        }
        (v, w.clamp(-self.omega_max, self.omega_max))
    }
}

/// A unicycle's pose: wheel centre and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub centre: Vec2,
    pub heading: f64,
}

impl Pose {
    /// The handle point `centre + ℓ (cos θ, sin θ)`: the point the single-integrator command
    /// moves.
    pub fn handle_point(&self, handle: f64) -> Vec2 {
        self.centre + handle * Vec2::new(self.heading.cos(), self.heading.sin())
    }

    /// Integrate (6.48) exactly for constant `(v, ω)` over `dt`.
    pub fn advance(&mut self, v: f64, omega: f64, dt: f64) {
        let th = self.heading;
        let th1 = th + omega * dt;
        self.centre += if omega.abs() < 1e-9 {
            v * dt * Vec2::new(th.cos(), th.sin())
        } else {
            (v / omega) * Vec2::new(th1.sin() - th.sin(), th.cos() - th1.cos())
        };
        self.heading = th1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn handle_point_follows_u_when_unclamped() {
        let map = HandleMap {
            omega_max: 100.0,
            reversing: false,
            ..HandleMap::default()
        };
        let mut pose = Pose {
            centre: Vec2::zeros(),
            heading: 0.3,
        };
        let u = Vec2::new(0.2, 0.4);
        let dt = 1e-4;
        let p0 = pose.handle_point(map.handle);
        let (v, w) = map.inputs(pose.heading, u);
        pose.advance(v, w, dt);
        let moved = (pose.handle_point(map.handle) - p0) / dt;
        assert!((moved - u).norm() < 1e-3, "{moved:?}");
    }

    #[test]
    fn reversing_flips_the_turn_and_the_clamp_holds() {
        let map = HandleMap {
            reversing: true,
            ..HandleMap::default()
        };
        // Command straight behind a robot facing +x, slightly to its left.
        let (v, w) = map.inputs(0.0, Vec2::new(-0.5, 0.05));
        assert!(v < 0.0);
        assert!(w < 0.0, "reversing turns the rear towards the command");
        let (_, w) = map.inputs(0.0, Vec2::new(0.0, 5.0));
        assert_eq!(w, map.omega_max);
    }

    #[test]
    fn a_straight_drive_and_a_spin() {
        let mut pose = Pose {
            centre: Vec2::zeros(),
            heading: 0.0,
        };
        pose.advance(1.0, 0.0, 2.0);
        assert!((pose.centre - Vec2::new(2.0, 0.0)).norm() < 1e-12);
        pose.advance(0.0, 1.0, std::f64::consts::PI);
        assert!((pose.centre - Vec2::new(2.0, 0.0)).norm() < 1e-12);
        assert!((pose.heading - std::f64::consts::PI).abs() < 1e-12);
    }
}
