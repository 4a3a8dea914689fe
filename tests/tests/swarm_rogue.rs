//! Swarm test 5: a rogue process publishes garbage on every Homeward key of the fleet —
//! random bytes, wrong schema versions, NaN values, estimates of unknown robots, and
//! forgeries of the real robots' ids (a second incarnation: duplicate robot ids), sent before
//! any real robot speaks — while the fleet charges. Nothing crashes, the refusal counters
//! rise, the real robots stay in every view, and the guarantees hold.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use homeward_common::ids::{RobotId, StationId};
use homeward_common::keys;
use homeward_common::wire::{self, Estimate};
use homeward_station::service::status::StationStatus;
use homeward_tests::swarm::{Recorder, Swarm, SwarmSpec};
use homeward_tests::{forged_estimate, status, wait_until, Observer, DEADLINE};
use rand::{Rng, SeedableRng};

/// As swarm test 1: Table 5.2's battery, 3 robots, `δ_t` 200 s (`δ_t,cr` ≈ 248 s), clock ×40.
/// `tol = 2 (T_g + T_c)`, `T_g = 40 / 20 Hz = 2 s`, `T_c = 40 / 100 Hz = 0.4 s`: `tol = 4.8 s`.
const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;

/// The incarnation of the rogue's forgeries (the recorder ignores it).
const ROGUE_INCARNATION: u64 = 0xBAD;

fn estimate(robot: &str, seq: u64, stamp: f64) -> Estimate {
    forged_estimate(robot, ROGUE_INCARNATION, seq, stamp, SPEC.k_e)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_every_key_crashes_nothing_and_breaks_no_guarantee() {
    let mut swarm = Swarm::new(SPEC);
    let robots = swarm.robot_ids();
    // The rogue speaks first: its forgeries of every robot id reach the station before any
    // real robot's, and every agent's table before its peers' own estimates.
    swarm.start_station();
    let observer = Observer::connect(&swarm.fleet, &swarm.seed()).await;
    let station_status = observer.station_feed(&swarm.fleet, "dock", 64).await;

    // The rogue: its own peer session, a burst on every key every 100 ms.
    let rogue = Recorder::connect_ignoring(&swarm, &[]).await.session;
    let fleet = swarm.fleet.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let epoch = swarm.epoch;
    let _token = rogue
        .liveliness()
        .declare_token(keys::alive_agent(&fleet, &RobotId::new("zz").expect("id")))
        .await
        .expect("rogue token");
    let targets: Vec<String> = robots.iter().cloned().chain(["zz".to_owned()]).collect();
    let task = tokio::spawn(async move {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let station = StationId::new("dock").expect("id");
        let mut seq = 0u64;
        while !stop2.load(Ordering::Relaxed) {
            seq += 1;
            let now = SPEC.speedup * (homeward_transport::clock::wall_unix_now() - epoch);
            for r in &targets {
                let id = RobotId::new(r.as_str()).expect("id");
                let junk: Vec<u8> = (0..rng.gen_range(0..64)).map(|_| rng.gen()).collect();
                let good = wire::encode(&estimate(r, seq, now));
                let mut wrong_version = good.clone();
                wrong_version[0] = 7;
                let mut nan = estimate(r, seq, now);
                nan.voltage = f64::NAN;
                nan.t_a = f64::INFINITY;
                let mut trailing = good.clone();
                trailing.extend_from_slice(b"xx");
                let puts: Vec<(String, Vec<u8>)> = vec![
                    (keys::estimate(&fleet, &id), junk.clone()),
                    (keys::estimate(&fleet, &id), wrong_version),
                    (keys::estimate(&fleet, &id), wire::encode(&nan)),
                    (keys::estimate(&fleet, &id), trailing),
                    // A second incarnation of a real robot id (or an unknown robot `zz`).
                    (keys::estimate(&fleet, &id), good),
                    (keys::agent_status(&fleet, &id), junk.clone()),
                    (keys::telemetry(&fleet, &id), b"{\"voltage\": NaN}".to_vec()),
                    (keys::nominal(&fleet, &id), junk.clone()),
                    (keys::command(&fleet, &id), junk.clone()),
                    (keys::path(&fleet, &id), junk.clone()),
                    (keys::station_status(&fleet, &station), junk.clone()),
                    (keys::station_events(&fleet, &station), junk),
                ];
                for (key, bytes) in puts {
                    let _ = rogue.put(key, bytes).await;
                }
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    let forged_first = |s: &StationStatus, r: &str| {
        s.robots
            .iter()
            .any(|x| x.robot == r && x.incarnation == Some(ROGUE_INCARNATION))
    };
    wait_until(DEADLINE, "the station follows the forgeries first", || {
        station_status
            .drain()
            .iter()
            .any(|v| robots.iter().all(|r| forged_first(v, r)))
            .then_some(())
    })
    .await;

    for k in 0..robots.len() {
        swarm.start_agent(k);
        swarm.start_robot(k);
    }
    let recorder = Recorder::connect_ignoring(&swarm, &[ROGUE_INCARNATION]).await;
    for r in &robots {
        observer
            .wait_status(r, "running", |s| status::ticks(s) > 0)
            .await;
    }

    // Two charging cycles of every robot under fire.
    recorder
        .wait_cycles(&mut swarm, &robots, 2, Duration::from_secs(120))
        .await;
    swarm.assert_running();
    recorder.assert_guarantees(&SPEC, |_| false);

    // The refusal counters rose, at every agent and at the station.
    for r in &robots {
        observer
            .wait_status(r, "estimates refused", |s| {
                ["malformed", "version", "non_finite", "trailing_bytes"]
                    .iter()
                    .map(|reason| status::rejected(s, reason))
                    .sum::<u64>()
                    > 0
            })
            .await;
    }
    // The forgeries lie (a frozen voltage, an arrival time of no model): quarantined, they
    // gave the ids up to the real robots, whose charges the station counts.
    let followed = wait_until(DEADLINE, "the station follows every real robot", || {
        station_status.drain().into_iter().rfind(|s| {
            robots.iter().all(|r| {
                s.robots.iter().any(|x| {
                    x.robot == r.as_str()
                        && x.incarnation != Some(ROGUE_INCARNATION)
                        && x.cycles >= 1
                })
            })
        })
    })
    .await;
    assert!(followed.counters.rejected_total > 0);
    stop.store(true, Ordering::Relaxed);
    let _ = tokio::time::timeout(DEADLINE, task).await;
    swarm.assert_running();
}
