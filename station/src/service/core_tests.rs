use super::*;
use homeward_common::capacity::{capacity_report, CapacityQuery, FleetDischarge};
use homeward_common::wire::{self, Estimate, Phase};

use crate::service::status::FleetKind;
use homeward_common::battery::TABLE_5_1;

fn log() -> LogStatus {
    LogStatus::default()
}

fn disc(k_e: f64) -> Discharge {
    Discharge { k_e, ..TABLE_5_1 }
}

fn core() -> StationCore {
    core_with(None)
}

/// A station `s` of fleet `f` at (1, 1), radius 0.3, δ_t 100 s (the board's tests use it too).
pub(crate) fn core_with(members: Option<&[&str]>) -> StationCore {
    core_for(members, PeerTableConfig::default().max_robots)
}

fn core_for(members: Option<&[&str]>, max_robots: usize) -> StationCore {
    StationCore::new(config_for(members, max_robots))
}

fn config_for(members: Option<&[&str]>, max_robots: usize) -> CoreConfig {
    CoreConfig {
        fleet: FleetId::new("f").expect("id"),
        station: StationId::new("s").expect("id"),
        position: [1.0, 1.0],
        occupancy: OccupancyConfig::new(0.3, 100.0),
        t_ch: 25.0,
        stale_after: 10.0,
        stats_window: 2,
        status_separations: 5,
        fallback_discharge: None,
        peers: PeerTableConfig {
            max_age: 10.0,
            max_future: 1.0,
            require_liveliness: false,
            members: members.map(|m| m.iter().map(|r| RobotId::new(*r).expect("id")).collect()),
            seq_slack: 1024,
            max_seq_rate: 1000.0,
            max_robots,
            ..PeerTableConfig::default()
        },
    }
}

fn est(robot: &str, seq: u64, stamp: f64, pos: [f64; 2], k_e: f64) -> (String, Vec<u8>) {
    let e = Estimate {
        robot: RobotId::new(robot).expect("id"),
        seq,
        incarnation: 7,
        stamp,
        position: pos,
        voltage: 8.0,
        v_m: 7.3,
        // Consistent with its own model, as an honest agent's (5.20).
        t_a: TABLE_5_1
            .with_k_e(k_e)
            .expect("battery")
            .arrival_time(8.0, 7.3),
        phase: Phase::Mission,
        discharge: disc(k_e).into(),
    };
    let key = keys::estimate(&FleetId::new("f").expect("id"), &e.robot);
    (key, wire::encode(&e))
}

fn feed(c: &mut StationCore, robot: &str, seq: u64, t: f64, pos: [f64; 2]) -> Vec<OccupancyEvent> {
    let (k, p) = est(robot, seq, t, pos, 0.0012);
    let mut ev = Vec::new();
    c.on_estimate(t, &k, &p, &mut ev).expect("accepted");
    ev
}

#[test]
fn estimates_move_the_tracker_by_distance_to_the_station() {
    let mut c = core();
    assert!(feed(&mut c, "a", 1, 0.0, [5.0, 1.0]).is_empty());
    let ev = feed(&mut c, "a", 2, 10.0, [1.1, 1.1]);
    assert!(matches!(ev[..], [OccupancyEvent::Arrival { cycle: 1, .. }]));
    let ev = feed(&mut c, "b", 1, 11.0, [1.0, 1.2]);
    assert!(matches!(ev[0], OccupancyEvent::Overlap { .. }), "{ev:?}");
    let (st, _) = c.status(12.0, &log());
    assert_eq!(st.occupancy, 2);
    assert_eq!(st.overlaps, 1);
    assert_eq!(st.counters.estimates_accepted, 3);
}

