//! FW2 path mode (thesis chapter 6) end to end: one `homeward-agent` in `mode = "path"` with a
//! small energy budget driving a simulated robot (`homeward-sim robot`, energy plant) over the
//! robot I/O keys, the test as a scripted planner publishing waypoint lists (robot
//! → detour corner → station) on `robot/<robot>/path`, and bad path payloads that must be
//! refused and counted while the agent keeps running. From the status feed: paths admitted,
//! `s` rises, the reference returns, the robot arrives and charges with energy to spare, and
//! `h_e` never falls below 0. Plus: an unstable `path.v_r` is a configuration error.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use homeward_agent::status::Status;
use homeward_common::homing::HomingStep;
use homeward_common::ids::FleetId;
use homeward_common::keys;
use homeward_tests::status;
use homeward_tests::{
    agent_bin, free_port, robot, robot_args, sim_bin, unique, wait_until, within, Child, DEADLINE,
};
use homeward_transport::session::ZenohSettings;

/// The straight-line Scout Mini model (6.75) + 20 W as a single integrator: the guarantee
/// (Theorems 6–9) is exact for it, so `h_e ≥ 0` and `EOA ≥ 0` are hard assertions.
const SINGLE_INTEGRATOR: &str = "path.robot={ type = \"single_integrator\", power = { m0 = 21.234, m1 = 31.4578, m2 = 27.8126 } }";

