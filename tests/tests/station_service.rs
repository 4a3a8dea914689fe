//! `homeward-station run` as a process on loopback, driven by scripted fake agents (valid
//! postcard estimates and liveliness tokens published from the test's own Zenoh session), so
//! that arrivals, overlaps and separations are deterministic.

use homeward_common::battery::ExponentialBattery;
use homeward_common::battery::TABLE_5_1;
use homeward_common::capacity::CapacityReport;
use homeward_common::capacity::{capacity_report, CapacityQuery, FleetDischarge, RobotDischarge};
use homeward_common::ids::RobotId;
use homeward_common::occupancy::{OccupancyEvent, Separation};
use homeward_common::wire::{self, Estimate, Phase};
use homeward_station::eventlog::LogRecord;
use homeward_station::service::status::{FleetKind, StationStatus};
use homeward_tests::station::{
    discharge, script_base, test_session, wait_for, EventFeed, FakeAgent, ScratchDir, StationSpec,
    StatusFeed,
};

const FAR: [f64; 2] = [5.0, 5.0];
const IN: [f64; 2] = [0.1, 0.0];
const IN2: [f64; 2] = [0.0, 0.1];

fn kind(r: &LogRecord) -> &'static str {
    r.event.kind()
}

/// `r` is a `kind` event of `robot`.
fn is(r: &LogRecord, kind: &str, robot: &str) -> bool {
    r.event.kind() == kind && r.event.robot() == robot
}

fn separation(r: &LogRecord) -> Option<&Separation> {
    match &r.event {
        OccupancyEvent::Arrival { separation, .. } => separation.as_ref(),
        _ => None,
    }
}

fn close(x: f64, y: f64) -> bool {
    (x - y).abs() < 1e-6
}

fn spec<'a>(dir: &'a std::path::Path, fleet: &'a str, station: &'a str) -> StationSpec<'a> {
    StationSpec {
        fleet,
        station,
        dir,
        radius: 0.5,
        delta_t: 100.0,
        t_ch: 25.0,
        // The scripts stamp an hour in the past (`script_base`): estimates that old are fresh
        // for these stations.
        extra: &["--stale-after", "7200"],
    }
}

