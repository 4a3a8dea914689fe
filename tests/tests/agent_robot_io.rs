//! Robot I/O is checked like any sensor input, end to end: a real `homeward-agent` on loopback
//! and the test as its robot stack (a Zenoh client on the agent's port, the documented JSON).
//! Stale, future-stamped, replayed, reordered and frozen telemetry, implausible voltages and
//! stale nominals are refused and counted, and the robot is stopped (or sent home) once its
//! input is lost; each command carries the stamp of the telemetry it answers and an expiry,
//! which the simulated robot honours when its agent freezes.

use std::time::Duration;

use homeward_agent::status::{AlarmKind, Status};
use homeward_common::wire::{CommandMode, Nominal, Telemetry};
use homeward_tests::robot_io::RobotStack;
use homeward_tests::status::refused;
use homeward_tests::{robot, wait_until, Fleet, Observer, DEADLINE};
use homeward_transport::clock::ClockSettings;

fn sample(stamp: f64, x: f64, voltage: f64) -> Telemetry {
    Telemetry {
        stamp,
        position: [x, 0.0],
        heading: None,
        voltage: Some(voltage),
        energy: None,
        power: None,
    }
}

/// One agent without a robot, a robot stack and an observer.
async fn rig(extra: &[&str]) -> (Fleet, RobotStack, Observer) {
    let mut fleet = Fleet::new(1.0);
    // The fleet clock reads 100 s at the start, so that "2 s ago" is a valid stamp.
    fleet.epoch -= 100.0;
    fleet.extra.extend(extra.iter().map(|s| (*s).to_owned()));
    fleet.start_agents(&["r1"]);
    let obs = Observer::connect(&fleet.fleet, &fleet.seed).await;
    let clock = ClockSettings {
        speedup: fleet.speedup,
        epoch: fleet.epoch,
    };
    let stack = RobotStack::connect(&fleet.fleet, &robot("r1"), &fleet.endpoint("r1"), clock).await;
    (fleet, stack, obs)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_sample_gets_its_command_and_bad_input_stops_the_robot() {
    // 3 s before telemetry counts as stale: room for the one-at-a-time sends below.
    let (mut fleet, stack, obs) = rig(&["control.telemetry_timeout_s=3"]).await;

    // A good sample and a fresh nominal: answered at once, with the sample's stamp.
    let now = stack.now();
    stack
        .nominal(&Nominal {
            stamp: now,
            u: [0.1, 0.0],
        })
        .await;
    stack.telemetry(&sample(now, 1.0, 8.0)).await;
    let c = stack
        .wait_command("the answer to the first sample", |c| {
            c.telemetry_stamp == Some(now)
        })
        .await;
    assert_eq!(c.mode, CommandMode::Passed, "{c:?}");
    assert_eq!(c.u, [0.1, 0.0]);
    assert!(
        (c.valid_until - c.stamp - 0.5).abs() < 1e-6,
        "command_ttl_s 0.5 at ×1: {c:?}"
    );
    assert!(c.stamp - now < 0.5, "stepped on arrival: {c:?}");

    // Everything a faulty robot stack can send.
    let t = stack.now();
    let bad: Vec<Vec<u8>> = vec![
        serde_json::to_vec(&sample(now, 1.0, 8.0)).expect("json"), // republished verbatim
        serde_json::to_vec(&sample(now - 0.05, 1.0, 8.0)).expect("json"), // older than the last
        serde_json::to_vec(&sample(t - 6.0, 1.0, 8.0)).expect("json"), // 6 s old
        serde_json::to_vec(&sample(t + 5.0, 1.0, 8.0)).expect("json"), // 5 s ahead
        serde_json::to_vec(&sample(t, 1.0, 7950.0)).expect("json"), // millivolts as volts
        serde_json::to_vec(&sample(t, 1.0, 6.5)).expect("json"),   // below V0 - k_b
        br#"{"stamp": 1, "position": [1, 0]}"#.to_vec(),           // no voltage
        br#"{"stamp": 1, "position": [1, 0], "voltage": 8.0, "extra": 1}"#.to_vec(),
    ];
    // One at a time, each counted before the next: the agent's input ring keeps the latest
    // few samples, as a control loop should, and a burst could overwrite some.
    let total = |s: &Status| -> u64 { s.rejected.get("telemetry").map_or(0, |m| m.values().sum()) };
    for (k, b) in bad.into_iter().enumerate() {
        stack.raw_telemetry(b).await;
        obs.wait_status("r1", &format!("bad sample {k} counted"), |s| {
            total(s) > k as u64
        })
        .await;
    }
    let s = obs
        .wait_status("r1", "every bad sample refused and counted", |s| {
            ["too_old", "from_future", "missing_voltage", "malformed"]
                .iter()
                .all(|r| refused(s, "telemetry", r) == 1)
                && refused(s, "telemetry", "not_increasing") == 2
                && refused(s, "telemetry", "implausible_voltage") == 2
        })
        .await;
    assert_eq!(
        s.control.steps, 1,
        "none of them was stepped: {:?}",
        s.control
    );
    // The good sample goes stale: the robot is stopped, in a mode of its own.
    let lost = stack
        .wait_command("the stop on lost input", |c| {
            c.mode == CommandMode::LostStop
        })
        .await;
    assert_eq!((lost.u, lost.telemetry_stamp), ([0.0, 0.0], None));
    obs.wait_status("r1", "the input-lost alarm", |s| {
        s.alarms.iter().any(|a| a.kind == AlarmKind::InputLost)
    })
    .await;

    // A frozen pipeline: the same reading re-stamped while the robot is told to move.
    stack.clear();
    for k in 0..25 {
        let t = stack.now();
        stack
            .nominal(&Nominal {
                stamp: t,
                u: [0.2, 0.0],
            })
            .await;
        stack.telemetry(&sample(t, 1.5, 7.9)).await;
        if k == 0 {
            stack
                .wait_command("a moving command", |c| c.u[0] > 0.0)
                .await;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let s = obs
        .wait_status("r1", "the frozen telemetry refused", |s| {
            refused(s, "telemetry", "frozen") >= 5
        })
        .await;
    eprintln!("frozen: {:?}", s.rejected.get("telemetry"));
    stack
        .wait_command("stopped once the frozen reading is stale", |c| {
            c.mode == CommandMode::LostStop
        })
        .await;

    // Stale and reordered nominals: refused or counted as zero. First let the last good
    // nominal age past nominal_timeout_s (1 s): that is the condition under test.
    let last_nominal = stack.now();
    wait_until(DEADLINE, "the last nominal is stale", || {
        (stack.now() > last_nominal + 1.2).then_some(())
    })
    .await;
    let t = stack.now();
    stack
        .nominal(&Nominal {
            stamp: t - 3.0,
            u: [0.2, 0.0],
        })
        .await;
    stack
        .nominal(&Nominal {
            stamp: t + 3.0,
            u: [0.2, 0.0],
        })
        .await;
    stack.telemetry(&sample(t, 1.0, 7.8)).await;
    let c = stack
        .wait_command("the answer without a fresh nominal", |c| {
            c.telemetry_stamp == Some(t)
        })
        .await;
    assert_eq!(c.u, [0.0, 0.0], "no fresh nominal: zero");
    let s = obs
        .wait_status("r1", "stale nominals counted", |s| {
            refused(s, "nominal", "too_old") == 1 && refused(s, "nominal", "from_future") == 1
        })
        .await;
    assert!(s.control.nominal_stale_steps >= 1, "{:?}", s.control);
    fleet.assert_running();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_straight_return_policy_sends_the_robot_home_from_its_last_position() {
    let (mut fleet, stack, obs) = rig(&["control.on_telemetry_loss=\"straight_return\""]).await;
    let t = stack.now();
    stack.telemetry(&sample(t, 2.0, 8.0)).await;
    stack
        .wait_command("the answer", |c| c.telemetry_stamp == Some(t))
        .await;
    let c = stack
        .wait_command("the loss command", |c| c.mode == CommandMode::LostReturn)
        .await;
    assert!(
        (c.u[0] + 0.1).abs() < 1e-9 && c.u[1].abs() < 1e-9,
        "toward the station at v_r: {c:?}"
    );
    assert!(c.telemetry_stamp.is_none());
    let s = obs
        .wait_status("r1", "loss counted", |s| s.control.telemetry_lost)
        .await;
    assert!(s.control.telemetry_lost_ticks >= 1, "{:?}", s.control);
    fleet.assert_running();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frozen_agent_leaves_its_robot_stopped_not_driving() {
    let mut fleet = Fleet::new(10.0);
    fleet.start(&["r1"]);
    let obs = Observer::connect(&fleet.fleet, &fleet.seed).await;
    let moving = wait_until(DEADLINE, "the robot takes commands", || {
        obs.sim("r1").filter(|s| s.counters.commands > 20)
    })
    .await;
    assert_eq!(moving.counters.expirations, 0);
    fleet.agent("r1").signal("STOP");
    let stopped = wait_until(DEADLINE, "the last command expires", || {
        obs.sim("r1")
            .filter(|s| s.counters.expirations == 1 && s.command.as_ref().is_some_and(|c| !c.valid))
    })
    .await;
    let later = wait_until(DEADLINE, "the robot stands still", || {
        obs.sim("r1").filter(|s| s.now > stopped.now + 10.0)
    })
    .await;
    assert_eq!(
        later.position, stopped.position,
        "no motion on an expired command"
    );
    assert!(later.counters.expired_ticks > stopped.counters.expired_ticks);
    fleet.agent("r1").signal("CONT");
    wait_until(DEADLINE, "commands again after SIGCONT", || {
        obs.sim("r1").filter(|s| {
            s.counters.commands > later.counters.commands
                && s.command.as_ref().is_some_and(|c| c.valid)
        })
    })
    .await;
    fleet.assert_running();
}
