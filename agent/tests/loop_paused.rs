//! The daemon's loop on channels and tokio's paused clock: what the timers do, deterministic
//! and without Zenoh. Commands follow telemetry at once (no tick in between), the watchdog
//! stops the robot once its input goes stale, gossip and status keep their rates.

use std::time::Duration;

use homeward_agent::config::{AgentConfig, ENV_PREFIX};
use homeward_agent::core::AgentCore;
use homeward_agent::daemon::{run_loop, Event, Port};
use homeward_agent::status::{AlarmKind, Status};
use homeward_common::wire::{self, Command, CommandMode, Estimate, Nominal, Telemetry};
use homeward_transport::clock::{Clock, TokioClock};
use homeward_transport::config::{Loader, Override};
use homeward_transport::Shutdown;
use tokio::sync::mpsc;

/// What the loop published.
#[derive(Debug)]
enum Out {
    Command(Command),
    Estimate(Estimate),
    Status(Box<Status>),
}

struct ChannelPort {
    input: mpsc::UnboundedReceiver<Event>,
    output: mpsc::UnboundedSender<Out>,
}

impl Port for ChannelPort {
    async fn next(&mut self) -> anyhow::Result<Event> {
        self.input
            .recv()
            .await
            .ok_or_else(|| anyhow::anyhow!("input closed"))
    }
    async fn command(&mut self, c: &Command) -> anyhow::Result<()> {
        let _ = self.output.send(Out::Command(c.clone()));
        Ok(())
    }
    async fn estimate(&mut self, e: &Estimate) -> anyhow::Result<()> {
        let _ = self.output.send(Out::Estimate(e.clone()));
        Ok(())
    }
    async fn status(&mut self, s: &Status) {
        let _ = self.output.send(Out::Status(Box::new(s.clone())));
    }
}

struct Rig {
    input: mpsc::UnboundedSender<Event>,
    output: mpsc::UnboundedReceiver<Out>,
    clock: TokioClock,
    _trigger: homeward_transport::shutdown::Trigger,
}

/// The loop in a task, on a clock reading 100 s at the start, ×1.
fn start(sets: &[&str]) -> Rig {
    let cfg: AgentConfig = Loader::new(ENV_PREFIX)
        .overrides(
            sets.iter()
                .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
        )
        .load()
        .expect("valid config");
    let (tx_in, rx_in) = mpsc::unbounded_channel();
    let (tx_out, rx_out) = mpsc::unbounded_channel();
    let (trigger, mut shutdown) = Shutdown::manual();
    let clock = TokioClock::new(100.0, 1.0);
    tokio::spawn(async move {
        let mut core = AgentCore::new(&cfg, 1).expect("core");
        let mut port = ChannelPort {
            input: rx_in,
            output: tx_out,
        };
        run_loop(&mut core, &mut port, &clock, &mut shutdown)
            .await
            .expect("loop");
    });
    Rig {
        input: tx_in,
        output: rx_out,
        clock,
        _trigger: trigger,
    }
}

impl Rig {
    fn send_telemetry(&self, x: f64, voltage: f64) -> f64 {
        let stamp = self.clock.now();
        let t = Telemetry {
            stamp,
            position: [x, 0.0],
            heading: None,
            voltage: Some(voltage),
            energy: None,
            power: None,
        };
        let n = Nominal {
            stamp,
            u: [0.1, 0.0],
        };
        let send = |e| self.input.send(e).expect("loop running");
        send(Event::Nominal(wire::encode_json(&n).expect("valid")));
        send(Event::Telemetry(wire::encode_json(&t).expect("valid")));
        stamp
    }

    /// Everything published so far.
    fn drain(&mut self) -> Vec<Out> {
        let mut out = Vec::new();
        while let Ok(o) = self.output.try_recv() {
            out.push(o);
        }
        out
    }
}

fn commands(out: &[Out]) -> Vec<&Command> {
    out.iter()
        .filter_map(|o| match o {
            Out::Command(c) => Some(c),
            _ => None,
        })
        .collect()
}

#[tokio::test(start_paused = true)]
async fn a_command_follows_its_telemetry_without_waiting_for_a_tick() {
    let mut rig = start(&["control.rate_hz=1"]);
    // Let the first (immediate) ticks pass: no telemetry yet, so the robot is told to stop.
    tokio::time::sleep(Duration::from_millis(10)).await;
    let first = rig.drain();
    assert!(commands(&first)
        .iter()
        .all(|c| c.mode == CommandMode::LostStop));
    for k in 0..5 {
        let stamp = rig.send_telemetry(1.0 + 0.01 * f64::from(k), 8.0);
        // Yield without advancing the clock: the answer is already there.
        tokio::task::yield_now().await;
        tokio::time::sleep(Duration::ZERO).await;
        let out = rig.drain();
        let c = commands(&out);
        assert_eq!(c.len(), 1, "one command per sample: {out:?}");
        assert_eq!(c[0].telemetry_stamp, Some(stamp));
        assert_eq!(c[0].stamp, stamp, "stepped in the same instant");
        assert!((c[0].valid_until - stamp - 0.5).abs() < 1e-9);
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test(start_paused = true)]
async fn the_watchdog_stops_the_robot_once_its_telemetry_goes_stale() {
    let mut rig = start(&["control.rate_hz=10"]);
    for _ in 0..10 {
        rig.send_telemetry(1.0, 8.0);
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let out = rig.drain();
    assert!(commands(&out)
        .iter()
        .filter(|c| c.telemetry_stamp.is_some())
        .all(|c| c.mode != CommandMode::LostStop));
    let last = rig.clock.now() - 0.1;
    // Silence: within the 1 s timeout nothing happens, then a stop every watchdog tick.
    tokio::time::sleep(Duration::from_millis(850)).await;
    assert!(commands(&rig.drain()).is_empty(), "still fresh");
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let out = rig.drain();
    let lost = commands(&out);
    assert!(
        (8..=11).contains(&lost.len()),
        "about one per 100 ms tick: {}",
        lost.len()
    );
    assert!(lost.iter().all(|c| c.mode == CommandMode::LostStop
        && c.u == [0.0, 0.0]
        && c.telemetry_stamp.is_none()));
    assert!(lost[0].stamp - last > 1.0, "only after the timeout");
    let status = out.iter().rev().find_map(|o| match o {
        Out::Status(s) => Some(s),
        _ => None,
    });
    assert!(status.is_some_and(|s| s.alarms.iter().any(|a| a.kind == AlarmKind::InputLost)));
}

#[tokio::test(start_paused = true)]
async fn gossip_and_status_keep_their_rates_and_estimates_carry_the_measurement_stamp() {
    let mut rig = start(&["gossip.rate_hz=5", "status.rate_hz=2"]);
    let mut stamps = Vec::new();
    for _ in 0..20 {
        stamps.push(rig.send_telemetry(1.0, 8.0));
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let out = rig.drain();
    let estimates: Vec<&Estimate> = out
        .iter()
        .filter_map(|o| match o {
            Out::Estimate(e) => Some(e),
            _ => None,
        })
        .collect();
    let statuses = out.iter().filter(|o| matches!(o, Out::Status(_))).count();
    assert!(
        (9..=11).contains(&estimates.len()),
        "5 Hz over 2 s: {}",
        estimates.len()
    );
    assert!((4..=5).contains(&statuses), "2 Hz over 2 s: {statuses}");
    for e in &estimates {
        assert!(stamps.contains(&e.stamp), "stamped with a telemetry stamp");
    }
    assert!(estimates.windows(2).all(|w| w[1].seq == w[0].seq + 1));
}