fn sets(extra: &[&str]) -> Vec<String> {
    let mut a = Vec::new();
    for s in extra {
        a.push("--set".to_owned());
        a.push((*s).to_owned());
    }
    a
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn path_mode_returns_inside_its_budget_and_refuses_bad_paths() {
    let fleet = FleetId::new(unique("p")).expect("valid fleet id");
    let r1 = robot("r1");
    let port = free_port();
    let seed = format!("tcp/127.0.0.1:{port}");
    let epoch = homeward_transport::clock::wall_unix_now().floor();
    let mut args: Vec<String> = [
        "--fleet",
        fleet.as_str(),
        "--robot",
        "r1",
        "--speedup",
        "2",
        "--epoch",
        &epoch.to_string(),
        "--zenoh-cfg",
        "scouting/multicast/enabled:false",
        "--listen",
        &seed,
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    // 1000 J: the return starts after ≈ 12 s of fleet time (≈ 6 s wall at 2×).
    args.extend(sets(&[
        "mode=path",
        "model.u_max=1.0",
        "path.e_nom=1000",
        SINGLE_INTEGRATOR,
        "station.t_ch=4",
        "control.rate_hz=20",
        "status.rate_hz=10",
    ]));
    let mut agent = Child::spawn("path-r1", &agent_bin(), &args, &[]);
    // Its robot: the same single integrator and station, 20 samples per second.
    let robot_sets: Vec<String> = [
        "plant=energy",
        &SINGLE_INTEGRATOR.replace("path.robot=", "power="),
        "start=[2.5, 2.0]",
        "station.t_ch=4",
        "u_max=1.0",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    let mut sim = Child::spawn(
        "path-r1.robot",
        &sim_bin(),
        &robot_args(&fleet, "r1", 2.0, epoch, &seed, 20.0, &robot_sets),
        &[],
    );

    let settings = ZenohSettings {
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: vec![seed.clone()],
        ..ZenohSettings::default()
    };
    let session = within(
        DEADLINE,
        "test session",
        homeward_transport::session::open(&settings),
    )
    .await
    .expect("test session");
    // Every status sample, to check h_e over all of them.
    let samples: Arc<Mutex<Vec<Status>>> = Arc::new(Mutex::new(Vec::new()));
    let sink = samples.clone();
    let _status = session
        .declare_subscriber(keys::agent_status(&fleet, &r1))
        .callback(move |s| {
            if let Ok(v) = serde_json::from_slice::<Status>(&s.payload().to_bytes()) {
                sink.lock().unwrap_or_else(|e| e.into_inner()).push(v);
            }
        })
        .await
        .expect("status subscriber");
    let latest = {
        let samples = samples.clone();
        move || {
            samples
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .last()
                .cloned()
        }
    };
    let planner = session
        .declare_publisher(keys::path(&fleet, &r1))
        .await
        .expect("path publisher");
    within(DEADLINE, "the planner matches the agent", async {
        while !planner
            .matching_status()
            .await
            .map(|m| m.matching())
            .unwrap_or(false)
        {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    let first = wait_until(DEADLINE, "a path-mode status with a position", || {
        latest().filter(|s| s.path.as_ref().is_some_and(|p| p.position.is_some()))
    })
    .await;
    assert!(
        first.state.is_none(),
        "no FW1 state in path mode: {:?}",
        first.state
    );
    let path = first.path.as_ref().expect("a path view");
    assert!(
        path.stability.v_star > 0.8,
        "Lemma 12 report: {:?}",
        path.stability
    );

    // The scripted planner: every 200 ms wall, robot → detour corner → station.
    let stop = Arc::new(AtomicBool::new(false));
    let planner_task = {
        let stop = stop.clone();
        let latest = latest.clone();
        tokio::spawn(async move {
            let mut sent = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let pos = latest().and_then(|s| {
                    let [x, y] = s.path.as_ref()?.position?;
                    Some((x, y, s.now))
                });
                if let Some((x, y, now)) = pos.filter(|(x, y, _)| x.hypot(*y) > 0.5) {
                    let corner = if y.abs() > 0.3 { [x, 0.0] } else { [0.0, y] };
                    let msg = serde_json::json!({
                        "stamp": now.max(0.0),
                        "waypoints": [[x, y], corner, [0.0, 0.0]],
                    });
                    if planner.put(msg.to_string()).await.is_ok() {
                        sent += 1;
                    }
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            (planner, sent)
        })
    };

    wait_until(DEADLINE, "a planner path admitted", || {
        latest().filter(|s| s.path.as_ref().is_some_and(|p| p.admissions.admitted >= 1))
    })
    .await;

    // Bad paths, on a second publisher (the planner task owns the first).
    let rogue = session
        .declare_publisher(keys::path(&fleet, &r1))
        .await
        .expect("rogue publisher");
    for bad in [
        r#"{"stamp": 1, "waypoints": [[0, "#.to_owned(),
        r#"{"stamp": 1, "waypoints": [[NaN, 0], [0, 0]]}"#.to_owned(),
        r#"{"stamp": 1, "waypoints": [[1e999, 0], [0, 0]]}"#.to_owned(),
        r#"{"stamp": 1, "waypoints": [[1, 1]]}"#.to_owned(),
        r#"{"stamp": -1, "waypoints": [[1, 1], [0, 0]]}"#.to_owned(),
    ] {
        within(DEADLINE, "rogue put", async { rogue.put(bad).await })
            .await
            .expect("put");
    }
    let refused = wait_until(DEADLINE, "bad paths refused and counted", || {
        latest().filter(|s| {
            status::refused(s, "path", "malformed") >= 2
                && status::refused(s, "path", "invalid") >= 2
        })
    })
    .await;
    let steps_after_bad = refused.control.steps;

    // The return and the charge: ≈ 6 s of wall to the return, ≈ 3 s home, 2 s docked.
    let charged = wait_until(
        Duration::from_secs(40),
        "the robot came home and charged",
        || latest().filter(|s| s.path.as_ref().is_some_and(|p| p.charges >= 1)),
    )
    .await;
    stop.store(true, Ordering::Relaxed);
    let (_planner, sent) = planner_task.await.expect("planner task");
    assert!(
        agent.try_status().is_none(),
        "agent exited\n{}",
        agent.log_tail(30)
    );
    assert!(
        sim.try_status().is_none(),
        "robot exited\n{}",
        sim.log_tail(30)
    );
    assert!(
        charged.control.steps > steps_after_bad + 20,
        "kept stepping after the bad input: {:?}",
        charged.control
    );
    let charged_path = charged.path.as_ref().expect("a path view");

    let all = samples.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let steps: Vec<&HomingStep> = all
        .iter()
        .filter_map(|s| s.path.as_ref()?.step.as_ref())
        .collect();
    let h_e: Vec<f64> = steps.iter().map(|p| p.h_e).collect();
    let min_h_e = h_e.iter().copied().fold(f64::INFINITY, f64::min);
    let max_s = steps.iter().map(|p| p.s).fold(0.0, f64::max);
    let eoa = charged_path
        .energy_on_arrival
        .unwrap_or_else(|| panic!("energy on arrival reported: {charged_path:?}"));
    eprintln!(
        "path mode: {} status samples, {sent} plans sent, min h_e {min_h_e:.2} J, max s {max_s:.3}, EOA {eoa:.2} J, admissions {:?}",
        all.len(),
        charged_path.admissions
    );
    assert!(h_e.len() > 20, "{} samples with h_e", h_e.len());
    assert!(min_h_e >= 0.0, "h_e fell to {min_h_e}");
    assert!(max_s > 0.5, "the reference went home (max s {max_s})");
    assert!(steps.iter().any(|p| p.returning), "returning was reported");
    assert!(
        eoa >= 0.0,
        "arrived {eoa} J over the budget\n{charged_path:?}"
    );
    assert!(eoa <= 100.0, "arrived with {eoa} J of 1000 unused");
    assert!(charged_path.last_admission.is_some(), "{charged_path:?}");
    assert!(
        charged_path.admissions.admitted >= 1 && charged_path.counters.steps > 20,
        "{charged_path:?}"
    );
    // Path mode gossips no estimate.
    assert_eq!(charged.gossip.sent, 0, "{:?}", charged.gossip);

    agent.signal("TERM");
    let exit = agent
        .wait_timeout(Duration::from_secs(2))
        .unwrap_or_else(|| panic!("still running after SIGTERM\n{}", agent.log_tail(20)));
    assert!(exit.success(), "exit {exit}\n{}", agent.log_tail(20));
}

fn run_to_exit(args: &[String]) -> (Option<i32>, String) {
    let mut c = Child::spawn("bad-path-config", &agent_bin(), args, &[]);
    let status = c
        .wait_timeout(DEADLINE)
        .unwrap_or_else(|| panic!("agent with {args:?} did not exit"));
    (status.code(), c.log())
}

#[test]
fn unstable_path_settings_exit_2_and_name_the_field() {
    let (code, err) = run_to_exit(&sets(&["mode=path", "model.u_max=1.0", "path.v_r=0.95"]));
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("path.v_r") && err.contains("Lemma 12") && err.contains("0.8738"),
        "{err}"
    );
    // The FW1 default speed limit is below the Scout Mini's sqrt(m0/m2).
    let (code, err) = run_to_exit(&sets(&["mode=path"]));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("model.u_max"), "{err}");
    let (code, err) = run_to_exit(&sets(&[
        "mode=path",
        "model.u_max=1.0",
        "path.tracking=0.5",
    ]));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("path.tracking"), "{err}");
    let (code, err) = run_to_exit(&sets(&["mode=paht"]));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("mode"), "{err}");
}