/// Two robots inside at once give an Overlap event on the feed and in the log; consecutive
/// arrivals give the separations and errors the script implies; a vanished liveliness token
/// makes an inside robot depart as lost.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn station_detects_overlap_and_measures_separations() {
    let dir = ScratchDir::new("station");
    let fleet = homeward_tests::unique("t");
    let spec = spec(dir.path(), &fleet, "dock-ovl");
    let mut st = spec.spawn(None, 0);
    let session = test_session(st.port).await;
    st.wait_alive(&session).await;
    let events = EventFeed::events(&session, &st).await;
    let status = StatusFeed::status(&session, &st).await;
    status.next().await; // the station's feeds reach us

    let t0 = script_base();
    let mut a = FakeAgent::new(&session, &st.fleet, "a", 0.0012).await;
    let mut b = FakeAgent::new(&session, &st.fleet, "b", 0.0012).await;
    let mut c = FakeAgent::new(&session, &st.fleet, "c", 0.0012).await;
    for r in [&mut a, &mut b, &mut c] {
        r.at(t0, FAR).await;
    }
    a.at(t0 + 10.0, IN).await; // arrival a (first ever)
    a.at(t0 + 20.0, FAR).await;
    b.at(t0 + 110.0, IN).await; // arrival b: separation 100, error 0 (first cycle)
    c.at(t0 + 115.0, IN2).await; // overlap (b inside) + arrival c: 5, -95 (first cycle)
    b.at(t0 + 120.0, FAR).await;
    c.at(t0 + 125.0, FAR).await;
    a.at(t0 + 230.0, IN).await; // arrival a: 115, +15 (steady)
    a.at(t0 + 240.0, FAR).await;
    b.at(t0 + 325.0, IN).await; // arrival b: 95, -5 (steady)
    b.at(t0 + 330.0, FAR).await;

    let seen = events
        .until("b's second departure", |r| {
            is(r, "departure", "b") && r.event.t() == t0 + 330.0
        })
        .await;
    let kinds: Vec<&str> = seen.iter().map(kind).collect();
    assert_eq!(
        kinds,
        [
            "arrival",
            "departure",
            "arrival",
            "overlap",
            "arrival",
            "departure",
            "departure",
            "arrival",
            "departure",
            "arrival",
            "departure"
        ]
    );
    let OccupancyEvent::Overlap { robot, inside, .. } = &seen[3].event else {
        panic!("not an overlap: {:?}", seen[3]);
    };
    assert_eq!(robot, "c");
    assert_eq!(inside, &["b"]);
    let seqs: Vec<u64> = seen.iter().map(|r| r.seq).collect();
    assert_eq!(
        seqs,
        (1..=11).collect::<Vec<_>>(),
        "sequence numbers from 1"
    );
    let seps: Vec<(f64, f64, bool)> = seen
        .iter()
        .filter_map(separation)
        .map(|s| (s.separation, s.error, s.first_cycle))
        .collect();
    let want = [
        (100.0, 0.0, true),
        (5.0, -95.0, true),
        (115.0, 15.0, false),
        (95.0, -5.0, false),
    ];
    assert_eq!(seps.len(), want.len(), "{seps:?}");
    for (g, w) in seps.iter().zip(want) {
        assert!(
            close(g.0, w.0) && close(g.1, w.1) && g.2 == w.2,
            "{g:?} vs {w:?}"
        );
    }

    // Every event on the feed is already in the log, identical.
    let log = st.log_records();
    for r in &seen {
        assert!(log.contains(r), "event {r:?} missing from the log");
    }
    assert!(log.iter().any(|r| kind(r) == "overlap"));

    // The status shows the statistics: steady errors 15 and -5.
    let s = status
        .first("a status with 4 separations", |s| s.separations_total == 4)
        .await;
    assert_eq!(s.overlaps, 1);
    assert_eq!(s.occupancy, 0);
    let history = s.errors.history;
    assert_eq!(history.count, 2);
    assert!(close(history.mean.expect("mean"), 5.0), "{history:?}");
    assert!(close(history.min.expect("min"), -5.0), "{history:?}");
    assert!(close(history.max.expect("max"), 15.0), "{history:?}");
    assert_eq!(s.errors.all_separations.count, 4);
    let cycles: Vec<(&str, u32)> = s
        .robots
        .iter()
        .map(|r| (r.robot.as_str(), r.cycles))
        .collect();
    assert_eq!(cycles, [("a", 2), ("b", 2), ("c", 1)]);

    // Liveliness: a robot inside whose token vanishes departs as lost.
    let mut d = FakeAgent::new(&session, &st.fleet, "d", 0.0012).await;
    d.go_alive(&session, &st.fleet).await;
    d.at(t0 + 400.0, IN).await;
    events.until("d's arrival", |r| is(r, "arrival", "d")).await;
    d.vanish().await;
    let lost = events
        .first("d's lost departure", |r| is(r, "departure", "d"))
        .await;
    assert!(
        matches!(lost.event, OccupancyEvent::Departure { lost: true, .. }),
        "{lost:?}"
    );

    // Graceful shutdown on SIGTERM exits 0.
    assert_eq!(st.terminate(), Some(0), "{}", st.proc.log());
}

fn homogeneous(k_e: f64, robots: u64, t_ch: f64, delta_t: f64) -> CapacityReport {
    let query = CapacityQuery::Exponential {
        fleet: FleetDischarge::Homogeneous {
            battery: TABLE_5_1.with_k_e(k_e).expect("battery"),
            robots,
        },
        v_lb: 7.2,
        t_ch,
        delta_t: Some(delta_t),
    };
    capacity_report(&query).expect("report")
}

