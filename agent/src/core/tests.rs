//! The core driven directly, with the fleet time passed in.

use super::*;
use crate::config::ENV_PREFIX;
use crate::status::AlarmKind;
use homeward_common::battery::ExponentialBattery;
use homeward_common::battery::TABLE_5_1;
use homeward_common::ids::FleetId;
use homeward_common::wire::Phase;
use homeward_transport::config::{Loader, Override};

fn config(sets: &[&str]) -> AgentConfig {
    Loader::new(ENV_PREFIX)
        .overrides(
            sets.iter()
                .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
        )
        .load()
        .expect("valid config")
}

fn core(sets: &[&str]) -> AgentCore {
    AgentCore::new(&config(sets), 7).expect("core")
}

fn telemetry(stamp: f64, position: [f64; 2], voltage: f64) -> Vec<u8> {
    wire::encode_json(&Telemetry {
        stamp,
        position,
        heading: None,
        voltage: Some(voltage),
        energy: None,
        power: None,
    })
    .expect("valid telemetry")
}

fn nominal(stamp: f64, u: [f64; 2]) -> Vec<u8> {
    wire::encode_json(&Nominal { stamp, u }).expect("valid nominal")
}

fn rejected(c: &AgentCore, input: &str, reason: &str) -> u64 {
    c.status(0.0, 0.0)
        .rejected
        .get(input)
        .and_then(|m| m.get(reason))
        .copied()
        .unwrap_or(0)
}

fn fleet() -> FleetId {
    FleetId::new("default").expect("id")
}

#[test]
fn each_telemetry_sample_is_answered_at_once_with_an_expiring_command() {
    let mut c = core(&[]);
    c.on_nominal(10.0, &nominal(10.0, [0.1, 0.0]));
    let cmd = c
        .on_telemetry(10.02, &telemetry(10.0, [1.0, 0.0], 8.0))
        .expect("a command answers the sample");
    assert_eq!(cmd.telemetry_stamp, Some(10.0));
    assert_eq!(cmd.stamp, 10.02);
    assert!((cmd.valid_until - 10.52).abs() < 1e-12, "ttl 0.5 s at ×1");
    assert_eq!(cmd.mode, CommandMode::Passed, "the nominal is safe here");
    assert_eq!(cmd.u, [0.1, 0.0]);
    // Fresh input: the watchdog stays quiet.
    assert!(c.watchdog(10.5).is_none());
}

#[test]
fn lost_input_has_its_own_modes_and_follows_the_policy() {
    let mut c = core(&[]);
    // No telemetry ever: stop.
    let cmd = c.watchdog(1.0).expect("loss command");
    assert_eq!(
        (cmd.mode, cmd.u, cmd.telemetry_stamp),
        (CommandMode::LostStop, [0.0, 0.0], None)
    );
    assert!(c
        .status(1.0, 0.0)
        .alarms
        .iter()
        .any(|a| a.kind == AlarmKind::InputLost));
    // Telemetry, then silence past the timeout (1 s).
    c.on_telemetry(2.0, &telemetry(2.0, [2.0, 0.0], 8.0))
        .expect("stepped");
    assert!(c.status(2.0, 0.0).alarms.is_empty(), "back: no alarm");
    assert!(c.watchdog(2.9).is_none());
    assert_eq!(c.watchdog(3.1).map(|c| c.mode), Some(CommandMode::LostStop));

    let mut r = core(&["control.on_telemetry_loss=\"straight_return\""]);
    r.on_telemetry(2.0, &telemetry(2.0, [2.0, 0.0], 8.0))
        .expect("stepped");
    let cmd = r.watchdog(3.5).expect("loss command");
    assert_eq!(cmd.mode, CommandMode::LostReturn);
    assert!(
        (cmd.u[0] + 0.1).abs() < 1e-12 && cmd.u[1] == 0.0,
        "{:?}",
        cmd.u
    );
}

