//! Three agents with their simulated robots on loopback (explicit endpoints, multicast off)
//! discover each other through one seed and exchange estimates; peer tables age `T_a`.

use homeward_tests::{status, wait_until, Fleet, Observer, DEADLINE};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_agents_discover_each_other_and_exchange_estimates() {
    let mut fleet = Fleet::new(5.0);
    fleet.start(&["r1", "r2", "r3"]);
    let obs = Observer::connect(&fleet.fleet, &fleet.seed).await;
    let robots = ["r1", "r2", "r3"];

    // Every agent sees the two others in its view (gossip built the mesh r2 <-> r3).
    wait_until(DEADLINE, "every agent has both peers in view", || {
        robots
            .iter()
            .all(|r| {
                obs.status(r).is_some_and(|s| {
                    robots
                        .iter()
                        .filter(|p| *p != r)
                        .all(|p| status::in_view(&s, p))
                        && s.peers.in_view == 2
                })
            })
            .then_some(())
    })
    .await;
    fleet.assert_running();

    // The observer decodes every agent's estimates, with increasing sequence numbers.
    let first = wait_until(DEADLINE, "estimates from all three", || {
        obs.with(|s| {
            (s.estimates.len() == 3).then(|| {
                s.estimates
                    .iter()
                    .map(|(r, e)| (r.clone(), e.seq))
                    .collect::<Vec<_>>()
            })
        })
    })
    .await;
    wait_until(DEADLINE, "sequence numbers increase", || {
        obs.with(|s| {
            first
                .iter()
                .all(|(r, seq)| s.estimates.get(r).is_some_and(|e| e.seq > *seq))
                .then_some(())
        })
    })
    .await;

    // Ageing: in r1's table, T_a(now) = T_a,reported − (now − stamp), the age is
    // bounded by the staleness age, and the reported T_a is what r2 published.
    let s1 = obs.status("r1").expect("status of r1");
    let p = status::peer(&s1, "r2").expect("r2 in r1's table");
    let now = s1.now;
    let stamp = p.stamp.expect("stamp");
    let reported = p.t_a_reported.expect("t_a_reported");
    let aged = p.t_a_aged.expect("t_a_aged");
    let age = p.age_s.expect("age");
    let max_age = s1.gossip.max_age_s;
    assert!((aged - (reported - (now - stamp))).abs() < 1e-9, "{p:?}");
    assert!(
        age >= 0.0 && age <= max_age,
        "age {age} vs max {max_age}: {p:?}"
    );
    assert!(aged < reported, "T_a ages down: {p:?}");
    assert!(reported > 0.0 && reported < 1e4, "plausible T_a: {p:?}");
    // Estimates are stamped on the shared fleet clock: within a few gossip periods of now.
    assert!((now - stamp).abs() < max_age, "{p:?}");
    // The agents run their QP and report it.
    assert!(s1.control.steps > 0, "{:?}", s1.control);
    assert!(
        s1.diagnostics.as_ref().is_some_and(|d| d.h_s.is_some()),
        "{:?}",
        s1.diagnostics
    );
    assert_eq!(status::rejected(&s1, "malformed"), 0, "{:?}", s1.rejected);
    fleet.assert_running();
}
