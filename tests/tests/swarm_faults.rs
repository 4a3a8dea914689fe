//! The energy guarantee whatever the network sends (docs/energy-guarantee.md), end to end: a
//! station, three agents and three simulated robots over Zenoh on loopback, under one fault
//! each — a phantom peer, a frozen agent, a fleet larger than the station can serve, a hijacked
//! incarnation, a robot that starts short of energy far from the station. In each, every robot
//! keeps `V ≥ V_lb` at every telemetry sample (the one that starts below it reaches the station
//! instead) and charges, and the statuses say what happened. Each prints its least `V − V_lb`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use homeward_agent::status::{AlarmKind, Status};
use homeward_common::battery::ExponentialBattery;
use homeward_common::battery::TABLE_5_1;
use homeward_common::ids::{RobotId, StationId};
use homeward_common::keys;
use homeward_common::wire::{self, Discharge, Estimate, Phase};
use homeward_tests::station::StatusFeed;
use homeward_tests::swarm::{exclusive, Recorder, Swarm, SwarmSpec, V_LB};
use homeward_tests::{status, wait_until, Observer, DEADLINE};
use zenoh::Session;

/// Table 5.2's battery, 3 robots, `δ_t` 200 s (`δ_t,cr` ≈ 249 s), clock ×40.
const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;
/// A cycle (≈ 745 s fleet) is ≈ 19 s of wall time at ×40.
const CYCLES_WAIT: Duration = Duration::from_secs(120);

fn battery() -> ExponentialBattery {
    TABLE_5_1.with_k_e(SPEC.k_e).expect("Table 5.2")
}

/// A self-consistent estimate of `robot` whose arrival time is pinned at `t_a` (its `V_m` is
/// chosen so that (5.20) gives it) and whose voltage never runs down.
fn pinned(robot: &str, incarnation: u64, seq: u64, stamp: f64, t_a: f64) -> Estimate {
    let b = battery();
    let voltage = 7.9;
    let v_m = b.floor() + (voltage - b.floor()) * (-b.k_e() * t_a).exp();
    Estimate {
        robot: RobotId::new(robot).expect("id"),
        seq,
        incarnation,
        stamp,
        position: [1.0, 1.0],
        voltage,
        v_m,
        t_a: b.arrival_time(voltage, v_m),
        phase: Phase::Returning,
        discharge: Discharge {
            k_e: SPEC.k_e,
            v_lb: V_LB,
            ..TABLE_5_1
        }
        .into(),
    }
}