#[test]
fn stale_future_replayed_frozen_and_implausible_telemetry_is_refused() {
    let mut c = core(&[]);
    assert!(c
        .on_telemetry(10.0, &telemetry(8.0, [1.0, 0.0], 8.0))
        .is_none());
    assert!(c
        .on_telemetry(10.0, &telemetry(10.5, [1.0, 0.0], 8.0))
        .is_none());
    assert!(c
        .on_telemetry(10.0, &telemetry(10.0, [1.0, 0.0], 8000.0))
        .is_none());
    assert!(c
        .on_telemetry(10.0, &telemetry(10.0, [1.0, 0.0], 6.5))
        .is_none());
    assert!(c
        .on_telemetry(10.0, br#"{"stamp": 10, "position": [1, 0]}"#)
        .is_none());
    assert!(c.on_telemetry(10.0, b"not json").is_none());
    assert_eq!(rejected(&c, "telemetry", "too_old"), 1);
    assert_eq!(rejected(&c, "telemetry", "from_future"), 1);
    assert_eq!(rejected(&c, "telemetry", "implausible_voltage"), 2);
    assert_eq!(rejected(&c, "telemetry", "missing_voltage"), 1);
    assert_eq!(rejected(&c, "telemetry", "malformed"), 1);
    // Still no usable input: the watchdog stops the robot.
    assert_eq!(
        c.watchdog(10.1).map(|c| c.mode),
        Some(CommandMode::LostStop)
    );

    // A good sample moves the robot; the same sample again is a replay.
    c.on_nominal(10.0, &nominal(10.0, [0.2, 0.0]));
    let first = c.on_telemetry(10.0, &telemetry(10.0, [1.0, 0.0], 8.0));
    assert!(first.is_some_and(|c| c.u[0] > 0.0));
    assert!(c
        .on_telemetry(10.1, &telemetry(10.0, [1.0, 0.0], 8.0))
        .is_none());
    assert!(c
        .on_telemetry(10.1, &telemetry(9.9, [1.0, 0.0], 8.0))
        .is_none());
    assert_eq!(rejected(&c, "telemetry", "not_increasing"), 2);
    // Re-stamped but unchanged while told to move: frozen after 1 s.
    let mut last = None;
    for k in 1..=15 {
        let s = 10.0 + 0.1 * f64::from(k);
        c.on_nominal(s, &nominal(s, [0.2, 0.0]));
        last = Some(c.on_telemetry(s, &telemetry(s, [1.0, 0.0], 8.0)));
    }
    assert_eq!(last, Some(None), "refused once frozen");
    assert!(rejected(&c, "telemetry", "frozen") >= 4);
    // The last accepted sample (11.1 s) goes stale: the loss policy applies.
    assert!(c.watchdog(12.0).is_none());
    assert_eq!(
        c.watchdog(12.2).map(|c| c.mode),
        Some(CommandMode::LostStop)
    );
}

#[test]
fn stale_nominals_count_as_zero() {
    let mut c = core(&[]);
    c.on_nominal(10.0, &nominal(10.0, [0.2, 0.0]));
    c.on_nominal(10.0, &nominal(9.0, [0.2, 0.0]));
    c.on_nominal(10.0, &nominal(11.0, [0.2, 0.0]));
    assert_eq!(rejected(&c, "nominal", "not_increasing"), 1);
    assert_eq!(rejected(&c, "nominal", "from_future"), 1);
    let cmd = c
        .on_telemetry(11.5, &telemetry(11.5, [1.0, 0.0], 8.0))
        .expect("stepped");
    assert_eq!(cmd.u, [0.0, 0.0], "the nominal is 1.5 s old");
    assert_eq!(c.status(11.5, 0.0).control.nominal_stale_steps, 1);
}

#[test]
fn the_estimate_is_self_consistent_and_stamped_with_its_measurement() {
    let mut c = core(&[]);
    c.on_telemetry(20.0, &telemetry(19.9, [1.5, 0.5], 7.9))
        .expect("stepped");
    let e = c.estimate().expect("an estimate after the first step");
    assert_eq!(e.stamp, 19.9);
    assert_eq!(e.voltage, 7.9);
    let b = TABLE_5_1.battery();
    assert!((e.t_a - b.arrival_time(e.voltage, e.v_m)).abs() < 1e-9);
    assert_eq!((e.seq, e.incarnation), (1, 7));
    assert_eq!(c.estimate().map(|e| e.seq), Some(2));
}

#[test]
fn holding_in_the_station_is_not_a_lost_input() {
    let mut c = core(&[]);
    let cmd = c
        .on_telemetry(1.0, &telemetry(1.0, [0.1, 0.0], 7.4))
        .expect("stepped");
    assert_eq!((cmd.mode, cmd.u), (CommandMode::Hold, [0.0, 0.0]));
    let s = c.status(1.0, 0.0);
    assert_eq!(
        s.state.as_ref().map(|st| (st.phase, st.arrivals)),
        Some((Phase::Charging, 1))
    );
    // Charged (V back at V0): the mission's command passes, and the charge is counted.
    c.on_nominal(2.0, &nominal(2.0, [0.2, 0.0]));
    let cmd = c
        .on_telemetry(2.0, &telemetry(2.0, [0.1, 0.0], 8.1))
        .expect("stepped");
    assert_eq!(cmd.mode, CommandMode::Passed);
    c.on_telemetry(3.0, &telemetry(3.0, [0.5, 0.0], 8.1));
    assert_eq!(c.status(3.0, 0.0).state.map(|s| s.charges), Some(1));
}

#[test]
fn a_robot_short_of_energy_is_sent_home_at_full_speed_with_an_alarm() {
    let mut c = core(&[]);
    // At 2.5 m the return at v_r takes 22 s and costs ≈ 8 mV from 7.205 V: it would arrive
    // below V_lb.
    c.on_nominal(1.0, &nominal(1.0, [0.3, 0.0]));
    let cmd = c
        .on_telemetry(1.0, &telemetry(1.0, [2.5, 0.0], 7.205))
        .expect("stepped");
    assert_eq!(cmd.mode, CommandMode::FallbackReturn);
    assert!(
        (cmd.u[0] + 0.3).abs() < 1e-12,
        "u_max toward the station: {:?}",
        cmd.u
    );
    let s = c.status(1.0, 0.0);
    assert_eq!((s.control.fallbacks, s.control.short_of_energy), (1, 1));
    assert!(
        s.alarms.iter().any(|a| a.kind == AlarmKind::Fallback),
        "{:?}",
        s.alarms
    );
    assert!(s.state.is_some_and(|st| st.v_m >= 7.201 - 1e-12));
}

/// An honest-looking peer estimate (consistent `t_a`) of `robot` at `stamp`.
fn peer_estimate(robot: &str, seq: u64, stamp: f64, voltage: f64, v_m: f64) -> (String, Vec<u8>) {
    let d = TABLE_5_1;
    let b = ExponentialBattery::new(d.v0, d.k_b, d.k_e).expect("valid");
    let id = RobotId::new(robot).expect("id");
    let e = Estimate {
        robot: id.clone(),
        seq,
        incarnation: 99,
        stamp,
        position: [2.0, 2.0],
        voltage,
        v_m,
        t_a: b.arrival_time(voltage, v_m),
        phase: Phase::Mission,
        discharge: d.into(),
    };
    (keys::estimate(&fleet(), &id), wire::encode(&e))
}

#[test]
fn a_fleet_the_station_cannot_serve_raises_the_alarm_and_keeps_what_it_can() {
    // δ_t 165 s with 9 robots in view: δ_t,cr = (1174 + 25)/9 ≈ 133 s.
    let mut c = core(&["model.delta_t=165", "peers.require_liveliness=false"]);
    for k in 0..8 {
        let (key, bytes) = peer_estimate(&format!("p{k}"), 1, 10.0, 8.0 - 0.05 * f64::from(k), 7.3);
        c.on_estimate(10.0, &key, &bytes);
    }
    assert_eq!(c.peers().view_len(10.0), 8);
    c.on_telemetry(10.0, &telemetry(10.0, [1.0, 1.0], 8.0))
        .expect("stepped");
    let s = c.status(10.0, 0.0);
    let cap = s.capacity.expect("capacity figures");
    assert_eq!(cap.robots, 9);
    assert!(
        cap.over_capacity && (cap.delta_t_cr - 133.2).abs() < 0.2,
        "{cap:?}"
    );
    assert!((cap.delta_t_kept - 0.95 * cap.delta_t_cr).abs() < 1e-9);
    assert!(s.alarms.iter().any(|a| a.kind == AlarmKind::OverCapacity));
    assert_eq!(s.diagnostics.map(|d| d.delta_t), Some(cap.delta_t_kept));
}

#[test]
fn a_phantom_with_a_pinned_arrival_time_is_quarantined() {
    let mut c = core(&["peers.require_liveliness=false"]);
    // Consistent, but its voltage never runs down while its stamps advance.
    for k in 0..=70 {
        let t = 10.0 + f64::from(k);
        let (key, bytes) = peer_estimate("ghost", 1 + k as u64, t, 7.9, 7.88);
        c.on_estimate(t, &key, &bytes);
    }
    let s = c.status(80.0, 0.0);
    assert_eq!(s.suspicions.get("not_discharging"), Some(&1));
    assert_eq!(c.peers().view_len(80.0), 0);
    assert!(s
        .alarms
        .iter()
        .any(|a| a.kind == AlarmKind::PeerQuarantined));
    let line = s
        .peers
        .entries
        .iter()
        .find(|p| p.robot == "ghost")
        .expect("listed");
    assert!(line
        .quarantine
        .as_ref()
        .is_some_and(|q| q.reason == "not_discharging"));
}

#[test]
fn a_hijacked_incarnation_cannot_lock_the_real_robot_out() {
    let mut c = core(&["peers.require_liveliness=false"]);
    let (key, bytes) = peer_estimate("r2", 10, 10.0, 8.0, 7.5);
    c.on_estimate(10.0, &key, &bytes);
    let (_, forged) = peer_estimate("r2", u64::MAX - 5, 10.1, 8.0, 7.5);
    c.on_estimate(10.1, &key, &forged);
    let (_, next) = peer_estimate("r2", 11, 10.2, 7.9999, 7.5);
    c.on_estimate(10.2, &key, &next);
    let entry = c
        .peers()
        .get(&RobotId::new("r2").expect("id"))
        .expect("known");
    assert_eq!(entry.estimate.seq, 11, "the real stream goes on");
    assert_eq!(c.status(10.2, 0.0).rejected["estimate"]["seq_jump"], 1);
}

#[test]
fn with_the_estimator_the_core_fits_its_battery_reports_it_and_restores_it() {
    let sets = ["estimator.enabled=true"];
    let mut c = core(&sets);
    // A battery 8 % faster than the configured model, sampled at 10 Hz for 200 s.
    let truth = TABLE_5_1.with_k_e(0.0012 * 1.08).expect("valid");
    let mut v = 8.1;
    for k in 0..2000 {
        let t = 10.0 + 0.1 * f64::from(k);
        c.on_nominal(t, &nominal(t, [0.05, 0.0]));
        c.on_telemetry(t, &telemetry(t, [1.0, 0.0], v));
        v = truth.discharge(v, 0.1);
    }
    let status = c.status(210.0, 0.0);
    let report = status.estimator.expect("reported with the estimator on");
    assert_eq!(report.samples, 2000);
    assert_eq!(report.configured.k_e, 0.0012);
    // The energy row's model is more pessimistic than the one arrival times use.
    let (fitted, conservative) = (report.fitted, report.conservative);
    let t = |b: homeward_common::battery::BatterySettings| {
        b.build().expect("valid").full_discharge_time(7.2)
    };
    assert!(
        t(conservative) < t(fitted),
        "{conservative:?} vs {fitted:?}"
    );
    assert!(!status
        .alarms
        .iter()
        .any(|a| a.kind == AlarmKind::BatteryOutOfRange));
    // The gossiped model is the fitted one, and T_a is consistent with it.
    let e = c.estimate().expect("an estimate");
    let d = *e
        .discharge
        .exponential()
        .expect("FW1 gossips the exponential model");
    assert_eq!(d.k_e, fitted.k_e);
    let b = ExponentialBattery::new(d.v0, d.k_b, d.k_e).expect("valid");
    assert!((b.arrival_time(e.voltage, e.v_m) - e.t_a).abs() < 1e-6);
    // The fit survives a restart; another prior is refused and the fit starts over.
    let saved = c.estimator_state().expect("a state to save");
    let mut again = core(&sets);
    again.restore_estimator(&saved).expect("restores");
    let back = again.status(0.0, 0.0).estimator.expect("reported");
    assert_eq!(back.samples, 2000);
    let mut other = core(&["estimator.enabled=true", "estimator.k_e_range=0.2"]);
    assert!(other.restore_estimator(&saved).is_err());
    assert_eq!(
        other.status(0.0, 0.0).estimator.expect("reported").samples,
        0
    );
}

#[test]
fn the_estimator_needs_voltage_mode_and_valid_settings() {
    let bad = Loader::new(ENV_PREFIX)
        .overrides([
            Override::parse_assignment("--set", "estimator.forgetting=0").expect("assignment"),
        ])
        .load::<AgentConfig>();
    let err = bad.expect_err("forgetting 0 is refused").to_string();
    assert!(err.contains("estimator.forgetting"), "{err}");
    let bad = Loader::new(ENV_PREFIX)
        .overrides(
            ["estimator.enabled=true", "mode=\"path\""]
                .iter()
                .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
        )
        .load::<AgentConfig>();
    let err = bad.expect_err("path mode is refused").to_string();
    assert!(err.contains("estimator.enabled"), "{err}");
}