#[test]
fn bad_estimates_are_counted_by_reason() {
    let mut c = core();
    let mut ev = Vec::new();
    let (k, p) = est("a", 5, 1.0, [0.0, 0.0], 0.0012);
    c.on_estimate(1.0, &k, &p, &mut ev).expect("accepted");
    let r = c.on_estimate(1.0, &k, &p, &mut ev).expect_err("replay");
    assert_eq!(r.reason(), "duplicate_seq");
    let (k_old, p_old) = est("a", 4, 1.0, [0.0, 0.0], 0.0012);
    assert_eq!(
        c.on_estimate(1.0, &k_old, &p_old, &mut ev)
            .expect_err("old")
            .reason(),
        "out_of_order"
    );
    let r = c
        .on_estimate(1.0, &k, b"\x02garbage", &mut ev)
        .expect_err("bad");
    assert_eq!(r.reason(), "malformed");
    let r = c
        .on_estimate(1.0, &k, &[9, 0], &mut ev)
        .expect_err("version");
    assert_eq!(r.reason(), "version");
    let mut long = p.clone();
    long.push(0);
    assert_eq!(
        c.on_estimate(1.0, &k, &long, &mut ev)
            .expect_err("t")
            .reason(),
        "trailing_bytes"
    );
    let (k2, _) = est("b", 1, 1.0, [0.0, 0.0], 0.0012);
    assert_eq!(
        c.on_estimate(1.0, &k2, &p, &mut ev)
            .expect_err("m")
            .reason(),
        "key_mismatch"
    );
    assert_eq!(
        c.on_estimate(1.0, "x/y", &p, &mut ev)
            .expect_err("k")
            .reason(),
        "bad_key"
    );
    let (st, _) = c.status(2.0, &log());
    assert_eq!(st.counters.rejected_total, 7);
    assert_eq!(st.counters.rejected.get("malformed"), Some(&1));
    assert_eq!(st.counters.estimates_accepted, 1);
}

/// Regression: a forged estimate reusing a robot's (public) incarnation with a `seq` near
/// 2⁶⁴ used to be followed, and the real robot was then refused as out of order.
#[test]
fn a_seq_near_the_top_cannot_lock_the_real_robot_out() {
    let mut c = core();
    let mut ev = Vec::new();
    feed(&mut c, "a", 5, 1.0, [3.0, 1.0]);
    let (k, forged) = est("a", u64::MAX - 3, 1.1, [1.0, 1.0], 0.0012);
    let r = c.on_estimate(1.1, &k, &forged, &mut ev).expect_err("jump");
    assert_eq!(r.reason(), "seq_jump");
    assert!(ev.is_empty(), "no false arrival");
    assert!(
        feed(&mut c, "a", 6, 1.2, [3.0, 1.0]).is_empty(),
        "the real stream goes on"
    );
    let (st, _) = c.status(2.0, &log());
    assert_eq!(st.counters.rejected.get("seq_jump"), Some(&1));
}

#[test]
fn capacity_follows_the_seen_fleet() {
    let mut c = core();
    assert_eq!(
        c.capacity(0.0, &WhatIf::default()).expect_err("nobody"),
        CapacityRequestError::NoBattery
    );
    let mut ev = Vec::new();
    for (i, r) in ["a", "b", "c"].iter().enumerate() {
        let (k, p) = est(r, 1, 0.0, [9.0, 9.0], 0.0012);
        c.on_estimate(i as f64, &k, &p, &mut ev).expect("ok");
    }
    let reply = c.capacity(2.0, &WhatIf::default()).expect("answer");
    assert_eq!(reply.fleet, FleetKind::Homogeneous);
    assert_eq!(reply.report.robots, 3);
    assert_eq!(reply.report.delta_t, Some(100.0));
    let want = capacity_report(&CapacityQuery::Exponential {
        fleet: FleetDischarge::Homogeneous {
            battery: TABLE_5_1.battery(),
            robots: 3,
        },
        v_lb: 7.2,
        t_ch: 25.0,
        delta_t: Some(100.0),
    })
    .expect("report");
    assert_eq!(reply.report, want);
    // A faster discharger makes it heterogeneous.
    let (k, p) = est("d", 1, 0.0, [9.0, 9.0], 0.00195);
    c.on_estimate(3.0, &k, &p, &mut ev).expect("ok");
    let reply = c.capacity(3.0, &WhatIf::default()).expect("answer");
    assert_eq!(reply.fleet, FleetKind::Heterogeneous);
    assert_eq!(
        reply.report.neediest.as_ref().map(RobotId::as_str),
        Some("d")
    );
    // What-if robots=8 on a mixed fleet: homogeneous with the neediest battery.
    let w = WhatIf {
        robots: Some(8),
        delta_t: Some(120.0),
        ..WhatIf::default()
    };
    let reply = c.capacity(3.0, &w).expect("answer");
    assert!(reply.what_if);
    assert_eq!(reply.report.k_e, Some(0.00195));
    assert_eq!(reply.report.robots, 8);
    // Stale robots are not counted.
    assert!(c.seen(100.0).is_empty());
}

