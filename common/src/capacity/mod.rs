//! Station capacity: how far apart arrivals can be, how long charging may take, and how many
//! robots one charging station can serve (thesis section 5.6 for the exponential model,
//! section 4.4.1 for the linear model).
//!
//! Everything here is a pure function of validated inputs:
//!
//! * [`ExponentialCapacity`]: `N` identical robots with the exponential battery (5.6).
//! * [`HeterogeneousCapacity`]: robots with their own `(k_e, k_b)`, a common `V0` and `V_lb`
//!   (Remark 9; (5.41) simplifies to: the fastest discharger sets the limit).
//! * [`LinearCapacity`]: `n` identical robots with the linear battery (4.6).
//!
//! Each answers the limits of its model and [checks](ExponentialCapacity::check) a requested
//! separation `δ_t`, returning a [`Verdict`] that lists every violated [`Limit`] with its
//! amount. [`capacity_report`] turns a [`CapacityQuery`] into the [`CapacityReport`] that the
//! `homeward-station capacity` command prints and the station service publishes.
//!
//! Times are in seconds, voltages in volts; the linear model's energy `E` is in the units of
//! its parameters.

use std::collections::BTreeSet;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::battery::{BatteryError, ExponentialBattery, LinearBattery};
use crate::ids::RobotId;

mod exponential;
mod heterogeneous;
mod linear;
mod report;
#[cfg(test)]
mod tests;
mod verdict;

pub use exponential::*;
pub use heterogeneous::*;
pub use linear::*;
pub use report::*;
pub use verdict::*;

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// Why a capacity query was refused. Every variant names the offending parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CapacityError {
    /// A battery parameter or `v_lb` is invalid.
    #[error(transparent)]
    Battery(#[from] BatteryError),
    /// One robot's battery parameters of a heterogeneous fleet are invalid.
    #[error("robot `{id}`: {source}")]
    Robot {
        id: RobotId,
        #[source]
        source: BatteryError,
    },
    /// `robots` is zero (or a heterogeneous fleet lists no robot).
    #[error("`robots` must be at least 1 (got {got})")]
    Robots { got: u64 },
    /// `t_ch` is negative, NaN or infinite.
    #[error("`t_ch` must be a finite, non-negative time in seconds (got {value})")]
    ChargingTime { value: f64 },
    /// `delta_t` is zero, negative, NaN or infinite.
    #[error("`delta_t` must be a finite, positive time in seconds (got {value})")]
    Separation { value: f64 },
    /// A heterogeneous fleet's robot has a `v0` other than the fleet's (Remark 9 needs a
    /// common `V0`).
    #[error(
        "heterogeneous fleets need a common `v0`: robot `{id}` has v0 = {robot_v0} V, \
         the fleet {fleet_v0} V"
    )]
    V0Mismatch {
        id: RobotId,
        robot_v0: f64,
        fleet_v0: f64,
    },
    /// Two robots of a heterogeneous fleet share an id.
    #[error("robot id `{id}` appears more than once in the fleet")]
    DuplicateRobot { id: RobotId },
}

fn check_robots(robots: u64) -> Result<u32, CapacityError> {
    if robots == 0 {
        return Err(CapacityError::Robots { got: robots });
    }
    // More robots than a u32 holds is not a fleet; saturate rather than fail.
    Ok(u32::try_from(robots).unwrap_or(u32::MAX))
}

fn check_t_ch(t_ch: f64) -> Result<f64, CapacityError> {
    crate::site::check_charging_time("t_ch", t_ch)
        .map_err(|e| CapacityError::ChargingTime { value: e.value })
}

/// Check a requested separation: finite and positive.
pub fn check_delta_t(delta_t: f64) -> Result<f64, CapacityError> {
    if delta_t.is_finite() && delta_t > 0.0 {
        Ok(delta_t)
    } else {
        Err(CapacityError::Separation { value: delta_t })
    }
}

// ---------------------------------------------------------------------------------------------
// The formulas
// ---------------------------------------------------------------------------------------------

