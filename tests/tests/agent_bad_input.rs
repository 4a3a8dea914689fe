//! Bad input: a rogue publisher in the test process sends garbage on the agents'
//! estimate keys — random bytes, a wrong schema version, NaN fields, trailing bytes, a payload
//! for another robot, and an impostor with the same robot id — and every one is refused and
//! counted while the agents keep running with their peers.

use std::time::Duration;

use homeward_common::keys;
use homeward_common::wire::{self, Estimate, ESTIMATE_SCHEMA_VERSION};
use homeward_tests::{
    forged_estimate, robot, status, wait_until, within, Fleet, Observer, DEADLINE,
};
use rand::RngCore;

fn estimate(robot_id: &str, incarnation: u64, seq: u64, stamp: f64) -> Estimate {
    Estimate {
        position: [1.0, 1.0],
        t_a: 500.0,
        ..forged_estimate(robot_id, incarnation, seq, stamp, 0.0012)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_is_refused_and_counted_while_agents_keep_running() {
    let mut fleet = Fleet::new(1.0);
    fleet.start(&["r1", "r2"]);
    let obs = Observer::connect(&fleet.fleet, &fleet.seed).await;
    wait_until(DEADLINE, "r1 and r2 see each other", || {
        (obs.status("r1").is_some_and(|s| status::in_view(&s, "r2"))
            && obs.status("r2").is_some_and(|s| status::in_view(&s, "r1")))
        .then_some(())
    })
    .await;
    let ticks_before = status::ticks(&obs.status("r2").expect("status"));

    // The rogue publishes on r1's estimate key (both agents subscribe to it).
    let key = keys::estimate(&fleet.fleet, &robot("r1"));
    let rogue = obs
        .session
        .declare_publisher(key)
        .await
        .expect("rogue publisher");
    within(
        DEADLINE,
        "the rogue matches the agents' subscribers",
        async {
            while !rogue
                .matching_status()
                .await
                .map(|m| m.matching())
                .unwrap_or(false)
            {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        },
    )
    .await;

    let mut rng = rand::thread_rng();
    let now = homeward_transport::clock::wall_unix_now() - fleet.epoch;
    let mut payloads: Vec<Vec<u8>> = Vec::new();
    for _ in 0..5 {
        let mut b = vec![0u8; 1 + (rng.next_u32() % 64) as usize];
        rng.fill_bytes(&mut b);
        b[0] = ESTIMATE_SCHEMA_VERSION as u8; // the current version, then garbage
        payloads.push(b);
    }
    let mut wrong_version = wire::encode(&estimate("r1", 7, 1, now));
    wrong_version[0] = (ESTIMATE_SCHEMA_VERSION + 1) as u8;
    payloads.push(wrong_version);
    let mut nan = estimate("r1", 7, 2, now);
    nan.voltage = f64::NAN;
    payloads.push(wire::encode(&nan));
    let mut trailing = wire::encode(&estimate("r1", 7, 3, now));
    trailing.push(0);
    payloads.push(trailing);
    payloads.push(wire::encode(&estimate("r2", 7, 4, now))); // payload of r2 on r1's key
                                                             // The impostor: well-formed, fresh, same robot id, another incarnation.
    for seq in 0..5 {
        payloads.push(wire::encode(&estimate("r1", 0xdead_beef, 1000 + seq, now)));
    }
    for p in payloads {
        within(DEADLINE, "rogue put", async { rogue.put(p).await })
            .await
            .expect("put");
    }

    obs.forget_status();
    let s2 = obs
        .wait_status("r2", "every kind of garbage counted", |s| {
            let decode: u64 = [
                "malformed",
                "version",
                "non_finite",
                "trailing_bytes",
                "bad_id",
                "invalid",
            ]
            .iter()
            .map(|r| status::rejected(s, r))
            .sum();
            decode >= 8
                && status::rejected(s, "version") >= 1
                && status::rejected(s, "non_finite") >= 1
                && status::rejected(s, "trailing_bytes") >= 1
                && status::rejected(s, "key_mismatch") >= 1
                && status::rejected(s, "incarnation_conflict") >= 5
        })
        .await;
    // r2 reports the duplicate robot id r1, and still follows the real r1.
    let dup = s2
        .duplicates
        .iter()
        .find(|d| d.robot == "r1")
        .unwrap_or_else(|| panic!("duplicate r1 reported: {:?}", s2.duplicates));
    assert_eq!(dup.rival_incarnation, 0xdead_beef_u64, "{dup:?}");
    // The real r1's incarnation from r1 itself (the observer's latest r1 estimate may be the
    // impostor's: it decodes whatever is published on the key), once its status is back after
    // `forget_status`.
    let real_r1 = obs
        .wait_status("r1", "r1's own status", |_| true)
        .await
        .incarnation;
    let seen_inc = status::peer(&s2, "r1").and_then(|p| p.incarnation);
    assert_eq!(
        seen_inc,
        Some(real_r1),
        "state intact: r2 follows the real r1"
    );

    // r1 sees another process claiming its own id.
    let s1 = obs
        .wait_status("r1", "the impostor of itself counted", |s| {
            status::rejected(s, "own_robot_id") >= 5
        })
        .await;
    assert!(
        s1.duplicates.iter().any(|d| d.robot == "r1"),
        "{:?}",
        s1.duplicates
    );

    // Both keep running, keep each other in view, and keep stepping.
    wait_until(DEADLINE, "agents still stepping with their peers", || {
        let s2 = obs.status("r2")?;
        let s1 = obs.status("r1")?;
        (status::ticks(&s2) > ticks_before + 5
            && status::in_view(&s2, "r1")
            && status::in_view(&s1, "r2"))
        .then_some(())
    })
    .await;
    fleet.assert_running();
}