/// The capacity queryable answers exactly what `homeward_common::capacity` computes, for the
/// current fleet (homogeneous, then heterogeneous) and for what-if selectors; bad selectors
/// get an error reply; the status carries the same V̄_m.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn station_capacity_answers_equal_the_capacity_module() {
    let dir = ScratchDir::new("station");
    let fleet = homeward_tests::unique("t");
    let spec = spec(dir.path(), &fleet, "dock-cap");
    let mut st = spec.spawn(None, 0);
    let session = test_session(st.port).await;
    st.wait_alive(&session).await;

    // Nobody seen: an error reply naming what to give.
    let e = st.capacity(&session, "").await.expect_err("no fleet yet");
    assert!(e.error.contains("no robot"), "{e:?}");

    let t0 = script_base();
    let mut a = FakeAgent::new(&session, &st.fleet, "a", 0.0012).await;
    let mut b = FakeAgent::new(&session, &st.fleet, "b", 0.0012).await;
    a.at(t0, FAR).await;
    b.at(t0, FAR).await;
    let reply = wait_for("a capacity answer for two robots", || async {
        st.capacity(&session, "")
            .await
            .ok()
            .filter(|r| r.report.robots == 2)
    })
    .await;
    assert_eq!(reply.fleet, FleetKind::Homogeneous);
    assert!(!reply.what_if);
    assert_eq!(reply.report, homogeneous(0.0012, 2, 25.0, 100.0));
    assert_eq!(reply.v_m_bar, reply.report.v_m_bar);

    // A faster discharger joins: heterogeneous, the neediest sets the limit.
    let mut c = FakeAgent::new(&session, &st.fleet, "c", 0.00195).await;
    c.at(t0, FAR).await;
    let reply = wait_for("a capacity answer for three robots", || async {
        st.capacity(&session, "")
            .await
            .ok()
            .filter(|r| r.report.robots == 3)
    })
    .await;
    let robots = [("a", 0.0012), ("b", 0.0012), ("c", 0.00195)]
        .iter()
        .map(|(id, k_e)| RobotDischarge {
            id: RobotId::new(*id).expect("id"),
            battery: TABLE_5_1.with_k_e(*k_e).expect("battery"),
        })
        .collect();
    let het = CapacityQuery::Exponential {
        fleet: FleetDischarge::Heterogeneous { v0: 8.1, robots },
        v_lb: 7.2,
        t_ch: 25.0,
        delta_t: Some(100.0),
    };
    let want = capacity_report(&het).expect("report");
    assert_eq!(reply.fleet, FleetKind::Heterogeneous);
    assert_eq!(reply.report, want);
    assert_eq!(
        reply.report.neediest.as_ref().map(RobotId::as_str),
        Some("c")
    );

    // What-if: 8 robots at 120 s (homogeneous with the neediest battery), and t_ch.
    let w = st
        .capacity(&session, "robots=8;delta_t=120")
        .await
        .expect("what-if");
    assert!(w.what_if);
    // V̄_m would be 8.41 V, above V0 = 8.1 V: withheld as not physical, and named.
    let mut want8 = homogeneous(0.00195, 8, 25.0, 120.0);
    assert!(want8.v_m_bar > Some(8.1), "{want8:?}");
    want8.v_m_bar = None;
    assert_eq!(w.report, want8);
    assert_eq!(w.v_m_bar, None);
    assert!(
        w.problems.first().is_some_and(|p| p.contains("V_m,bar")),
        "{w:?}"
    );
    assert!(!w.report.feasible, "8 × 120 s is beyond δ_t,cr");
    let w = st
        .capacity(&session, "robots=3;t_ch=65;k_e=0.00195")
        .await
        .expect("what-if");
    assert_eq!(w.report, homogeneous(0.00195, 3, 65.0, 100.0));

    // Bad selectors: error replies naming the parameter; the service still answers.
    for (sel, needle) in [
        ("robots=many", "robots"),
        ("colour=red", "colour"),
        ("delta_t=-5", "delta_t"),
    ] {
        let e = st.capacity(&session, sel).await.expect_err(sel);
        assert!(e.error.contains(needle), "{sel}: {e:?}");
    }

    // The status publishes the current fleet's V̄_m and verdict.
    let status = StatusFeed::status(&session, &st).await;
    let s = status
        .first("a status with three robots' capacity", |s| {
            s.capacity.report.as_ref().is_some_and(|r| r.robots == 3)
        })
        .await;
    assert_eq!(s.capacity.v_m_bar, want.v_m_bar);
    assert_eq!(s.capacity.feasible, Some(want.feasible));
    assert_eq!(s.capacity.report.as_ref(), Some(&want));
    assert!(s.counters.queries >= 4, "{:?}", s.counters);
    assert!(s.counters.query_errors >= 4, "{:?}", s.counters);
}