#[test]
fn infeasibility_is_reported_once_per_change() {
    let mut c = core();
    let (st, change) = c.status(0.0, &log());
    assert_eq!(st.capacity.feasible, None);
    assert!(st.capacity.error.is_some());
    assert_eq!(change, None);
    // Seven robots at δ_t = 100 s: feasible (δ_t,cr = 171.3 s).
    for i in 0..7 {
        let (k, p) = est(&format!("r{i}"), 1, 0.0, [9.0, 9.0], 0.0012);
        c.on_estimate(0.0, &k, &p, &mut Vec::new()).expect("ok");
    }
    let (st, change) = c.status(1.0, &log());
    assert_eq!(st.capacity.feasible, Some(true));
    assert!(st.capacity.v_m_bar.is_some());
    assert_eq!(change, None);
    // A fast discharger makes δ_t = 100 s too long for eight robots.
    let (k, p) = est("fast", 1, 0.0, [9.0, 9.0], 0.00195);
    c.on_estimate(1.0, &k, &p, &mut Vec::new()).expect("ok");
    let (st, change) = c.status(2.0, &log());
    assert_eq!(st.capacity.feasible, Some(false));
    assert!(!st.capacity.alarms.is_empty());
    assert!(matches!(change, Some(FeasibilityChange::BecameInfeasible(a)) if !a.is_empty()));
    let (_, change) = c.status(3.0, &log());
    assert_eq!(change, None, "reported once");
}

#[test]
fn restore_rebuilds_history_from_the_log() {
    let mut live = core();
    let mut all = Vec::new();
    for (robot, t, pos) in [
        ("a", 0.0, [1.0, 1.0]),
        ("a", 20.0, [3.0, 3.0]),
        ("b", 100.0, [1.0, 1.0]),
        ("c", 101.0, [1.1, 1.0]),
        ("b", 120.0, [3.0, 3.0]),
        ("c", 130.0, [3.0, 3.0]),
        ("a", 190.0, [1.0, 1.0]),
    ] {
        let seq = (t as u64) + 1;
        all.extend(feed(&mut live, robot, seq, t, pos));
    }
    let records: Vec<LogRecord> = all
        .iter()
        .enumerate()
        .map(|(i, e)| LogRecord {
            seq: i as u64 + 1,
            station: "s".into(),
            wall: 0.0,
            event: e.clone(),
        })
        .collect();
    let mut restored = core();
    assert_eq!(restored.restore(200.0, &records), 0);
    let mut early = core();
    early.restore(200.0, &records);
    let t = restored.tracker();
    assert_eq!(t.separations(), live.tracker().separations());
    assert_eq!(t.overlaps(), 1);
    assert_eq!(t.cycles_of("a"), 2);
    assert_eq!(t.inside().map(|(r, _)| r).collect::<Vec<_>>(), ["a"]);
    // `a` stays silent: forgotten as lost after stale_after.
    let mut ev = Vec::new();
    restored.tick(205.0, &mut ev);
    assert!(ev.is_empty());
    restored.tick(211.0, &mut ev);
    assert!(matches!(
        ev[..],
        [OccupancyEvent::Departure { lost: true, .. }]
    ));

    // The same log restored by a station whose robots need 30 s to reconnect: no lost
    // departure before the window has passed, even though `stale_after` has.
    early.hold_departures_until(230.0);
    let mut ev = Vec::new();
    early.tick(211.0, &mut ev);
    early.tick(229.9, &mut ev);
    assert!(ev.is_empty(), "{ev:?}");
    // `a` is heard inside during the window: still inside, no second arrival.
    ev.extend(feed(&mut early, "a", 500, 225.0, [1.0, 1.0]));
    early.tick(231.0, &mut ev);
    assert!(ev.is_empty(), "{ev:?}");
    early.tick(236.0, &mut ev);
    assert!(matches!(
        ev[..],
        [OccupancyEvent::Departure { lost: true, .. }]
    ));
}

fn est_inc(
    robot: &str,
    incarnation: u64,
    seq: u64,
    stamp: f64,
    pos: [f64; 2],
) -> (String, Vec<u8>) {
    let (k, p) = est(robot, seq, stamp, pos, 0.0012);
    let mut e = wire::decode(&p).expect("decodes");
    e.incarnation = incarnation;
    (k, wire::encode(&e))
}

