//! Each plausibility verdict: a case that must fail, and its honest counterpart.

use super::*;

/// The reason `robot` is quarantined at `now`, if it is.
fn reason(t: &PeerTable, robot: &str, now: f64) -> Option<Suspicion> {
    t.quarantine(&id(robot), now).map(|q| q.reason)
}

#[test]
fn t_a_must_be_the_arrival_time_of_its_own_model() {
    let mut t = patient_table();
    let mut off = est("a", 1, 0, 10.0);
    off.t_a += 0.4;
    feed_clean(&mut t, off.clone());
    off.seq += 1;
    off.t_a += 0.2;
    assert_eq!(
        t.offer(off, 10.0),
        Ok(Accepted::Update),
        "stored, then judged"
    );
    assert_eq!(reason(&t, "a", 10.0), Some(Suspicion::InconsistentArrival));
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 1);
    assert_eq!(t.view_len(10.0), 0);
}

#[test]
fn a_phantom_with_a_pinned_short_t_a_is_refused_at_once() {
    let mut t = patient_table();
    let mut phantom = est("ghost", 1, 0, 10.0);
    phantom.phase = Phase::Returning;
    phantom.t_a = 30.0;
    assert_eq!(t.offer(phantom, 10.0), Ok(Accepted::New));
    assert_eq!(
        reason(&t, "ghost", 10.0),
        Some(Suspicion::InconsistentArrival)
    );
    let mut out = Vec::new();
    t.view(10.0, &mut out);
    assert!(out.is_empty(), "it drags no arrival target");
}

#[test]
fn undefined_arrival_times_are_inconsistent() {
    let mut t = patient_table();
    let mut e = est("a", 1, 0, 10.0);
    // Below the model's asymptote V0 − k_b: (5.20) is the log of a negative number.
    e.v_m = 6.8;
    e.t_a = 100.0;
    assert!(t.offer(e, 10.0).is_ok());
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 1);
    assert_eq!(t.suspicion_count(Suspicion::VmBelowFloor), 1);
    assert_eq!(reason(&t, "a", 10.0), Some(Suspicion::InconsistentArrival));
}

#[test]
fn v_m_must_not_be_below_the_floor() {
    let mut t = patient_table();
    let mut at_floor = Honest::new("a", TABLE_5_1, 7.9, 7.2);
    feed_clean(&mut t, at_floor.step(1.0, Phase::Mission));
    let mut below = Honest::new("b", TABLE_5_1, 7.9, 7.19);
    assert!(t.offer(below.step(1.0, Phase::Mission), 1.0).is_ok());
    assert_eq!(reason(&t, "b", 1.0), Some(Suspicion::VmBelowFloor));
    assert_eq!(t.suspicion_count(Suspicion::VmBelowFloor), 1);
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 0);
}

/// A peer that reports the same voltage (and so the same consistent `t_a`) while its stamps
/// advance: its arrival never comes.
#[test]
fn a_pinned_t_a_with_constant_voltage_is_not_discharging() {
    let d = TABLE_5_1;
    let v = 7.9;
    let v_m = battery(&d).discharge(v, 30.0);
    let mut t = patient_table();
    let mut e = Estimate {
        phase: Phase::Returning,
        v_m,
        t_a: consistent_t_a(&d, v, v_m),
        ..est("ghost", 1, 0, 0.0)
    };
    assert!((e.t_a - 30.0).abs() < 1e-9);
    for s in 0..60 {
        e.seq = s;
        e.stamp = s as f64;
        feed_clean(&mut t, e.clone());
    }
    e.seq = 60;
    e.stamp = 60.0;
    assert!(t.offer(e, 60.0).is_ok());
    assert_eq!(reason(&t, "ghost", 60.0), Some(Suspicion::NotDischarging));
}

#[test]
fn a_small_rise_away_from_the_station_is_not_discharging() {
    let mut t = patient_table();
    let mut e = est("a", 1, 0, 0.0);
    feed_clean(&mut t, e.clone());
    // +50 mV, under the 10 % of V0 − V_lb that would mean a recharge.
    e.seq = 1;
    e.stamp = 60.0;
    e.voltage += 0.05;
    e.t_a = consistent_t_a(&exp(&e), e.voltage, e.v_m);
    assert!(t.offer(e, 60.0).is_ok());
    assert_eq!(reason(&t, "a", 60.0), Some(Suspicion::NotDischarging));
}