/// Events published before a SIGKILL are all in the log; after a restart the sequence
/// continues, the whole-history statistics are restored, a robot still inside does not
/// arrive twice, and every event seen on the feed (both runs) is in the log.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn station_log_survives_sigkill_and_restart() {
    let dir = ScratchDir::new("station");
    let fleet = homeward_tests::unique("t");
    let spec = spec(dir.path(), &fleet, "dock-crash");
    let mut st = spec.spawn(None, 0);
    let port = st.port;
    let session = test_session(port).await;
    st.wait_alive(&session).await;
    let events = EventFeed::events(&session, &st).await;
    let status0 = StatusFeed::status(&session, &st).await;
    status0.next().await; // the station's feeds reach us

    let t0 = script_base();
    let mut a = FakeAgent::new(&session, &st.fleet, "a", 0.0012).await;
    let mut b = FakeAgent::new(&session, &st.fleet, "b", 0.0012).await;
    a.at(t0, FAR).await;
    b.at(t0, FAR).await;
    a.at(t0 + 10.0, IN).await;
    a.at(t0 + 30.0, FAR).await;
    b.at(t0 + 105.0, IN).await; // separation 95 (first cycle); b stays inside
    let mut seen = events.until("b's arrival", |r| is(r, "arrival", "b")).await;
    assert_eq!(seen.len(), 3);

    st.proc.kill(); // SIGKILL: no chance to flush anything
    let log = st.log_records();
    for r in &seen {
        assert!(log.contains(r), "published event {r:?} lost by the crash");
    }

    // Restart on the same port and log.
    let mut st = spec.spawn(Some(port), 1);
    st.wait_alive(&session).await;
    let status = StatusFeed::status(&session, &st).await;
    let s = status
        .first("a status after restart", |s| {
            s.counters.restored_events == 3
        })
        .await;
    assert_eq!(s.separations_total, 1, "history restored");
    assert_eq!(s.occupancy, 1, "b still inside");
    assert_eq!(s.log.next_seq, 4);
    assert_eq!(s.log.lost_records, 0);

    // The agents' publishers re-match the new station; b is still inside (no new arrival),
    // then leaves; a comes back: its second cycle, separated from b's pre-crash arrival.
    let mut a = FakeAgent::new(&session, &st.fleet, "a", 0.0012).await;
    let mut b = FakeAgent::new(&session, &st.fleet, "b", 0.0012).await;
    a.incarnation = 2;
    b.incarnation = 2;
    b.at(t0 + 110.0, IN).await;
    b.at(t0 + 130.0, FAR).await;
    a.at(t0 + 215.0, IN).await; // separation 110 from b, error +10, steady
    let after = events
        .until("a's second arrival", |r| is(r, "arrival", "a"))
        .await;
    let kinds: Vec<&str> = after.iter().map(kind).collect();
    assert_eq!(kinds, ["departure", "arrival"], "{after:#?}");
    assert_eq!(after[0].seq, 4, "the sequence continues");
    assert_eq!(after[1].seq, 5);
    assert!(
        matches!(after[1].event, OccupancyEvent::Arrival { cycle: 2, .. }),
        "cycles restored: {:?}",
        after[1]
    );
    let sep = separation(&after[1]).expect("a separation");
    assert_eq!(sep.earlier, "b");
    assert!(close(sep.error, 10.0), "{sep:?}");
    seen.extend(after);

    let s = status
        .first("a status with two separations", |s| {
            s.separations_total == 2
        })
        .await;
    assert_eq!(s.errors.history.count, 1);

    st.proc.kill();
    let log = st.log_records();
    let seqs: Vec<u64> = log.iter().map(|r| r.seq).collect();
    assert_eq!(seqs, [1, 2, 3, 4, 5]);
    for r in &seen {
        assert!(
            log.contains(r),
            "published event {r:?} missing after restart"
        );
    }

    // `homeward-station log --csv` exports it.
    let out = std::process::Command::new(homeward_tests::station::station_bin())
        .args(["log", "--csv", "--path"])
        .arg(&st.log_path)
        .output()
        .expect("run log");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).expect("utf8");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 6, "{text}");
    assert!(lines[0].starts_with("seq,station,wall,kind,t,robot"));
    assert!(lines[5].starts_with("5,dock-crash,"), "{text}");
}

