//! The board's rows, alarms, predictions and timeline from real station and agent statuses.

use homeward_agent::config::AgentConfig;
use homeward_agent::core::AgentCore;
use homeward_agent::status::StateView;
use homeward_common::ids::{FleetId, RobotId};
use homeward_common::keys;
use homeward_common::occupancy::OccupancyEvent;
use homeward_common::wire::{self, CommandMode, Estimate, Phase};

use super::board::{Binding, Board, BoardConfig};
use crate::eventlog::LogRecord;
use crate::service::core::StationCore;
use crate::service::status::{LogStatus, StationStatus};
use homeward_common::battery::TABLE_5_1;

const FLEET: &str = "f";
/// V, every robot's target arrival voltage.
const V_M: f64 = 7.21;

fn cfg() -> BoardConfig {
    BoardConfig {
        history_points: 3,
        timeline_len: 4,
        stale_after_s: 3.0,
        low_margin_v: 0.05,
        max_agents: 2,
    }
}

fn station() -> StationCore {
    crate::service::core::tests::core_with(None)
}

/// Feeds one estimate of `robot` at `stamp`, its `T_a` from its own model (5.20) as an honest
/// agent's, and returns the status at `stamp`.
fn heard(core: &mut StationCore, robot: &str, seq: u64, stamp: f64, voltage: f64) -> StationStatus {
    let t_a = TABLE_5_1.battery().arrival_time(voltage, V_M);
    let e = Estimate {
        robot: RobotId::new(robot).expect("id"),
        seq,
        incarnation: 1,
        stamp,
        position: [2.0, 0.0],
        voltage,
        v_m: V_M,
        t_a,
        phase: Phase::Mission,
        discharge: TABLE_5_1.into(),
    };
    let key = keys::estimate(&FleetId::new(FLEET).expect("id"), &e.robot);
    let mut events = Vec::new();
    // Plausibility may judge the invented t_a; the board shows what the station holds.
    core.on_estimate(stamp, &key, &wire::encode(&e), &mut events)
        .expect("accepted");
    core.status(stamp, &LogStatus::default()).0
}

fn agent_status(robot: &str, mode: CommandMode, now: f64) -> Vec<u8> {
    let c = AgentConfig {
        fleet: FleetId::new(FLEET).expect("id"),
        robot: RobotId::new(robot).expect("id"),
        ..AgentConfig::default()
    };
    let mut s = AgentCore::new(&c, 7).expect("core").status(now, 1.0);
    s.state = Some(StateView {
        stamp: now,
        position: [2.0, 0.0],
        voltage: 7.9,
        v_m: 7.3,
        t_a: 100.0,
        eta: 0.0,
        phase: Phase::Mission,
        command: [0.0, 0.0],
        mode,
        valid_until: None,
        charges: 0,
        arrivals: 0,
    });
    serde_json::to_vec(&s).expect("json")
}

#[test]
fn rows_join_the_station_and_the_agents_and_go_stale() {
    let mut core = station();
    let mut board = Board::new(cfg(), FLEET);
    heard(&mut core, "r1", 1, 100.0, 7.9);
    board.on_station_status(heard(&mut core, "r2", 1, 100.0, 7.22));
    board
        .on_agent_status(
            1000.0,
            "r1",
            &agent_status("r1", CommandMode::Passed, 100.0),
        )
        .expect("r1's status");
    board
        .on_agent_status(
            1000.0,
            "r2",
            &agent_status("r2", CommandMode::FallbackReturn, 100.0),
        )
        .expect("r2's status");

    let f = board.frame(1001.0);
    let r1 = &f.rows[0];
    assert_eq!((r1.robot.as_str(), r1.stale), ("r1", false));
    assert_eq!(r1.voltage, Some(7.9));
    assert!((r1.margin.expect("margin") - 0.7).abs() < 1e-12);
    assert_eq!(r1.mode, Some(CommandMode::Passed));
    assert!(r1.alarms.is_empty(), "{:?}", r1.alarms);
    let r2 = &f.rows[1];
    assert_eq!(r2.binding, Some(Binding::Fallback));
    assert!(
        r2.alarms.contains(&"low_margin".to_owned()),
        "{:?}",
        r2.alarms
    );
    assert!(r2.alarms.contains(&"fallback".to_owned()));
    // Arrival order by stamp + T_a: r2 (about now) before r1 (hundreds of s later; δ_t 100).
    assert_eq!((r2.order, r1.order), (Some(1), Some(2)));
    assert_eq!(f.predicted[0].robot, "r2");
    assert!(!f.predicted[1].conflict);

    // r1's agent falls silent: stale after stale_after_s wall seconds, and out of the order.
    board
        .on_agent_status(
            1003.5,
            "r2",
            &agent_status("r2", CommandMode::Passed, 101.0),
        )
        .expect("r2 again");
    let f = board.frame(1003.5);
    assert!(f.rows[0].stale && f.rows[0].alarms.contains(&"stale".to_owned()));
    assert!(!f.rows[1].stale);
    assert_eq!(f.predicted.len(), 1);
}

