//! Swarm test 1: a station, 3 agents and their simulated robots over real Zenoh on loopback, at
//! least 3 charging cycles each: no `V < V_lb`, never two robots inside, consecutive arrivals at
//! least `δ_t − tol` apart — and no agent suspects an honest peer.

use std::time::Duration;

use homeward_tests::swarm::{Recorder, Swarm, SwarmSpec};
use homeward_tests::Observer;

/// Table 5.2's battery, 3 robots, `δ_t` 200 s (`δ_t,cr` = (T_a,full + T_ch)/3 ≈ 248 s).
/// Clock ×40: a cycle (≈ 745 s) takes ≈ 19 s of wall time.
/// `tol = 2 (T_g + T_c)` with `T_g = 40 / 20 Hz = 2 s` and `T_c = 40 / 100 Hz = 0.4 s` on the
/// fleet clock: `tol = 4.8 s` (derivation in `SwarmSpec::tolerance`).
const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_agents_and_a_station_keep_the_guarantees_for_three_cycles() {
    assert!(
        (SPEC.tolerance() - 4.8).abs() < 1e-9,
        "tol = 2 (T_g + T_c) = 4.8 s"
    );
    let mut swarm = Swarm::new(SPEC);
    swarm.start_all();
    let recorder = Recorder::connect(&swarm).await;
    let observer = Observer::connect(&swarm.fleet, &swarm.seed()).await;
    let robots = swarm.robot_ids();
    // 3 cycles ≈ 3 × 745 s fleet ≈ 56 s wall at ×40, plus the first approach and slack for a
    // loaded 2-core machine.
    recorder
        .wait_cycles(&mut swarm, &robots, 3, Duration::from_secs(150))
        .await;
    swarm.assert_running();
    recorder.assert_guarantees(&SPEC, |_| false);
    let pairs = recorder.with(|m| m.separations().iter().filter(|s| !s.first_cycle).count());
    assert!(
        pairs >= 6,
        "at least two full rounds of steady separations, got {pairs}"
    );

    // Honest peers are never quarantined: every plausibility verdict is zero.
    for r in &robots {
        let s = observer
            .wait_status(r, "a status after the cycles", |_| true)
            .await;
        let verdicts: u64 = s.suspicions.values().sum();
        assert_eq!(
            verdicts, 0,
            "{r} suspected an honest peer: {:?}",
            s.suspicions
        );
    }

    // The station measured the same arrivals, with the same tracker, in its durable log.
    let logged_arrivals = swarm
        .log_records()
        .iter()
        .filter(|r| r.event.kind() == "arrival")
        .count();
    assert!(
        logged_arrivals >= 9,
        "the station logged {logged_arrivals} arrivals, expected at least 9"
    );
    assert!(
        swarm
            .log_records()
            .iter()
            .all(|r| r.event.kind() != "overlap"),
        "the station logged an overlap"
    );
}
