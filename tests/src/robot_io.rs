//! [`RobotStack`]: the test process as a robot stack — a Zenoh client of its agent that
//! publishes `robot/<robot>/telemetry` and `.../nominal` and records `.../command`, through the
//! same keys and payloads a real robot uses.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use homeward_common::ids::{FleetId, RobotId};
use homeward_common::keys;
use homeward_common::wire::{self, Command, Nominal, Telemetry};
use homeward_transport::clock::{ClockSettings, FleetClock};
use homeward_transport::session::{ZenohMode, ZenohSettings};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::Session;

use crate::{within, DEADLINE};

/// A robot stack in the test process.
pub struct RobotStack {
    pub session: Session,
    pub clock: FleetClock,
    telemetry: Publisher<'static>,
    nominal: Publisher<'static>,
    commands: Arc<Mutex<Vec<(Instant, Command)>>>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl RobotStack {
    /// Connects as a client to the agent at `endpoint` and waits until the agent's telemetry
    /// and nominal subscribers match.
    pub async fn connect(
        fleet: &FleetId,
        robot: &RobotId,
        endpoint: &str,
        clock: ClockSettings,
    ) -> Self {
        let settings = ZenohSettings {
            mode: ZenohMode::Client,
            connect: vec![endpoint.to_owned()],
            overrides: vec!["connect/timeout_ms:-1".to_owned()],
            ..ZenohSettings::default()
        };
        let session = within(
            DEADLINE,
            "robot stack session",
            homeward_transport::session::open(&settings),
        )
        .await
        .expect("robot stack session");
        // Block, not drop, under congestion: a test's samples must all arrive.
        let telemetry = session
            .declare_publisher(keys::telemetry(fleet, robot))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await
            .expect("telemetry publisher");
        let nominal = session
            .declare_publisher(keys::nominal(fleet, robot))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await
            .expect("nominal publisher");
        let commands = Arc::new(Mutex::new(Vec::new()));
        let c = commands.clone();
        let sub = session
            .declare_subscriber(keys::command(fleet, robot))
            .callback(move |s| {
                if let Ok(cmd) = wire::decode_json::<Command>(&s.payload().to_bytes()) {
                    c.lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push((Instant::now(), cmd));
                }
            })
            .await
            .expect("command subscriber");
        let stack = Self {
            session,
            clock: FleetClock::new(clock),
            telemetry,
            nominal,
            commands,
            _sub: sub,
        };
        within(
            DEADLINE,
            "the agent subscribes to the robot's keys",
            async {
                for p in [&stack.telemetry, &stack.nominal] {
                    while !p.matching_status().await.is_ok_and(|m| m.matching()) {
                        tokio::time::sleep(Duration::from_millis(20)).await;
                    }
                }
            },
        )
        .await;
        stack
    }

    /// s, the fleet clock now.
    pub fn now(&self) -> f64 {
        self.clock.now()
    }

    /// Publishes a telemetry sample.
    pub async fn telemetry(&self, t: &Telemetry) {
        self.raw_telemetry(serde_json::to_vec(t).expect("serialise"))
            .await;
    }

    /// Publishes any telemetry payload.
    pub async fn raw_telemetry(&self, bytes: Vec<u8>) {
        self.telemetry.put(bytes).await.expect("telemetry put");
    }

    /// Publishes a nominal.
    pub async fn nominal(&self, n: &Nominal) {
        self.nominal
            .put(serde_json::to_vec(n).expect("serialise"))
            .await
            .expect("nominal put");
    }

    /// Every command received so far, with its arrival time.
    pub fn commands(&self) -> Vec<(Instant, Command)> {
        self.commands
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Forgets the commands received so far.
    pub fn clear(&self) {
        self.commands
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
    }

    /// Waits for a command satisfying `pred`.
    pub async fn wait_command(
        &self,
        what: &str,
        mut pred: impl FnMut(&Command) -> bool,
    ) -> Command {
        let end = Instant::now() + DEADLINE;
        loop {
            if let Some((_, c)) = self.commands().into_iter().find(|(_, c)| pred(c)) {
                return c;
            }
            if Instant::now() > end {
                let last = self.commands().last().map(|(_, c)| c.clone());
                panic!(
                    "timed out after {DEADLINE:?} waiting for a command: {what}; last: {last:?}"
                );
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}
