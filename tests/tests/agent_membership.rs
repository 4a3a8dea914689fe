//! Membership: a peer killed with SIGKILL leaves the others' tables within the liveliness
//! window; a frozen peer (SIGSTOP, token still up) leaves their views once its estimate is
//! older than the staleness age, and comes back when it resumes.

use std::time::{Duration, Instant};

use homeward_tests::{status, wait_until, Fleet, Observer, DEADLINE};

/// Liveliness loss on SIGKILL is 2–4 ms when measured across processes here; allow for a loaded machine.
const LIVELINESS_WINDOW: Duration = Duration::from_secs(5);

async fn all_see_all(obs: &Observer, robots: &[&str]) {
    wait_until(DEADLINE, "every agent has every peer in view", || {
        robots
            .iter()
            .all(|r| {
                obs.status(r).is_some_and(|s| {
                    robots
                        .iter()
                        .filter(|p| *p != r)
                        .all(|p| status::in_view(&s, p))
                })
            })
            .then_some(())
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkilled_peer_leaves_the_tables_within_the_liveliness_window() {
    let mut fleet = Fleet::new(1.0);
    // A long staleness age, so that only liveliness can explain a fast removal.
    fleet.extra.push("peers.max_age_s=60".into());
    fleet.start(&["r1", "r2", "r3"]);
    let obs = Observer::connect(&fleet.fleet, &fleet.seed).await;
    all_see_all(&obs, &["r1", "r2", "r3"]).await;

    fleet.agent("r3").kill();
    let killed = Instant::now();
    obs.forget_status();
    wait_until(
        LIVELINESS_WINDOW + Duration::from_secs(2),
        "r3 out of r1's and r2's views",
        || {
            ["r1", "r2"]
                .iter()
                .all(|r| {
                    obs.status(r).is_some_and(|s| {
                        status::peer(&s, "r3").is_some_and(|p| p.alive == Some(false))
                            && !status::in_view(&s, "r3")
                            && status::in_view(&s, if *r == "r1" { "r2" } else { "r1" })
                    })
                })
                .then_some(())
        },
    )
    .await;
    // Status is published at 4 Hz: subtract one status period of observation delay.
    let took = killed.elapsed().saturating_sub(Duration::from_millis(250));
    assert!(took < LIVELINESS_WINDOW, "took {took:?}");
    fleet.agents.remove("r3");
    fleet.assert_running();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frozen_peer_ages_out_of_the_view_and_returns() {
    let mut fleet = Fleet::new(1.0);
    // 1 s staleness age (5 gossip periods at 5 Hz); the lease (10 s) keeps the token up.
    fleet.start(&["r1", "r2"]);
    let obs = Observer::connect(&fleet.fleet, &fleet.seed).await;
    all_see_all(&obs, &["r1", "r2"]).await;

    fleet.agent("r2").signal("STOP");
    obs.forget_status();
    let s = wait_until(DEADLINE, "r2 stale in r1's table, token still up", || {
        obs.status("r1").filter(|s| {
            status::peer(s, "r2").is_some_and(|p| {
                p.alive == Some(true) && !p.in_view && p.age_s.unwrap_or(0.0) > s.gossip.max_age_s
            })
        })
    })
    .await;
    assert_eq!(s.peers.in_view, 0, "{:?}", s.peers);

    fleet.agent("r2").signal("CONT");
    wait_until(DEADLINE, "r2 back in r1's view", || {
        obs.status("r1")
            .filter(|s| status::in_view(s, "r2"))
            .map(|_| ())
    })
    .await;
    fleet.assert_running();
}