/// Garbage, wrong versions, NaNs, mismatched keys and replays are refused and counted by
/// reason; the service keeps publishing and answering.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn station_ignores_and_counts_malformed_input() {
    let dir = ScratchDir::new("station");
    let fleet = homeward_tests::unique("t");
    let spec = spec(dir.path(), &fleet, "dock-bad");
    let mut st = spec.spawn(None, 0);
    let session = test_session(st.port).await;
    st.wait_alive(&session).await;
    let status = StatusFeed::status(&session, &st).await;

    let t0 = script_base();
    let mut x = FakeAgent::new(&session, &st.fleet, "x", 0.0012).await;
    x.at(t0, FAR).await; // valid, seq 1
                         // Version 2 (the current schema), then bytes that are no estimate.
    x.raw(b"\x02\x02garbage".to_vec()).await; // malformed
    x.raw(vec![7, 0, 0]).await; // schema version 7
    x.raw(b"{\"robot\":\"x\"}".to_vec()).await; // JSON: `{` reads as schema version 123
    let mut e = Estimate {
        robot: RobotId::new("x").expect("id"),
        seq: 50,
        incarnation: 1,
        stamp: t0,
        position: [f64::NAN, 0.0],
        voltage: 8.0,
        v_m: 7.3,
        t_a: 10.0,
        phase: Phase::Returning,
        discharge: discharge(0.0012).into(),
    };
    x.raw(wire::encode(&e)).await; // NaN position
    e.position = [0.0, 0.0];
    e.voltage = -1.0;
    x.raw(wire::encode(&e)).await; // negative voltage
    e.voltage = 8.0;
    e.robot = RobotId::new("y").expect("id");
    x.raw(wire::encode(&e)).await; // y's estimate on x's key
    e.robot = RobotId::new("x").expect("id");
    e.seq = 0;
    x.raw(wire::encode(&e)).await; // a sequence number below the last one
    let mut long = wire::encode(&e);
    long.push(0); // trailing byte
    x.raw(long).await;

    let s = status
        .first("eight rejections", |s| s.counters.rejected_total == 8)
        .await;
    let c = &s.counters;
    for (reason, n) in [
        ("malformed", 1),
        ("version", 2),
        ("non_finite", 1),
        ("invalid", 1),
        ("key_mismatch", 1),
        ("out_of_order", 1),
        ("trailing_bytes", 1),
    ] {
        assert_eq!(c.rejected.get(reason), Some(&n), "{reason}: {c:?}");
    }
    assert_eq!(c.estimates_accepted, 1);
    assert!(st.proc.try_status().is_none(), "the station died");
    // No event came of it, and the station still answers.
    assert_eq!(st.log_records().len(), 0);
    let reply = st.capacity(&session, "").await.expect("answer");
    assert_eq!(reply.report.robots, 1);
    x.at(t0 + 1.0, IN).await;
    let s = status.first("x inside", |s| s.occupancy == 1).await;
    let inside: Vec<&str> = s.inside.iter().map(|r| r.robot.as_str()).collect();
    assert_eq!(inside, ["x"]);
}