/// A second process with a robot's id (another incarnation, newer stamps, inside the region)
/// moves nothing: the followed incarnation wins, the rival is reported, not logged.
#[test]
fn a_duplicate_id_is_reported_not_logged_as_arrivals() {
    let mut c = core();
    let mut ev = Vec::new();
    feed(&mut c, "a", 1, 0.0, [5.0, 1.0]);
    for i in 0..25u32 {
        let t = 0.5 + f64::from(i);
        let pos = if i % 2 == 0 { [1.0, 1.0] } else { [5.0, 5.0] };
        let (k, p) = est_inc("a", 99, u64::from(i) + 1, t, pos);
        let r = c.on_estimate(t, &k, &p, &mut ev).expect_err("rival");
        assert_eq!(r.reason(), "incarnation_conflict");
        // The real robot keeps publishing, outside.
        ev.extend(feed(&mut c, "a", u64::from(i) + 2, t + 0.1, [5.0, 1.0]));
    }
    assert!(ev.is_empty(), "no false arrival or departure: {ev:?}");
    let (st, _) = c.status(25.0, &log());
    assert_eq!(st.duplicates.len(), 1);
    let d = &st.duplicates[0];
    assert_eq!(
        (
            d.robot.as_str(),
            d.accepted_incarnation,
            d.rival_incarnation
        ),
        ("a", 7, 99)
    );
    assert_eq!(d.rejected, 25);
    assert_eq!(st.robots[0].incarnation, Some(7));
    // The real process goes away (token down): the other one is now a restart, accepted.
    c.on_liveliness(26.0, &RobotId::new("a").expect("id"), false, &mut ev);
    let (k, p) = est_inc("a", 99, 100, 27.0, [1.0, 1.0]);
    c.on_estimate(27.0, &k, &p, &mut ev).expect("restart");
    assert!(matches!(ev[..], [OccupancyEvent::Arrival { .. }]), "{ev:?}");
}

/// Estimates stamped far ahead are refused and cannot lock the real robots out.
#[test]
fn future_stamps_move_nothing_and_lock_nobody_out() {
    let mut c = core();
    let mut ev = Vec::new();
    for r in ["a", "b"] {
        feed(&mut c, r, 1, 0.0, [5.0, 1.0]);
        let (k, p) = est_inc(r, 42, 1, 1e6, [1.0, 1.0]);
        let e = c.on_estimate(0.5, &k, &p, &mut ev).expect_err("future");
        assert_eq!(e.reason(), "from_future");
    }
    // Just inside the bound is accepted.
    let (k, p) = est("a", 2, 1.4, [5.0, 1.0], 0.0012);
    c.on_estimate(0.5, &k, &p, &mut ev)
        .expect("within max_future");
    assert!(ev.is_empty());
    assert!(matches!(
        feed(&mut c, "b", 2, 10.0, [1.0, 1.0])[..],
        [OccupancyEvent::Arrival { .. }]
    ));
    let (st, _) = c.status(10.0, &log());
    assert_eq!(st.counters.rejected.get("from_future"), Some(&2));
    assert!(
        st.duplicates.is_empty(),
        "refused before any identity check"
    );
}

#[test]
fn only_members_are_heard() {
    let mut c = core_with(Some(&["a"]));
    let mut ev = Vec::new();
    let (k, p) = est("zz", 1, 0.0, [1.0, 1.0], 0.0012);
    let r = c.on_estimate(0.0, &k, &p, &mut ev).expect_err("stranger");
    assert_eq!(r.reason(), "unknown_robot");
    assert!(ev.is_empty());
    assert!(matches!(
        feed(&mut c, "a", 1, 0.0, [1.0, 1.0])[..],
        [OccupancyEvent::Arrival { .. }]
    ));
    let (st, _) = c.status(1.0, &log());
    assert_eq!(st.robots.len(), 1);
}

/// Thousands of ids make `V̄_m` astronomically large: an error state, never the number.
#[test]
fn an_unphysical_v_m_bar_is_an_error_state() {
    let mut c = core_for(None, 4000);
    for i in 0..3000u64 {
        let (k, p) = est(&format!("f{i}"), 1, 0.0, [9.0, 9.0], 0.0012);
        c.on_estimate(0.0, &k, &p, &mut Vec::new()).expect("ok");
    }
    let (st, change) = c.status(1.0, &log());
    let cap = &st.capacity;
    assert_eq!(cap.feasible, Some(false));
    assert_eq!(cap.v_m_bar, None);
    assert!(
        cap.error.as_deref().is_some_and(|e| e.contains("V_m,bar")),
        "{cap:?}"
    );
    assert!(cap.report.as_ref().is_some_and(|r| r.v_m_bar.is_none()));
    assert!(matches!(
        change,
        Some(FeasibilityChange::BecameInfeasible(_))
    ));
    // No absurd figure anywhere in what is published.
    let text = serde_json::to_string(&st).expect("json");
    assert!(
        !text.contains("e1") && !text.contains("e2"),
        "{}",
        &text[..400.min(text.len())]
    );
    let reply = c.capacity(1.0, &WhatIf::default()).expect("answer");
    assert_eq!(reply.v_m_bar, None);
    assert!(!reply.problems.is_empty());
}

