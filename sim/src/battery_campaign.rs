//! The battery campaign: how the fleet fares when the true batteries differ from the model,
//! with and without the online estimator (docs/estimator.md).
//!
//! Each condition sets the scenario's `[truth]`; every run has `δ_t` at a share of the *true*
//! fleet's `δ_t,cr` (each robot's drawn battery, aged to the last charge), so the schedule is
//! feasible for the batteries the robots really have.

use super::scenario::{Scenario, ScenarioError, TruthConfig};
use serde::Serialize;

/// One battery condition of the campaign.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Condition {
    pub name: &'static str,
    pub truth: TruthConfig,
    /// Whether the spacing claim (99 % of the pairs within `δ_t − 1 %`) is made under it;
    /// `false` for a stress condition beyond what the defaults are said to tolerate, where
    /// only the energy guarantee is claimed.
    pub spacing_claimed: bool,
}

const NONE: TruthConfig = TruthConfig::EXACT;

const SPREAD_5: TruthConfig = TruthConfig {
    k_e_spread: 0.05,
    k_b_spread: 0.05,
    ..NONE
};

/// The conditions, in the order the report lists them.
pub const CONDITIONS: [Condition; 9] = [
    Condition {
        name: "exact",
        truth: NONE,
        spacing_claimed: true,
    },
    Condition {
        name: "spread_5",
        truth: SPREAD_5,
        spacing_claimed: true,
    },
    Condition {
        name: "spread_10",
        truth: TruthConfig {
            k_e_spread: 0.10,
            k_b_spread: 0.10,
            ..NONE
        },
        spacing_claimed: true,
    },
    Condition {
        name: "fast_10",
        truth: TruthConfig {
            k_e_mismatch: 0.10,
            ..NONE
        },
        spacing_claimed: true,
    },
    Condition {
        name: "noise_10mv",
        truth: TruthConfig {
            noise_std: 0.01,
            ..SPREAD_5
        },
        spacing_claimed: true,
    },
    Condition {
        name: "noise_20mv",
        truth: TruthConfig {
            noise_std: 0.02,
            ..SPREAD_5
        },
        spacing_claimed: false,
    },
    Condition {
        name: "ageing",
        truth: TruthConfig {
            ageing: 0.005,
            ..SPREAD_5
        },
        spacing_claimed: true,
    },
    Condition {
        name: "sag",
        truth: TruthConfig {
            sag: 0.1,
            ..SPREAD_5
        },
        spacing_claimed: true,
    },
    Condition {
        name: "all",
        truth: TruthConfig {
            k_e_spread: 0.10,
            k_b_spread: 0.10,
            noise_std: 0.01,
            ageing: 0.005,
            sag: 0.1,
            ..NONE
        },
        spacing_claimed: true,
    },
];

/// The scenario of one cell: `base` under `condition`, the estimator on or off, `δ_t` at
/// `share` of the true fleet's `δ_t,cr`, `cycles` charges, no time series.
pub fn cell(
    base: &Scenario,
    condition: &Condition,
    estimator: bool,
    share: f64,
    cycles: u32,
) -> Result<Scenario, ScenarioError> {
    let mut s = base.clone();
    s.name = format!(
        "{}.{}.{}",
        base.name,
        condition.name,
        if estimator { "on" } else { "off" }
    );
    s.truth = condition.truth;
    s.estimator.enabled = estimator;
    s.delta_t_true_share = share;
    s.cycles = cycles;
    s.record_period = 0.0;
    s.validate()?;
    Ok(s)
}