/// An invalid configuration is refused before anything starts, naming the field, exit 2.
#[test]
fn station_run_refuses_bad_config_with_exit_2() {
    let bin = homeward_tests::station::station_bin();
    for (args, needle) in [
        (vec!["run", "--radius", "-1"], "radius"),
        (vec!["run", "--station", "a/b"], "station"),
        (vec!["run", "--set", "colour=1"], "colour"),
        (vec!["run", "--listen", "nonsense"], "zenoh.listen"),
        // The dashboard beyond loopback needs a token; a token must be long enough.
        (vec!["run", "--http", "0.0.0.0:8080"], "dashboard.listen"),
        (vec!["run", "--http", "localhost"], "dashboard.listen"),
        (
            vec!["run", "--set", "dashboard.token=\"short\""],
            "dashboard.token",
        ),
    ] {
        let out = std::process::Command::new(&bin)
            .args(&args)
            .env_remove("RUST_LOG")
            .output()
            .expect("run");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    let out = std::process::Command::new(&bin)
        .args(["log", "--path", "/nonexistent/station.log"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
}

/// With real agents and their simulated robots: the station sees both robots (liveliness and
/// estimates, nothing rejected), answers capacity for their advertised batteries exactly as
/// the capacity module does, and drops a killed agent from the fleet it counts.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn station_sees_real_agents_and_their_departure() {
    let dir = ScratchDir::new("station");
    let mut fleet = homeward_tests::Fleet::new(10.0);
    fleet.start(&["r0", "r1"]);
    let fleet_id = fleet.fleet.to_string();
    let (speedup, epoch) = (fleet.speedup.to_string(), fleet.epoch.to_string());
    let extra = [
        "--connect",
        fleet.seed.as_str(),
        "--speedup",
        speedup.as_str(),
        "--epoch",
        epoch.as_str(),
    ];
    let spec = StationSpec {
        fleet: &fleet_id,
        station: "dock-real",
        dir: dir.path(),
        radius: 0.3,
        delta_t: 100.0,
        t_ch: 25.0,
        extra: &extra,
    };
    let mut st = spec.spawn(None, 0);
    let session = test_session(st.port).await;
    st.wait_alive(&session).await;
    let status = StatusFeed::status(&session, &st).await;
    let seen_both = |s: &StationStatus| {
        s.robots
            .iter()
            .filter(|r| r.seen && r.alive == Some(true))
            .count()
            == 2
    };
    let s = status.first("both agents seen and alive", seen_both).await;
    fleet.assert_running();
    assert_eq!(s.counters.rejected_total, 0, "{:?}", s.counters);

    // The capacity answer equals the module's for the advertised batteries.
    let reply = st.capacity(&session, "").await.expect("answer");
    let discharges: Vec<(&str, homeward_common::wire::Discharge)> = s
        .robots
        .iter()
        .map(|r| {
            (
                r.robot.as_str(),
                *r.discharge
                    .expect("an advertised discharge")
                    .exponential()
                    .expect("exponential"),
            )
        })
        .collect();
    let d0 = discharges[0].1;
    let query = if discharges.iter().all(|(_, d)| *d == d0) {
        CapacityQuery::Exponential {
            fleet: FleetDischarge::Homogeneous {
                battery: ExponentialBattery::new(d0.v0, d0.k_b, d0.k_e).expect("battery"),
                robots: 2,
            },
            v_lb: d0.v_lb,
            t_ch: 25.0,
            delta_t: Some(100.0),
        }
    } else {
        CapacityQuery::Exponential {
            fleet: FleetDischarge::Heterogeneous {
                v0: d0.v0,
                robots: discharges
                    .iter()
                    .map(|(id, d)| RobotDischarge {
                        id: RobotId::new(*id).expect("id"),
                        battery: ExponentialBattery::new(d.v0, d.k_b, d.k_e).expect("battery"),
                    })
                    .collect(),
            },
            v_lb: discharges
                .iter()
                .map(|(_, d)| d.v_lb)
                .fold(f64::MIN, f64::max),
            t_ch: 25.0,
            delta_t: Some(100.0),
        }
    };
    assert_eq!(reply.report, capacity_report(&query).expect("report"));

    // Kill r1: its token vanishes, the station stops counting it.
    fleet.agent("r1").kill();
    let s = status
        .first("r1 gone", |s| {
            s.robots
                .iter()
                .any(|r| r.robot == "r1" && r.alive == Some(false) && !r.seen)
        })
        .await;
    assert!(s.counters.liveliness_down >= 1, "{:?}", s.counters);
    let reply = st.capacity(&session, "").await.expect("answer");
    assert_eq!(reply.report.robots, 1);
}
