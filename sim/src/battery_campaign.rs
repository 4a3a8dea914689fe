//! The battery campaign: how the fleet fares when the true batteries differ from the model,
//! with and without the online estimator (docs/estimator.md).
//!
//! Each condition sets the scenario's `[truth]`; every run has `δ_t` at a share of the *true*
//! fleet's `δ_t,cr` (each robot's drawn battery, aged to the last charge), so the schedule is
//! feasible for the batteries the robots really have. The `drive` condition instead makes each
//! body Appendix A's differential drive, whose battery drains with its motor currents
//! (docs/drive.md); its `δ_t` is the share of the model's `δ_t,cr`, as an operator would set it.

use super::drive::settings::DriveSettings;
use super::plant::Kinematics;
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
    /// The body in place of the scenario's (a truth plant with its own battery); `None` keeps
    /// the scenario's. Conditions with one run only when named (they are slow).
    pub body: Option<Kinematics>,
}

/// The `drive` condition's pack: Table A.2 at half its capacitance. At scale 1 the random walk
/// drains it at 0.45–0.69 mV/s (7 robots, 300 s, `DRIVE_HANDLE`); half of it lasts from `V0` to
/// `V_lb` about as long as Table 5.2 says (723 s): the chapter-5 robot's endurance.
pub const DRIVE_CAPACITY_SCALE: f64 = 0.5;
/// m, the `drive` condition's handle distance (Figure A.2's).
pub const DRIVE_HANDLE: f64 = 0.1;
/// A, the `drive_limited` condition's current limit `I_max` (A.10): each wheel's driver at
/// most `I_max/√2` = 0.35 A, about six times what a wheel draws cruising at the random walk's
/// 0.3 m/s, so the limit shapes only the starts and the turns.
pub const DRIVE_CURRENT_LIMIT: f64 = 0.5;

const DRIVE: DriveSettings = DriveSettings {
    capacity_scale: DRIVE_CAPACITY_SCALE,
    ..DriveSettings::APPENDIX_A
};

const NONE: TruthConfig = TruthConfig::EXACT;

const SPREAD_5: TruthConfig = TruthConfig {
    k_e_spread: 0.05,
    k_b_spread: 0.05,
    ..NONE
};

/// The conditions, in the order the report lists them.
pub const CONDITIONS: [Condition; 11] = [
    Condition {
        name: "exact",
        truth: NONE,
        spacing_claimed: true,
        body: None,
    },
    Condition {
        name: "spread_5",
        truth: SPREAD_5,
        spacing_claimed: true,
        body: None,
    },
    Condition {
        name: "spread_10",
        truth: TruthConfig {
            k_e_spread: 0.10,
            k_b_spread: 0.10,
            ..NONE
        },
        spacing_claimed: true,
        body: None,
    },
    Condition {
        name: "fast_10",
        truth: TruthConfig {
            k_e_mismatch: 0.10,
            ..NONE
        },
        spacing_claimed: true,
        body: None,
    },
    Condition {
        name: "noise_10mv",
        truth: TruthConfig {
            noise_std: 0.01,
            ..SPREAD_5
        },
        spacing_claimed: true,
        body: None,
    },
    Condition {
        name: "noise_20mv",
        truth: TruthConfig {
            noise_std: 0.02,
            ..SPREAD_5
        },
        spacing_claimed: false,
        body: None,
    },
    Condition {
        name: "ageing",
        truth: TruthConfig {
            ageing: 0.005,
            ..SPREAD_5
        },
        spacing_claimed: true,
        body: None,
    },
    Condition {
        name: "sag",
        truth: TruthConfig {
            sag: 0.1,
            ..SPREAD_5
        },
        spacing_claimed: true,
        body: None,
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
        body: None,
    },
    Condition {
        name: "drive",
        truth: NONE,
        spacing_claimed: false,
        body: Some(Kinematics::DifferentialDrive {
            handle: DRIVE_HANDLE,
            plant: DRIVE,
        }),
    },
    Condition {
        name: "drive_limited",
        truth: NONE,
        spacing_claimed: false,
        body: Some(Kinematics::DifferentialDrive {
            handle: DRIVE_HANDLE,
            plant: DriveSettings {
                current_limit: Some(DRIVE_CURRENT_LIMIT),
                ..DRIVE
            },
        }),
    },
];

/// The conditions `names` picks (in the report's order); none named: every condition that
/// keeps the scenario's body.
pub fn select(names: &[String]) -> Vec<&'static Condition> {
    CONDITIONS
        .iter()
        .filter(|c| {
            if names.is_empty() {
                c.body.is_none()
            } else {
                names.iter().any(|n| n == c.name)
            }
        })
        .collect()
}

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
    if let Some(body) = condition.body {
        s.body.kinematics = body;
        // An operator whose drivers limit the current sets the bound that limit gives.
        if let Kinematics::DifferentialDrive { plant, .. } = body {
            s.agent.drain_bound = plant.drain_bound(s.agent.u_max, s.agent.v_r);
        }
    }
    s.estimator.enabled = estimator;
    s.delta_t_true_share = share;
    s.cycles = cycles;
    s.record_period = 0.0;
    s.validate()?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drive_condition_runs_only_when_named_and_sets_the_body() {
        assert!(select(&[]).iter().all(|c| c.body.is_none()));
        assert_eq!(select(&[]).len(), CONDITIONS.len() - 2);
        let drive = select(&["drive".to_string()]);
        assert_eq!(drive.len(), 1);
        let base = Scenario::built_in("random_walk").expect("built in");
        let s = cell(&base, drive[0], true, 0.95, 3).expect("valid");
        assert_eq!(s.name, "random_walk.drive.on");
        let Kinematics::DifferentialDrive { handle, plant } = s.body.kinematics else {
            panic!("{:?}", s.body.kinematics);
        };
        assert_eq!(
            (handle, plant.capacity_scale),
            (DRIVE_HANDLE, DRIVE_CAPACITY_SCALE)
        );
        assert!(s.estimator.enabled && !drive[0].spacing_claimed);
        assert_eq!((plant.current_limit, s.agent.drain_bound), (None, None));
    }

    #[test]
    fn the_limited_drive_gives_its_agents_the_bound_of_its_limit() {
        let limited = select(&["drive_limited".to_string()]);
        let base = Scenario::built_in("random_walk").expect("built in");
        let s = cell(&base, limited[0], false, 0.95, 3).expect("valid");
        let Kinematics::DifferentialDrive { plant, .. } = s.body.kinematics else {
            panic!("{:?}", s.body.kinematics);
        };
        assert_eq!(plant.current_limit, Some(DRIVE_CURRENT_LIMIT));
        let bound = s.agent.drain_bound.expect("set from the limit");
        // √2 · 0.5 A out of (820 + 40.74) F / 2.
        assert!(
            (bound.rate - 0.5 * 2f64.sqrt() / 430.37).abs() < 1e-9,
            "{bound:?}"
        );
        assert_eq!(s.agent_params().expect("valid").drain_bound, Some(bound));
    }
}
