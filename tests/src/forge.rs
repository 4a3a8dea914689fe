//! What an attacker on the fleet network sends: well-formed estimates under any robot id.

use homeward_common::battery::TABLE_5_1;
use homeward_common::ids::RobotId;
use homeward_common::wire::{Discharge, Estimate, Phase};

/// A well-formed estimate of `robot` as incarnation `incarnation` (Table 5.2's battery with
/// discharge constant `k_e`), out on its mission at 8.0 V. Its `t_a` (300 s) is no arrival
/// time of its voltage, and its voltage never runs down: an honest table quarantines it.
/// Tests change the fields their attack needs.
pub fn forged_estimate(robot: &str, incarnation: u64, seq: u64, stamp: f64, k_e: f64) -> Estimate {
    Estimate {
        robot: RobotId::new(robot).expect("robot id"),
        seq,
        incarnation,
        stamp,
        position: [2.5, 2.5],
        voltage: 8.0,
        v_m: 7.5,
        t_a: 300.0,
        phase: Phase::Mission,
        discharge: Discharge { k_e, ..TABLE_5_1 }.into(),
    }
}