#[test]
fn close_predictions_are_conflicts_and_history_is_bounded() {
    let mut core = station();
    let mut board = Board::new(cfg(), FLEET);
    for k in 0..5 {
        let t = 100.0 + k as f64;
        let v = 7.9 - 0.01 * k as f64;
        heard(&mut core, "r1", k + 1, t, v);
        board.on_station_status(heard(&mut core, "r2", k + 1, t, v));
    }
    for r in ["r1", "r2"] {
        board
            .on_agent_status(0.0, r, &agent_status(r, CommandMode::Passed, 104.0))
            .expect("status");
    }
    let snap = board.snapshot(0.0);
    assert_eq!(snap.history["r1"].len(), 3, "history_points");
    assert!((snap.history["r1"][2].v - 7.86).abs() < 1e-12);
    // Both due at the same time with δ_t 100: the later one is a conflict.
    let p = &snap.frame.predicted;
    assert_eq!(p.len(), 2);
    assert!(!p[0].conflict && p[1].conflict, "{p:?}");
}

fn record(seq: u64, event: OccupancyEvent) -> LogRecord {
    LogRecord {
        seq,
        station: "s".into(),
        wall: 0.0,
        event,
    }
}

#[test]
fn the_timeline_follows_the_events_and_keeps_the_last_ones() {
    let mut board = Board::new(cfg(), FLEET);
    for k in 0..6u32 {
        let t = 100.0 * f64::from(k);
        board.on_event(&record(
            u64::from(2 * k + 1),
            OccupancyEvent::Arrival {
                t,
                robot: format!("r{k}"),
                cycle: 1,
                separation: None,
            },
        ));
        board.on_event(&record(
            u64::from(2 * k + 2),
            OccupancyEvent::Departure {
                t: t + 25.0,
                robot: format!("r{k}"),
                time_inside: 25.0,
                lost: k == 5,
            },
        ));
    }
    board.on_event(&record(
        13,
        OccupancyEvent::Arrival {
            t: 700.0,
            robot: "r9".into(),
            cycle: 1,
            separation: None,
        },
    ));
    board.on_event(&record(
        14,
        OccupancyEvent::Overlap {
            t: 700.0,
            robot: "r9".into(),
            inside: vec!["r8".into()],
        },
    ));
    let iv = board.snapshot(0.0).intervals;
    assert_eq!(iv.len(), 4, "timeline_len");
    assert_eq!(
        (iv[2].robot.as_str(), iv[2].end, iv[2].lost),
        ("r5", Some(525.0), true)
    );
    assert_eq!((iv[3].end, iv[3].overlap), (None, true));
}

#[test]
fn statuses_that_lie_are_refused() {
    let mut board = Board::new(cfg(), FLEET);
    let r1 = agent_status("r1", CommandMode::Passed, 1.0);
    let e = board
        .on_agent_status(0.0, "r2", &r1)
        .expect_err("r1's on r2's key");
    assert_eq!(e.reason(), "wrong_robot");
    assert_eq!(
        board
            .on_agent_status(0.0, "r1", b"{")
            .expect_err("junk")
            .reason(),
        "malformed"
    );
    let mut other = serde_json::from_slice::<serde_json::Value>(&r1).expect("json");
    other["fleet"] = "g".into();
    let other = serde_json::to_vec(&other).expect("json");
    assert_eq!(
        board
            .on_agent_status(0.0, "r1", &other)
            .expect_err("fleet")
            .reason(),
        "other_fleet"
    );
    assert!(board.frame(0.0).rows.is_empty(), "nothing refused is shown");
}

#[test]
fn the_agent_table_stays_bounded_and_stale_agents_make_room() {
    let mut board = Board::new(cfg(), FLEET);
    for r in ["r1", "r2"] {
        board
            .on_agent_status(0.0, r, &agent_status(r, CommandMode::Passed, 1.0))
            .expect("room");
    }
    let r3 = agent_status("r3", CommandMode::Passed, 1.0);
    let e = board.on_agent_status(1.0, "r3", &r3).expect_err("full");
    assert_eq!(e.reason(), "table_full");
    // r1 and r2 go silent past stale_after_s: the newcomer takes their place.
    board
        .on_agent_status(3.5, "r3", &r3)
        .expect("stale agents make room");
    assert_eq!(board.frame(3.5).rows.len(), 1);
}
