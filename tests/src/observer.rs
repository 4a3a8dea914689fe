//! [`Observer`]: a Zenoh peer in the test process that records what the fleet publishes
//! (agents' status and estimates, simulated robots' ground truth) and can publish as a rogue.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use homeward_agent::status::Status;
use homeward_common::ids::{FleetId, RobotId};
use homeward_common::keys;
use homeward_common::wire::{self, Estimate};
use homeward_sim::robot::SimStatus;
use homeward_station::service::status::StationStatus;
use homeward_transport::session::ZenohSettings;
use zenoh::Session;

use crate::{within, DEADLINE};

/// What the observer has seen.
#[derive(Debug, Default)]
pub struct Seen {
    /// Latest status per robot (samples that are not an agent status are skipped).
    pub status: BTreeMap<String, Status>,
    /// Latest valid estimate per robot.
    pub estimates: BTreeMap<String, Estimate>,
    /// Estimates decoded per robot.
    pub estimate_count: BTreeMap<String, u64>,
    /// Latest ground truth of each simulated robot (`sim/<robot>/status`).
    pub sim: BTreeMap<String, SimStatus>,
}

/// A Zenoh peer in the test process observing a fleet.
pub struct Observer {
    /// The session (also usable to publish as a rogue).
    pub session: Session,
    seen: Arc<Mutex<Seen>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Observer {
    /// Connects to `seed` (multicast off) and subscribes to the fleet's status and estimates.
    pub async fn connect(fleet: &FleetId, seed: &str) -> Self {
        let settings = ZenohSettings {
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec![seed.to_owned()],
            ..ZenohSettings::default()
        };
        Self::connect_with(fleet, &settings).await
    }

    /// As [`Observer::connect`], with the session settings given (e.g. a dashboard's
    /// certificate in a secure swarm).
    pub async fn connect_with(fleet: &FleetId, settings: &ZenohSettings) -> Self {
        let session = within(
            DEADLINE,
            "observer session",
            homeward_transport::session::open(settings),
        )
        .await
        .expect("observer session");
        let seen = Arc::new(Mutex::new(Seen::default()));
        let s1 = seen.clone();
        let f1 = fleet.clone();
        let status = session
            .declare_subscriber(keys::agent_status_all(fleet))
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_owned();
                let Some(robot) = keys::parse_robot_from_agent_status_key(&f1, &key) else {
                    return;
                };
                if let Ok(v) = serde_json::from_slice::<Status>(&sample.payload().to_bytes()) {
                    s1.lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .status
                        .insert(robot.to_string(), v);
                }
            })
            .await
            .expect("status subscriber");
        let s2 = seen.clone();
        let estimates = session
            .declare_subscriber(keys::estimates_all(fleet))
            .callback(move |sample| {
                if let Ok(e) = wire::decode(&sample.payload().to_bytes()) {
                    let mut g = s2.lock().unwrap_or_else(|e| e.into_inner());
                    *g.estimate_count.entry(e.robot.to_string()).or_insert(0) += 1;
                    g.estimates.insert(e.robot.to_string(), e);
                }
            })
            .await
            .expect("estimate subscriber");
        let s3 = seen.clone();
        let f3 = fleet.clone();
        let sim = session
            .declare_subscriber(keys::sim_status_all(fleet))
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_owned();
                let Some(robot) = keys::parse_robot_from_sim_status_key(&f3, &key) else {
                    return;
                };
                if let Ok(v) = serde_json::from_slice::<SimStatus>(&sample.payload().to_bytes()) {
                    s3.lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .sim
                        .insert(robot.to_string(), v);
                }
            })
            .await
            .expect("sim status subscriber");
        Self {
            session,
            seen,
            _subs: vec![status, estimates, sim],
        }
    }

    /// Runs `f` on what was seen so far.
    pub fn with<T>(&self, f: impl FnOnce(&Seen) -> T) -> T {
        f(&self.seen.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// The latest status of `robot`.
    pub fn status(&self, robot: &str) -> Option<Status> {
        self.with(|s| s.status.get(robot).cloned())
    }

    /// The latest ground truth of the simulated robot `robot`.
    pub fn sim(&self, robot: &str) -> Option<SimStatus> {
        self.with(|s| s.sim.get(robot).cloned())
    }

    /// A feed of station `station`'s status, the last `ring` samples kept.
    pub async fn station_feed(&self, fleet: &FleetId, station: &str, ring: usize) -> StationFeed {
        let sub = self
            .session
            .declare_subscriber(keys::station_status(
                fleet,
                &homeward_common::ids::StationId::new(station).expect("station id"),
            ))
            .with(zenoh::handlers::RingChannel::new(ring))
            .await
            .expect("station status subscriber");
        StationFeed { sub }
    }

    /// Clears the recorded statuses (to wait for fresh ones).
    pub fn forget_status(&self) {
        self.seen
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .status
            .clear();
    }
}

/// A station's status feed ([`Observer::station_feed`]).
pub struct StationFeed {
    sub: zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>,
}

impl StationFeed {
    /// Every status received since the last call, oldest first; samples that are not a
    /// station status (a rogue's junk on the key) are skipped.
    pub fn drain(&self) -> Vec<StationStatus> {
        let mut out = Vec::new();
        while let Ok(Some(s)) = self.sub.try_recv() {
            if let Ok(v) = serde_json::from_slice(&s.payload().to_bytes()) {
                out.push(v);
            }
        }
        out
    }
}

/// Helpers over an agent's status.
pub mod status {
    use homeward_agent::status::{PeerLine, Status};

    /// The peer entry for `peer` in `status`.
    pub fn peer<'a>(status: &'a Status, peer: &str) -> Option<&'a PeerLine> {
        status.peers.entries.iter().find(|e| e.robot == peer)
    }

    /// Whether `peer` is in the view of the agent that sent `status`.
    pub fn in_view(status: &Status, peer: &str) -> bool {
        self::peer(status, peer).is_some_and(|e| e.in_view)
    }

    /// The refusal counter `reason` of input `input` (`estimate`, `telemetry`, …).
    pub fn refused(status: &Status, input: &str, reason: &str) -> u64 {
        status
            .rejected
            .get(input)
            .and_then(|r| r.get(reason))
            .copied()
            .unwrap_or(0)
    }

    /// The estimate refusal counter `reason`.
    pub fn rejected(status: &Status, reason: &str) -> u64 {
        refused(status, "estimate", reason)
    }

    /// Control ticks run.
    pub fn ticks(status: &Status) -> u64 {
        status.control.ticks
    }
}

/// The robot id `s` (panics on an invalid one: test code).
pub fn robot(s: &str) -> RobotId {
    RobotId::new(s).expect("valid robot id")
}

impl Observer {
    /// Waits until the latest status of `robot` satisfies `pred`; on timeout the panic shows
    /// the last status seen.
    pub async fn wait_status(
        &self,
        robot: &str,
        what: &str,
        mut pred: impl FnMut(&Status) -> bool,
    ) -> Status {
        let end = Instant::now() + DEADLINE;
        loop {
            let last = self.status(robot);
            if let Some(s) = last.as_ref().filter(|s| pred(s)) {
                return s.clone();
            }
            if Instant::now() >= end {
                panic!(
                    "timed out after {DEADLINE:?} waiting for {robot}: {what}; last status: {}",
                    last.map_or_else(|| "none".to_owned(), |s| format!("{s:?}"))
                );
            }
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }
}
