//! Swarm test 3: SIGKILL one agent mid-run. Its robot stops once the last command expires
//! (nothing drives a robot whose agent is gone), the others drop it within the liveliness
//! window; restarted (a new incarnation of the same robot id, on the port its robot is a client
//! of), it picks its robot up again, rejoins their views and is coordinated without a violation.

use std::time::{Duration, Instant};

use homeward_common::occupancy::OccupancyEvent;
use homeward_tests::swarm::{Recorder, Swarm, SwarmSpec};
use homeward_tests::{status, wait_until, Observer, DEADLINE};

/// As swarm test 1: Table 5.2's battery, 3 robots, `δ_t` 200 s (`δ_t,cr` ≈ 248 s), clock ×40.
/// `tol = 2 (T_g + T_c)`, `T_g = 40 / 20 Hz = 2 s`, `T_c = 40 / 100 Hz = 0.4 s`: `tol = 4.8 s`.
const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;

/// Liveliness loss on SIGKILL is 2–4 ms when measured across processes here; the statuses come at 4 Hz;
/// allow for a loaded 2-core machine.
const LIVELINESS_WINDOW: Duration = Duration::from_secs(5);

/// A cycle (≈ 745 s fleet) at ×40 is ≈ 19 s of wall time; allow two.
const CYCLE_WAIT: Duration = Duration::from_secs(60);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_agent_leaves_and_rejoins_without_a_violation() {
    let mut swarm = Swarm::new(SPEC);
    swarm.start_all();
    let recorder = Recorder::connect(&swarm).await;
    let observer = Observer::connect(&swarm.fleet, &swarm.seed()).await;
    let robots = swarm.robot_ids();
    recorder
        .wait_cycles(&mut swarm, &robots, 1, Duration::from_secs(90))
        .await;

    // Kill r2 just after a charge, out on its mission (full: standing still while its agent is
    // down costs it only a little charge; not inside: its last estimate would leave it "inside"
    // for any observer).
    recorder
        .wait_left_after_charge("r2", Duration::from_secs(60))
        .await;
    let old_incarnation = observer
        .wait_status("r1", "r2's incarnation known", |s| {
            status::peer(s, "r2").is_some_and(|e| e.incarnation.is_some())
        })
        .await;
    let old_incarnation = status::peer(&old_incarnation, "r2").and_then(|e| e.incarnation);
    let commands_before = observer.sim("r2").map_or(0, |s| s.counters.commands);
    swarm.kill_agent("r2");
    let killed = Instant::now();
    for peer in ["r1", "r3"] {
        observer.forget_status();
        wait_until(
            LIVELINESS_WINDOW,
            &format!("{peer} drops r2 from its view"),
            || {
                observer
                    .status(peer)
                    .filter(|s| !status::in_view(s, "r2"))
                    .map(|_| ())
            },
        )
        .await;
    }
    assert!(killed.elapsed() < LIVELINESS_WINDOW);
    // The robot honours valid_until: stopped, and standing still.
    let stopped = wait_until(DEADLINE, "r2's robot stops on the expired command", || {
        observer
            .sim("r2")
            .filter(|s| s.counters.expirations >= 1 && s.command.as_ref().is_some_and(|c| !c.valid))
    })
    .await;
    let later = wait_until(DEADLINE, "a later ground truth of r2", || {
        observer.sim("r2").filter(|s| s.now > stopped.now + 20.0)
    })
    .await;
    assert_eq!(
        stopped.position, later.position,
        "r2 stands still without its agent"
    );
    assert!(stopped.counters.commands >= commands_before);

    // Restart r2: a new incarnation on its port; its robot reconnects, both peers take it back.
    let r2_cycles = recorder.with(|m| m.cycles("r2"));
    let restarted_at =
        swarm.spec.speedup * (homeward_transport::clock::wall_unix_now() - swarm.epoch);
    swarm.start_agent(1);
    for peer in ["r1", "r3"] {
        observer
            .wait_status(peer, "r2 back in view", |s| status::in_view(s, "r2"))
            .await;
    }
    wait_until(DEADLINE, "r2's robot takes fresh commands", || {
        observer
            .sim("r2")
            .filter(|s| s.counters.commands > later.counters.commands)
    })
    .await;
    let survivors = ["r1".to_owned(), "r3".to_owned()];
    // It is coordinated: it charges again, and so do the others after it.
    recorder
        .wait_cycles(&mut swarm, &["r2".to_owned()], r2_cycles + 1, CYCLE_WAIT)
        .await;
    let after = recorder.with(|m| (m.cycles("r1"), m.cycles("r3")));
    recorder
        .wait_cycles(&mut swarm, &survivors[..1], after.0 + 1, CYCLE_WAIT)
        .await;
    recorder
        .wait_cycles(&mut swarm, &survivors[1..], after.1 + 2, 2 * CYCLE_WAIT)
        .await;
    swarm.assert_running();
    // The restarted robot starts full with an arbitrary V_m, and taking it back moves the
    // others' arrivals too: a new membership has a first cycle, like the fleet's very first one
    // (which the thesis's measure excludes). So each robot's first arrival after the restart
    // is not held to δ_t − tol; every later one is, and V ≥ V_lb and no overlap hold
    // throughout.
    let first_after: Vec<(String, f64)> = recorder.with(|m| {
        let mut firsts: Vec<(String, f64)> = Vec::new();
        for e in &m.events {
            if let OccupancyEvent::Arrival { t, robot, .. } = e {
                if *t > restarted_at && !firsts.iter().any(|(r, _)| r == robot) {
                    firsts.push((robot.clone(), *t));
                }
            }
        }
        firsts
    });
    recorder.assert_guarantees(&SPEC, |s| {
        first_after
            .iter()
            .any(|(r, t)| *r == s.later && (s.t - t).abs() < 1e-6)
    });
    let checked = recorder.with(|m| {
        m.separations()
            .iter()
            .filter(|s| {
                s.t > restarted_at
                    && !first_after
                        .iter()
                        .any(|(r, t)| *r == s.later && (s.t - t).abs() < 1e-6)
            })
            .count()
    });
    assert!(
        checked >= 2,
        "separations checked after the rejoin: {checked}"
    );
    // r1 follows the new incarnation.
    let status = observer.status("r1").expect("r1 status");
    let now_inc = status::peer(&status, "r2").and_then(|e| e.incarnation);
    assert!(
        now_inc.is_some() && now_inc != old_incarnation,
        "r1 follows r2's new incarnation (was {old_incarnation:?}, now {now_inc:?})"
    );
}
