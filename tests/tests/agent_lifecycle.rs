//! Lifecycle: SIGTERM gives a clean exit 0 within 2 s (final estimate, token undeclared,
//! session closed, so the peer sees it leave at once); configuration errors exit with code 2
//! and name the field, before anything starts.

use std::time::{Duration, Instant};

use homeward_tests::{agent_bin, status, wait_until, Child, Fleet, Observer, DEADLINE};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_exits_cleanly_within_two_seconds() {
    let mut fleet = Fleet::new(1.0);
    fleet.extra.push("peers.max_age_s=60".into());
    fleet.start(&["r1", "r2"]);
    let obs = Observer::connect(&fleet.fleet, &fleet.seed).await;
    wait_until(DEADLINE, "r1 sees r2", || {
        obs.status("r1")
            .filter(|s| status::in_view(s, "r2"))
            .map(|_| ())
    })
    .await;
    let seq_before = obs.with(|s| s.estimates.get("r2").map(|e| e.seq));

    let r2 = fleet.agent("r2");
    r2.signal("TERM");
    let t0 = Instant::now();
    let exit = r2
        .wait_timeout(Duration::from_secs(2))
        .unwrap_or_else(|| panic!("r2 still running 2 s after SIGTERM\n{}", r2.log_tail(20)));
    let took = t0.elapsed();
    assert!(exit.success(), "exit {exit}\n{}", r2.log_tail(20));
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert!(r2.log().contains("agent stopped"), "{}", r2.log_tail(20));

    // The token was undeclared: r1 drops r2 from its view (the staleness age is 60 s).
    obs.forget_status();
    wait_until(DEADLINE, "r2 out of r1's view", || {
        obs.status("r1")
            .filter(|s| status::peer(s, "r2").is_some_and(|p| p.alive == Some(false)))
            .map(|_| ())
    })
    .await;
    let seq_after = obs.with(|s| s.estimates.get("r2").map(|e| e.seq));
    assert!(seq_after >= seq_before, "{seq_before:?} -> {seq_after:?}");
    fleet.agents.remove("r2");
    fleet.assert_running();
}

fn run_to_exit(args: &[&str]) -> (Option<i32>, String) {
    let args: Vec<String> = args.iter().map(|s| (*s).to_owned()).collect();
    let mut c = Child::spawn("bad-config", &agent_bin(), &args, &[]);
    let status = c
        .wait_timeout(DEADLINE)
        .unwrap_or_else(|| panic!("agent with {args:?} did not exit"));
    (status.code(), c.log())
}

#[test]
fn configuration_errors_exit_2_and_name_the_field() {
    let (code, err) = run_to_exit(&["--speedup=-1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("clock.speedup"), "{err}");

    let (code, err) = run_to_exit(&["--set", "gossip.rat_hz=5"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("rat_hz"), "{err}");

    let (code, err) = run_to_exit(&["--robot", "a/b"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--robot"), "{err}");

    let (code, err) = run_to_exit(&["--zenoh-cfg", "no/such/key:1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no/such/key"), "{err}");

    let (code, err) = run_to_exit(&["--connect", "not-an-endpoint"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("zenoh.connect"), "{err}");
}