/// Keep this share of `δ_t,cr` when the configured `δ_t` is more than the robots in view can
/// keep: the largest separation the station can still serve, with room for gossip delays.
pub const OVER_CAPACITY_SHARE: f64 = 0.95;

/// s, the separation to keep: `δ_t`, or [`OVER_CAPACITY_SHARE`] of `δ_t,cr` when `δ_t` is more
/// than the fleet can keep (energy first).
pub fn separation_kept(delta_t: f64, delta_t_cr: f64) -> f64 {
    if delta_t > delta_t_cr {
        OVER_CAPACITY_SHARE * delta_t_cr
    } else {
        delta_t
    }
}

/// Maximum separation for `robots` robots (5.38): `δ_t,cr = (T_a,full + T_ch) / N`.
/// With a heterogeneous fleet pass the fastest discharger's `T_a,full` (Remark 9, errata).
/// `robots` must be at least 1.
pub fn exponential_delta_t_cr(t_a_full: f64, t_ch: f64, robots: u32) -> f64 {
    (t_a_full + t_ch) / f64::from(robots)
}

/// Maximum charging time (5.40): `T_ch,cr = T_a,full / (N − 1)`; `None` for a single robot
/// (nobody else arrives while it charges).
pub fn exponential_t_ch_cr(t_a_full: f64, robots: u32) -> Option<f64> {
    (robots >= 2).then(|| t_a_full / f64::from(robots - 1))
}

/// Highest `V_m` the schedule needs, (5.37) at equality:
/// `V̄_m = V0 − k_b + e^{(N−1) k_e δ_t} (k_b + V_lb − V0)`: the `V_m` whose arrival from `V0`
/// comes `(N − 1) δ_t` before the arrival with `V_m = V_lb`.
pub fn exponential_v_m_bar(
    battery: &ExponentialBattery,
    v_lb: f64,
    robots: u32,
    delta_t: f64,
) -> f64 {
    battery.v_m_for_advance(v_lb, f64::from(robots.saturating_sub(1)) * delta_t)
}

/// Maximum separation for `n` robots with the linear model (4.32):
/// `δ_t,cr = (1 + k_e/k_ch)(E_max − E_lb) / (k_e [1 + (2 + k_e/k_ch)(n − 1)])`.
/// `robots` must be at least 1.
pub fn linear_delta_t_cr(battery: &LinearBattery, robots: u32) -> f64 {
    let r = battery.k_e() / battery.k_ch();
    let span = battery.e_max() - battery.e_lb();
    (1.0 + r) * span / (battery.k_e() * (1.0 + (2.0 + r) * f64::from(robots.saturating_sub(1))))
}

/// Highest `E_min` of the first robot to recharge (4.28), at equality:
/// `Ē_m = ((1 + k_e/k_ch) E_max + E_lb − δ_t k_e) / (2 + k_e/k_ch)`.
pub fn linear_e_m_bar(battery: &LinearBattery, delta_t: f64) -> f64 {
    let r = battery.k_e() / battery.k_ch();
    ((1.0 + r) * battery.e_max() + battery.e_lb() - delta_t * battery.k_e()) / (2.0 + r)
}

/// The largest `n` in `1..=hi` with `feasible(n)`, for a `feasible` that holds for all `n` up
/// to some point and for none after it; 0 if `feasible(1)` fails.
fn largest_feasible(hi: u32, feasible: impl Fn(u32) -> bool) -> u32 {
    if hi == 0 || !feasible(1) {
        return 0;
    }
    let (mut lo, mut hi) = (1u32, hi);
    // Invariant: feasible(lo); everything above `hi` infeasible.
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        if feasible(mid) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    lo
}

/// A safe upper bracket for a robot count estimated as `x`: `floor(x) + 2`, within `u32`.
fn bracket(x: f64) -> u32 {
    if x.is_nan() || x < 0.0 {
        1
    } else {
        // `as` saturates for large and infinite values.
        (x.floor() as u32).saturating_add(2)
    }
}
