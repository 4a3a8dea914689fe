//! Paths of FW2 (chapter 6): a planner's waypoints to the station, smoothed into `p(s)`.
//!
//! * [`smooth`]: the double-sigmoid path `p(s)` (6.6)–(6.10) and its tangent (6.23).
//! * [`spc`]: turning angles (6.45) and Sequential Path Construction (6.43).
//! * [`turning`]: the unicycle's turning reserve `δ̃(s)` (6.54)–(6.56), (6.62), (6.67).

pub mod heading;
pub mod smooth;
pub mod spc;
pub mod turning;

pub use heading::{HeadingReserve, HeadingTerms};
pub use smooth::{SmoothPath, Smoothing};
pub use spc::{sequential_path, total_turning, turning_angles};
pub use turning::{ReserveScheme, TurnProfile, TurningReserve};

/// Why a path was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("a path needs at least 2 waypoints (got {count})")]
    TooFewWaypoints { count: usize },
    #[error("waypoint {index} is not finite")]
    NotFinite { index: usize },
    #[error("the path has zero length: every waypoint is at the same place")]
    ZeroLength,
    #[error(transparent)]
    Value(#[from] crate::check::ValueError),
}

/// The logistic function `1/(1 + e^{−x})`, evaluated without overflow for any `x`: only
/// `e^{−|x|} ≤ 1` is ever computed.
#[inline]
pub(crate) fn logistic(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// `ln(1 + e^x)`, the integral of [`logistic`], without overflow.
#[inline]
pub(crate) fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logistic_is_stable_at_extremes() {
        assert_eq!(logistic(1e6), 1.0);
        assert_eq!(logistic(-1e6), 0.0);
        assert!((logistic(0.0) - 0.5).abs() < 1e-15);
        assert!((logistic(3.0) + logistic(-3.0) - 1.0).abs() < 1e-15);
        assert!(softplus(1e6).is_finite() && (softplus(1e6) - 1e6).abs() < 1e-9);
        assert!(softplus(-1e6) >= 0.0 && softplus(-1e6) < 1e-300);
        assert!((softplus(0.0) - 2f64.ln()).abs() < 1e-15);
    }
}
