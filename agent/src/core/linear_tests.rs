//! The core in `mode = "linear"` (chapter 4), driven directly.

use super::*;
use crate::config::ENV_PREFIX;
use homeward_common::battery::{TABLE_4_1, TABLE_5_1};
use homeward_common::ids::FleetId;
use homeward_common::wire::{DischargeModel, Phase};
use homeward_transport::config::{Loader, Override};

fn core(sets: &[&str]) -> AgentCore {
    let cfg: AgentConfig = Loader::new(ENV_PREFIX)
        .overrides(
            sets.iter()
                .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
        )
        .load()
        .expect("valid config");
    AgentCore::new(&cfg, 7).expect("core")
}

fn telemetry(stamp: f64, position: [f64; 2], e: f64) -> Vec<u8> {
    wire::encode_json(&Telemetry {
        stamp,
        position,
        heading: None,
        voltage: Some(e),
        energy: None,
        power: None,
    })
    .expect("valid telemetry")
}

fn peer(robot: &str, discharge: DischargeModel, stamp: f64) -> (String, Vec<u8>) {
    let (voltage, v_m) = match discharge {
        DischargeModel::Linear(_) => (12.0, 10.5),
        DischargeModel::Exponential(_) => (7.9, 7.4),
    };
    let id = RobotId::new(robot).expect("id");
    let e = Estimate {
        robot: id.clone(),
        seq: 1,
        incarnation: 3,
        stamp,
        position: [2.0, 0.0],
        voltage,
        v_m,
        t_a: discharge.arrival_time(voltage, v_m).expect("a model"),
        phase: Phase::Mission,
        discharge,
    };
    let fleet = FleetId::new("default").expect("id");
    (keys::estimate(&fleet, &id), wire::encode(&e))
}

#[test]
fn linear_mode_reads_e_steps_and_gossips_t_l_with_its_model() {
    let mut c = core(&["mode=linear", "peers.require_liveliness=false"]);
    assert!(c.linear().is_some() && c.voltage().is_none());
    let e_min = c.linear().expect("linear").e_min();
    let cmd = c
        .on_telemetry(5.0, &telemetry(5.0, [2.0, 0.0], 13.0))
        .expect("a command");
    assert_eq!(cmd.telemetry_stamp, Some(5.0));
    let e = c.estimate().expect("an estimate after the first step");
    assert_eq!(e.discharge, DischargeModel::from(TABLE_4_1));
    assert_eq!((e.voltage, e.v_m), (13.0, e_min));
    assert!(
        (e.t_a - (13.0 - e_min) / TABLE_4_1.k_e()).abs() < 1e-9,
        "(4.12)"
    );
    assert_eq!(e.phase, Phase::Mission);
    let s = c.status(5.0, 1.0);
    let st = s.state.expect("a state");
    assert_eq!(st.voltage, 13.0);
    let cap = s.capacity.expect("(4.32) for the robots in view");
    assert_eq!(cap.robots, 1);
    // Inside the region it charges in place: the phase says so, no Hold.
    let cmd = c
        .on_telemetry(6.0, &telemetry(6.0, [0.1, 0.0], 12.0))
        .expect("a command");
    assert_ne!(cmd.mode, CommandMode::Hold);
    assert_eq!(c.estimate().expect("estimate").phase, Phase::Charging);
    assert_eq!(c.status(6.0, 1.0).state.expect("state").arrivals, 1);
    // Implausible E (above E_max + 0.5) is refused.
    assert!(c
        .on_telemetry(7.0, &telemetry(7.0, [0.1, 0.0], 14.0))
        .is_none());
}

#[test]
fn the_other_model_is_refused_counted_and_never_a_peer() {
    let mut c = core(&["mode=linear", "peers.require_liveliness=false"]);
    let (key, bytes) = peer("r2", TABLE_5_1.into(), 1.0);
    c.on_estimate(1.0, &key, &bytes);
    let (key, bytes) = peer("r3", TABLE_4_1.into(), 1.0);
    c.on_estimate(1.0, &key, &bytes);
    let s = c.status(1.0, 1.0);
    assert_eq!(s.rejected["estimate"]["other_model"], 1);
    assert_eq!(s.peers.in_view, 1, "only the linear peer");
    assert!(c.peers().get(&RobotId::new("r2").expect("id")).is_none());
    // And FW1 refuses the linear one.
    let mut fw1 = core(&["peers.require_liveliness=false"]);
    fw1.on_estimate(1.0, &key, &bytes);
    let s = fw1.status(1.0, 1.0);
    assert_eq!(s.rejected["estimate"]["other_model"], 1);
    assert_eq!(s.peers.in_view, 0);
}