/// The ratio threshold: a battery draining at a fifth of its model is suspect, at a third
/// it is not.
#[test]
fn the_discharge_ratio_is_the_threshold() {
    for (rate, suspect) in [(0.2, true), (0.33, false)] {
        let mut t = patient_table();
        let mut h = Honest::new("a", TABLE_5_1, 7.95, 7.3);
        h.true_rate = rate;
        let mut quarantined = false;
        for _ in 0..601 {
            let e = h.step(1.0, Phase::Mission);
            let now = e.stamp;
            assert!(t.offer(e, now).is_ok());
            quarantined |= t.quarantine(&id("a"), now).is_some();
        }
        assert_eq!(quarantined, suspect, "true rate {rate}");
        let expected = if suspect { 10 } else { 0 };
        assert_eq!(t.suspicion_count(Suspicion::NotDischarging), expected);
    }
}

#[test]
fn returning_past_its_full_discharge_is_overdue() {
    let d = TABLE_5_2;
    let limit = battery(&d).full_discharge_time(d.v_lb) + 60.0;
    let mut t = patient_table();
    let mut h = Honest::new("a", d, d.v0, d.v_lb);
    feed_clean(&mut t, h.e.clone());
    let since = 1.0;
    while h.e.stamp + 1.0 - since <= limit {
        feed_clean(&mut t, h.step(1.0, Phase::Returning));
    }
    let e = h.step(1.0, Phase::Returning);
    assert!(e.stamp - since > limit);
    let now = e.stamp;
    assert!(t.offer(e, now).is_ok());
    assert_eq!(reason(&t, "a", now), Some(Suspicion::Overdue));
    assert_eq!(t.suspicion_count(Suspicion::NotDischarging), 0);
    assert_eq!(t.suspicion_count(Suspicion::InconsistentArrival), 0);
}

#[test]
fn leaving_the_returning_phase_ends_the_stretch() {
    let d = TABLE_5_2;
    let t_full = battery(&d).full_discharge_time(d.v_lb);
    let mut t = patient_table();
    let mut h = Honest::new("a", d, d.v0, d.v_lb);
    h.charge_rate = 1.0;
    for _ in 0..2 {
        // Two stretches that only together exceed the limit.
        for _ in 0..(0.6 * t_full) as u32 {
            feed_clean(&mut t, h.step(1.0, Phase::Returning));
        }
        for _ in 0..10 {
            feed_clean(&mut t, h.step(1.0, Phase::Charging));
        }
    }
    assert_eq!(Suspicion::ALL.map(|s| t.suspicion_count(s)), [0; 6]);
}

/// A table that knows the station (at the origin, δ 0.3 m) and the fleet's top speed (0.3 m/s).
fn sited_table() -> PeerTable {
    PeerTable::new(
        id("me"),
        99,
        PeerTableConfig {
            max_age: 1e6,
            require_liveliness: false,
            station: Some(PeerSite {
                center: [0.0, 0.0],
                radius: 0.3,
                max_speed: 0.3,
            }),
            ..PeerTableConfig::default()
        },
    )
}

/// A mission estimate at `position` whose consistent `t_a` is about `t_a` s.
fn at(robot: &str, position: [f64; 2], t_a: f64, phase: Phase) -> Estimate {
    let b = battery(&TABLE_5_1);
    let voltage = 7.9;
    let v_m = b.floor() + (voltage - b.floor()) * (-b.k_e() * t_a).exp();
    Estimate {
        position,
        v_m,
        t_a: consistent_t_a(&TABLE_5_1, voltage, v_m),
        phase,
        ..est(robot, 1, 0, 10.0)
    }
}

#[test]
fn a_peer_on_its_mission_must_be_able_to_reach_the_station_within_its_t_a() {
    let mut t = sited_table();
    // 3 m out: 2.7 m to the edge, 9 s at the top speed.
    assert!(t
        .offer(at("far", [3.0, 0.0], 5.0, Phase::Mission), 10.0)
        .is_ok());
    assert_eq!(reason(&t, "far", 10.0), Some(Suspicion::Unreachable));
    // Honest: 9.5 s is enough; a returning robot (maybe racing home short of energy) is exempt.
    assert!(t
        .offer(at("near", [3.0, 0.0], 9.5, Phase::Mission), 10.0)
        .is_ok());
    assert!(t
        .offer(at("home", [3.0, 0.0], 5.0, Phase::Returning), 10.0)
        .is_ok());
    assert_eq!(reason(&t, "near", 10.0), None);
    assert_eq!(reason(&t, "home", 10.0), None);
    // Without a site, positions are not judged.
    let mut plain = patient_table();
    assert!(plain
        .offer(at("far", [3.0, 0.0], 5.0, Phase::Mission), 10.0)
        .is_ok());
    assert_eq!(reason(&plain, "far", 10.0), None);
}