/// Publishes `make(seq, now)` on `robot`'s estimate key every 50 ms until stopped.
fn rogue_stream(
    session: Session,
    swarm: &Swarm,
    robot: &str,
    make: impl Fn(u64, f64) -> Estimate + Send + 'static,
) -> (Arc<AtomicBool>, tokio::task::JoinHandle<u64>) {
    let stop = Arc::new(AtomicBool::new(false));
    let key = keys::estimate(&swarm.fleet, &RobotId::new(robot).expect("id"));
    let (epoch, speedup) = (swarm.epoch, swarm.spec.speedup);
    let flag = stop.clone();
    let task = tokio::spawn(async move {
        let mut seq = 0;
        while !flag.load(Ordering::Relaxed) {
            seq += 1;
            let now = speedup * (homeward_transport::clock::wall_unix_now() - epoch);
            let _ = session.put(&key, wire::encode(&make(seq, now))).await;
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        seq
    });
    (stop, task)
}

/// Prints and returns the least `V − V_lb` of each robot over every telemetry sample.
fn least_margins(test: &str, recorder: &Recorder) -> Vec<(String, f64)> {
    let margins: Vec<(String, f64)> =
        recorder.with(|m| m.min_margin.iter().map(|(r, v)| (r.clone(), *v)).collect());
    let samples: u64 = recorder.with(|m| m.samples.values().sum());
    eprintln!(
        "FIGURE {test}: least V - V_lb per robot {margins:?} over {samples} telemetry samples"
    );
    margins
}

fn assert_safe(margins: &[(String, f64)], except: &[&str]) {
    for (r, m) in margins {
        if !except.contains(&r.as_str()) {
            assert!(
                *m >= 0.0,
                "{r} fell below V_lb: least V - V_lb = {m} V ({margins:?})"
            );
        }
    }
    assert_eq!(
        margins.len(),
        SPEC.robots,
        "telemetry of every robot seen: {margins:?}"
    );
}

fn suspicions(s: &Status, name: &str) -> u64 {
    s.suspicions.get(name).copied().unwrap_or(0)
}

async fn started(swarm: &mut Swarm) -> (Recorder, Observer) {
    swarm.start_all();
    let recorder = Recorder::connect(swarm).await;
    let observer = Observer::connect(&swarm.fleet, &swarm.seed()).await;
    for r in swarm.robot_ids() {
        observer
            .wait_status(&r, "stepping", |s| s.control.steps > 0)
            .await;
    }
    (recorder, observer)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_phantom_peer_cannot_spend_the_battery() {
    let _one = exclusive().await;
    let mut swarm = Swarm::new(SPEC);
    // r1 and r2 accept any robot id (how the phantom got in); r3 lists its fleet.
    for r in ["r1", "r2"] {
        swarm
            .agent_extra
            .insert(r.to_owned(), vec!["peers.members=[]".to_owned()]);
    }
    let (recorder, observer) = started(&mut swarm).await;
    let rogue = Recorder::connect(&swarm).await.session;
    let _token = rogue
        .liveliness()
        .declare_token(keys::alive_agent(
            &swarm.fleet,
            &RobotId::new("zz").expect("id"),
        ))
        .await
        .expect("phantom token");
    let (stop, task) = rogue_stream(rogue, &swarm, "zz", |seq, now| {
        pinned("zz", 0xBAD, seq, now, 30.0)
    });
    let robots = swarm.robot_ids();
    recorder
        .wait_cycles(&mut swarm, &robots, 2, CYCLES_WAIT)
        .await;
    stop.store(true, Ordering::Relaxed);
    let sent = task.await.expect("phantom task");
    swarm.assert_running();

    let margins = least_margins("phantom peer", &recorder);
    assert_safe(&margins, &[]);
    assert_eq!(recorder.with(|m| m.tracker.overlaps()), 0);
    for r in ["r1", "r2"] {
        let s = observer
            .wait_status(r, "the phantom judged", |s| {
                suspicions(s, "not_discharging") + suspicions(s, "overdue") >= 1
            })
            .await;
        eprintln!(
            "{r}: phantom zz (sent {sent}): suspicions {:?}",
            s.suspicions
        );
    }
    let s3 = observer
        .wait_status("r3", "the phantom refused", |s| {
            status::rejected(s, "unknown_robot") > 0
        })
        .await;
    assert!(status::peer(&s3, "zz").is_none_or(|p| !p.in_view));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frozen_agent_past_its_lease_drags_no_one_down() {
    let _one = exclusive().await;
    let mut swarm = Swarm::new(SPEC);
    for r in swarm.robot_ids() {
        swarm
            .agent_extra
            .insert(r, vec!["zenoh.lease_ms=2000".to_owned()]);
    }
    let (recorder, observer) = started(&mut swarm).await;
    let robots = swarm.robot_ids();
    recorder
        .wait_cycles(&mut swarm, &robots, 1, CYCLES_WAIT)
        .await;
    // Freeze r2 just after a charge, out on its mission.
    recorder
        .wait_left_after_charge("r2", Duration::from_secs(60))
        .await;
    swarm.agent("r2").signal("STOP");
    for peer in ["r1", "r3"] {
        observer.forget_status();
        observer
            .wait_status(peer, "r2 gone past its lease", |s| {
                status::peer(s, "r2").is_some_and(|p| p.alive == Some(false) && !p.in_view)
            })
            .await;
    }
    let frozen = wait_until(
        DEADLINE,
        "r2's robot stopped on its expired command",
        || observer.sim("r2").filter(|s| s.counters.expirations >= 1),
    )
    .await;
    swarm.agent("r2").signal("CONT");
    for peer in ["r1", "r3"] {
        observer
            .wait_status(peer, "r2 back in view", |s| status::in_view(s, "r2"))
            .await;
    }
    let before = recorder.with(|m| robots.iter().map(|r| m.cycles(r)).max().unwrap_or(0));
    recorder
        .wait_cycles(&mut swarm, &robots, before + 1, CYCLES_WAIT)
        .await;
    swarm.assert_running();
    let margins = least_margins("frozen agent", &recorder);
    assert_safe(&margins, &[]);
    assert_eq!(recorder.with(|m| m.tracker.overlaps()), 0);
    eprintln!(
        "r2 frozen with its robot at {:?}, V = {:?} V",
        frozen.position, frozen.voltage
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fleet_the_station_cannot_serve_degrades_to_energy_first() {
    let _one = exclusive().await;
    // δ_t 300 s against δ_t,cr ≈ 249 s for 3 robots: over capacity from the start.
    let spec = SwarmSpec {
        delta_t: 300.0,
        ..SPEC
    };
    let mut swarm = Swarm::new(spec);
    let (recorder, observer) = started(&mut swarm).await;
    let robots = swarm.robot_ids();
    let mut kept = Vec::new();
    for r in &robots {
        let s = observer
            .wait_status(r, "the over-capacity alarm", |s| {
                s.alarms.iter().any(|a| a.kind == AlarmKind::OverCapacity)
                    && s.capacity.as_ref().is_some_and(|c| c.robots == 3)
            })
            .await;
        let c = s.capacity.expect("the capacity seen");
        let (cr, k) = (c.delta_t_cr, c.delta_t_kept);
        assert!(
            (cr - 249.2).abs() < 0.5 && (k - 0.95 * cr).abs() < 1e-6,
            "{c:?}"
        );
        kept.push(k);
    }
    recorder
        .wait_cycles(&mut swarm, &robots, 2, CYCLES_WAIT)
        .await;
    swarm.assert_running();
    let margins = least_margins("over capacity", &recorder);
    assert_safe(&margins, &[]);
    let (overlaps, steady): (u64, Vec<f64>) = recorder.with(|m| {
        let steady = m
            .separations()
            .iter()
            .filter(|s| !s.first_cycle)
            .map(|s| s.separation)
            .collect();
        (m.tracker.overlaps(), steady)
    });
    assert_eq!(
        overlaps, 0,
        "best-effort spacing still keeps the charger to one robot"
    );
    eprintln!("over capacity: separations kept {kept:?} s, steady separations {steady:?} s");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hijacked_incarnation_is_refused_and_the_real_robot_followed() {
    let _one = exclusive().await;
    let mut swarm = Swarm::new(SPEC);
    let (recorder, observer) = started(&mut swarm).await;
    let real = wait_until(
        DEADLINE,
        "r1's incarnation (public in every estimate)",
        || observer.with(|s| s.estimates.get("r1").map(|e| e.incarnation)),
    )
    .await;
    let rogue = Recorder::connect(&swarm).await.session;
    let (stop, task) = rogue_stream(rogue, &swarm, "r1", move |seq, now| {
        pinned("r1", real, u64::MAX - 100_000 + seq, now, 30.0)
    });
    let robots = swarm.robot_ids();
    recorder
        .wait_cycles(&mut swarm, &robots, 2, CYCLES_WAIT)
        .await;
    stop.store(true, Ordering::Relaxed);
    task.await.expect("hijacker task");
    swarm.assert_running();
    let margins = least_margins("hijacked incarnation", &recorder);
    assert_safe(&margins, &[]);
    for peer in ["r2", "r3"] {
        let s = observer
            .wait_status(peer, "the forgeries refused", |s| {
                status::rejected(s, "seq_jump") > 0
            })
            .await;
        let p = status::peer(&s, "r1").expect("r1 known");
        assert_eq!(p.incarnation, Some(real));
        assert!(p.seq < Some(1 << 40), "the real stream is followed: {p:?}");
        assert!(p.in_view, "{p:?}");
    }
    // The station refuses them too (it kept counting r1's real arrivals: the cycles above).
    let station = StationId::new("dock").expect("id");
    let feed = StatusFeed::declare(
        &observer.session,
        keys::station_status(&swarm.fleet, &station),
    )
    .await;
    feed.until("the station refusing the forgeries", |s| {
        s.counters.rejected.get("seq_jump").is_some_and(|n| *n > 0)
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_short_of_energy_far_away_goes_straight_home() {
    let _one = exclusive().await;
    let mut swarm = Swarm::new(SPEC);
    // r2 wakes up 3.5 m from the station already below V_lb (a late start, a sagging pack).
    swarm.robot_extra.insert(
        "r2".to_owned(),
        vec![
            "initial_voltage=7.19".to_owned(),
            "start=[2.5, 2.5]".to_owned(),
        ],
    );
    // Its robot starts once the recorder listens: the return home lasts ≈ 10 s of fleet time,
    // a quarter of a wall second, and every sample of it is the point.
    swarm.start_station();
    for k in 0..SPEC.robots {
        swarm.start_agent(k);
        if k != 1 {
            swarm.start_robot(k);
        }
    }
    let recorder = Recorder::connect(&swarm).await;
    let observer = Observer::connect(&swarm.fleet, &swarm.seed()).await;
    for r in ["r1", "r3"] {
        observer
            .wait_status(r, "stepping", |s| s.control.steps > 0)
            .await;
    }
    swarm.start_robot(1);
    // The counters and the ERROR line outlast the fallback.
    let s = observer
        .wait_status("r2", "the fallback counted", |s| {
            s.control.short_of_energy > 0
        })
        .await;
    assert!(
        s.control.fallbacks >= s.control.short_of_energy,
        "{:?}",
        s.control
    );
    let robots = swarm.robot_ids();
    recorder
        .wait_cycles(&mut swarm, &robots, 2, CYCLES_WAIT)
        .await;
    swarm.assert_running();
    let margins = least_margins("short of energy", &recorder);
    assert_safe(&margins, &["r2"]);
    let r2 = margins
        .iter()
        .find(|(r, _)| r == "r2")
        .map_or(f64::NAN, |m| m.1);
    let log = swarm.agent("r2").log();
    let line = log
        .lines()
        .find(|l| l.contains("FALLBACK") && l.contains("ERROR"))
        .unwrap_or_else(|| panic!("the fallback is logged at ERROR:\n{log}"));
    let field = |name: &str| -> f64 {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("`{name}` in the fallback line: {line}"))
    };
    let (voltage, predicted) = (field("voltage"), field("arrival_voltage"));
    assert!(
        field("arrival_voltage_at_v_r") < predicted,
        "faster keeps more charge: {line}"
    );
    assert!(voltage < V_LB && field("shortfall") > 0.0, "{line}");
    assert!(
        r2 < 0.0,
        "the recorder saw r2 below V_lb, where it started: {r2} V"
    );
    // The fastest straight return delivers what the model predicted when it started (the
    // entry is seen up to one telemetry period late: k_e k_b T_c of discharge).
    let slack = SPEC.k_e * 1.1911 * SPEC.control_period();
    assert!(
        r2 >= predicted - V_LB - slack,
        "r2 came home at {r2} V below V_lb; predicted {} V",
        predicted - V_LB
    );
    eprintln!(
        "short of energy: r2 measured {voltage} V at {:.2} m, predicted arrival {predicted:.4} V, least V - V_lb {r2:.4} V",
        field("distance")
    );
}
