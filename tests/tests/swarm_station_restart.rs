//! Swarm test 4: SIGKILL the station mid-run and restart it. The fleet is unaffected (the
//! robots keep coordinating and charging: the station only observes), and the station's
//! durable log shows no lost event: its sequence numbers run on without a gap across the
//! restart, every line is intact, and every arrival the fleet made while the station was up
//! is in it.

use std::time::{Duration, Instant};

use homeward_common::occupancy::OccupancyEvent;
use homeward_station::eventlog::LogRecord;
use homeward_tests::swarm::{Recorder, Swarm, SwarmSpec};

/// As swarm test 1: Table 5.2's battery, 3 robots, `δ_t` 200 s (`δ_t,cr` ≈ 248 s), clock ×40.
/// `tol = 2 (T_g + T_c)`, `T_g = 40 / 20 Hz = 2 s`, `T_c = 40 / 100 Hz = 0.4 s`: `tol = 4.8 s`.
const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;

/// A cycle (≈ 745 s fleet) at ×40 is ≈ 19 s of wall time; allow two.
const CYCLE_WAIT: Duration = Duration::from_secs(60);

/// The text of a log without its terminal colour sequences (`ESC [ … m`).
fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d == 'm' {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

fn fleet_now(swarm: &Swarm) -> f64 {
    swarm.spec.speedup * (homeward_transport::clock::wall_unix_now() - swarm.epoch)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_outlives_a_station_crash_and_the_log_loses_nothing() {
    let mut swarm = Swarm::new(SPEC);
    swarm.start_all();
    let recorder = Recorder::connect(&swarm).await;
    let robots = swarm.robot_ids();
    recorder
        .wait_cycles(&mut swarm, &robots, 1, Duration::from_secs(90))
        .await;

    // Crash the station.
    if let Some(station) = swarm.station.as_mut() {
        station.kill();
    }
    let down_at = fleet_now(&swarm);
    let logged_before = swarm.log_records().len();
    assert!(logged_before >= 3, "the station logged the first arrivals");
    let station_child = swarm.station.take();
    drop(station_child);

    // The fleet keeps coordinating and charging without it.
    let before: Vec<u32> = recorder.with(|m| robots.iter().map(|r| m.cycles(r)).collect());
    for (r, c) in robots.iter().zip(&before) {
        recorder
            .wait_cycles(&mut swarm, std::slice::from_ref(r), c + 1, CYCLE_WAIT)
            .await;
    }
    recorder.assert_guarantees(&SPEC, |_| false);

    // Restart it on the same port and log; it restores its history and logs on.
    swarm.start_station();
    let up_wall = Instant::now();
    let up_at = fleet_now(&swarm);
    let end = up_wall + CYCLE_WAIT;
    loop {
        swarm.assert_running();
        let n_new = swarm.log_records().len() - logged_before;
        if n_new >= 2 {
            break;
        }
        assert!(
            Instant::now() < end,
            "the restarted station logged no new event:\n{}",
            swarm.logs()
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let station_log = strip_ansi(&swarm.station.as_ref().map(|s| s.log()).unwrap_or_default());
    assert!(
        station_log.contains(&format!("restored={logged_before}")),
        "the restarted station restored its {logged_before} records:\n{station_log}"
    );
    recorder.assert_guarantees(&SPEC, |_| false);

    // No lost event: every line intact, seq 1, 2, 3, … across the restart.
    let text = std::fs::read_to_string(&swarm.log_path).expect("the log");
    let records = swarm.log_records();
    assert_eq!(
        records.len(),
        text.lines().count(),
        "every line is a record"
    );
    for (k, r) in records.iter().enumerate() {
        assert_eq!(
            r.seq,
            k as u64 + 1,
            "sequence numbers run on without a gap: {r:?}"
        );
    }
    // Every arrival the fleet made while the station was up (away from the two edges by two
    // gossip periods, the dating tolerance of one arrival) is in the log.
    let margin = 2.0 * SPEC.gossip_period();
    let logged: Vec<(String, f64)> = records
        .iter()
        .filter(|r| r.event.kind() == "arrival")
        .map(|r| (r.event.robot().to_owned(), r.event.t()))
        .collect();
    let now = fleet_now(&swarm);
    let seen: Vec<(String, f64)> = recorder.with(|m| {
        m.events
            .iter()
            .filter_map(|e| match e {
                OccupancyEvent::Arrival { t, robot, .. } => Some((robot.clone(), *t)),
                _ => None,
            })
            .collect()
    });
    for (robot, t) in seen {
        let station_up = t < down_at - margin || (t > up_at + margin && t < now - margin);
        if station_up {
            assert!(
                logged
                    .iter()
                    .any(|(r, lt)| *r == robot && (lt - t).abs() <= margin),
                "the arrival of {robot} at {t:.1} s (station up) is missing from the log: {logged:?}"
            );
        }
    }
}

/// Robots inside the station according to its log: arrived and not departed since.
fn inside_per_log(records: &[LogRecord]) -> Vec<String> {
    let mut inside: Vec<String> = Vec::new();
    for r in records {
        let robot = r.event.robot();
        match &r.event {
            OccupancyEvent::Arrival { .. } => inside.push(robot.to_owned()),
            OccupancyEvent::Departure { .. } => inside.retain(|x| x != robot),
            _ => {}
        }
    }
    inside
}

/// Killed and restarted at ×40 while a robot charges: the robots need the lease and a gossip
/// period or two to reach the new process, far longer than `stale_after` (20 fleet s = 0.5 s
/// of wall time here), and the station must not log them as lost meanwhile. The charging
/// robot's departure is logged as a real one, and the log checks clean.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_station_restarted_while_a_robot_charges_logs_no_false_departure() {
    let mut swarm = Swarm::new(SPEC);
    swarm.start_all();
    let recorder = Recorder::connect(&swarm).await;
    let deadline = Instant::now() + Duration::from_secs(90);
    let charging = loop {
        swarm.assert_running();
        if let Some(r) = inside_per_log(&swarm.log_records()).pop() {
            break r;
        }
        assert!(
            Instant::now() < deadline,
            "no robot arrived:\n{}",
            swarm.logs()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    if let Some(station) = swarm.station.as_mut() {
        station.kill();
    }
    drop(swarm.station.take());
    let before = swarm.log_records().len();
    swarm.start_station();

    // Wait for the charging robot's departure, logged by the new process.
    let deadline = Instant::now() + CYCLE_WAIT;
    let departure = loop {
        swarm.assert_running();
        let records = swarm.log_records();
        let found = records[before..]
            .iter()
            .find(|r| r.event.kind() == "departure" && r.event.robot() == charging.as_str())
            .cloned();
        if let Some(d) = found {
            break d;
        }
        assert!(
            Instant::now() < deadline,
            "no departure of {charging} after the restart:\n{}",
            swarm.logs()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(
        matches!(
            departure.event,
            OccupancyEvent::Departure { lost: false, .. }
        ),
        "{charging} left for real, it was not lost: {departure:?}"
    );
    let lost: Vec<_> = swarm
        .log_records()
        .into_iter()
        .filter(|r| matches!(r.event, OccupancyEvent::Departure { lost: true, .. }))
        .collect();
    assert!(lost.is_empty(), "false lost departures: {lost:#?}");
    recorder.assert_guarantees(&SPEC, |_| false);
    let check = std::process::Command::new(homeward_tests::station_bin())
        .args(["log", "--check", "--path"])
        .arg(&swarm.log_path)
        .output()
        .expect("run log --check");
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
}
