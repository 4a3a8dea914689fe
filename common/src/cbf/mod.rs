//! Control barrier functions of FW1 (chapter 5).
//!
//! Each barrier is returned in Lie-derivative form: its value `h`, the drift `L_f h` and the
//! input gain `L_g h` on the decision vector `z = [u_x, u_y, η]`, so that the CBF condition
//! `ḣ ≥ -α(h)` reads `L_g h · z ≥ -α(h) - L_f h`.

pub mod coordination;
pub mod energy;

pub use coordination::{
    compose, lower_bound_barrier, pair_barrier, shared_slack, upper_bound_barrier, Composition,
    TieBreak,
};
pub use energy::{energy_barrier, ChargingStation, DrainBound};

use crate::check::ValueError;

/// A barrier function evaluated at the current state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    /// `h(x)`; the safe set is `h ≥ 0`.
    pub h: f64,
    /// `L_f h`: the part of `ḣ` that does not depend on the input.
    pub drift: f64,
    /// `L_g h`: the gain of `ḣ` on `z = [u_x, u_y, η]`.
    pub gain: [f64; 3],
}

impl Barrier {
    /// Right-hand side of the row `gain · z ≥ rhs` for the class-K function `α(h) = β h`.
    pub fn rhs(&self, beta: f64) -> f64 {
        -beta * self.h - self.drift
    }

    /// Right-hand side with a shared value `h_common` (the min-composition (5.33)).
    pub fn rhs_with(&self, beta: f64, h_common: f64) -> f64 {
        -beta * h_common - self.drift
    }
}

/// Why a barrier could not be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CbfError {
    #[error("the robot is at the station centre (distance {distance} m): the return direction is undefined")]
    ZeroDistance { distance: f64 },
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error(transparent)]
    Battery(#[from] crate::battery::BatteryError),
}