#[test]
fn a_flood_of_invented_ids_stays_bounded_and_ages_out() {
    let mut c = core();
    let cap = PeerTableConfig::default().max_robots;
    let mut ev = Vec::new();
    for i in 0..10_000u64 {
        let (k, p) = est(&format!("fake{i}"), 1, 1.0, [50.0, 50.0], 0.0012);
        let _ = c.on_estimate(1.0, &k, &p, &mut ev);
        c.on_liveliness(
            1.0,
            &RobotId::new(format!("tok{i}")).expect("id"),
            true,
            &mut ev,
        );
    }
    let (st, _) = c.status(1.0, &log());
    assert_eq!(
        st.robots.len(),
        2 * cap,
        "{cap} with estimates, {cap} tokens"
    );
    assert_eq!(st.counters.rejected["table_full"], 10_000 - cap as u64);
    assert_eq!(st.counters.liveliness_refused, 10_000 - cap as u64);
    assert!(c.tracker().len() <= cap);
    let bytes = serde_json::to_vec(&st).expect("json").len();
    // The real robot still gets in once the fakes have gone stale.
    feed(&mut c, "real", 1, 12.0, [5.0, 1.0]);
    // Silent fakes (no token) leave the table and the tracker after 10 × stale_after.
    c.tick(200.0, &mut ev);
    assert!(ev.is_empty(), "no fake ever arrived: {ev:?}");
    let (st, _) = c.status(200.0, &log());
    let with_estimates = st
        .robots
        .iter()
        .filter(|r| r.robot.starts_with("fake"))
        .count();
    assert_eq!(with_estimates, 0);
    assert!(c.tracker().len() <= 1 + cap);
    eprintln!("status of a flooded station: {bytes} bytes");
}

/// A linear estimate (chapter 4): `E` 12 V, `E_min` 10.5 V, `T_L` (4.12), Table 4.1.
fn linear_est(robot: &str, seq: u64, stamp: f64) -> (String, Vec<u8>) {
    let b = homeward_common::battery::TABLE_4_1;
    let e = Estimate {
        robot: RobotId::new(robot).expect("id"),
        seq,
        incarnation: 7,
        stamp,
        position: [4.0, 1.0],
        voltage: 12.0,
        v_m: 10.5,
        t_a: b.arrival_time(12.0, 10.5),
        phase: Phase::Mission,
        discharge: b.into(),
    };
    let key = keys::estimate(&FleetId::new("f").expect("id"), &e.robot);
    (key, wire::encode(&e))
}

#[test]
fn a_linear_station_follows_linear_robots_refuses_the_other_model_and_answers_4_32() {
    use homeward_common::capacity::CapacityModel;
    use homeward_common::wire::ModelKind;
    let mut cfg = config_for(None, PeerTableConfig::default().max_robots);
    cfg.peers.model = ModelKind::Linear;
    let mut c = StationCore::new(cfg);
    let mut ev = Vec::new();
    for (k, robot) in ["a", "b"].iter().enumerate() {
        let (key, p) = linear_est(robot, 1, 1.0 + k as f64);
        c.on_estimate(2.0, &key, &p, &mut ev).expect("accepted");
    }
    let (key, p) = est("x", 1, 2.0, [4.0, 1.0], 0.0012);
    let r = c
        .on_estimate(2.0, &key, &p, &mut ev)
        .expect_err("other model");
    assert_eq!(r.reason(), "other_model");
    let reply = c.capacity(2.0, &WhatIf::default()).expect("an answer");
    assert_eq!(reply.report.model, CapacityModel::Linear);
    assert_eq!(reply.report.robots, 2);
    assert_eq!(reply.robots_seen, ["a", "b"]);
    assert_eq!(reply.report.k_ch, Some(0.5));
    // The exponential model's overrides do not apply to a linear fleet.
    let w = crate::service::selector::parse("k_e=0.002").expect("parses");
    assert!(matches!(
        c.capacity(2.0, &w),
        Err(CapacityRequestError::Linear(_))
    ));
    let (st, _) = c.status(2.0, &log());
    assert_eq!(st.counters.rejected.get("other_model"), Some(&1));
}
