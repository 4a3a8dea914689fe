//! Bounds under a flood: while the fleet charges, an open-fleet attacker (no member lists, so
//! the caps are what stops it) invents 10 000 robot ids with fresh estimates and 2 000
//! liveliness tokens, and puts 900 KB payloads on the estimate, telemetry, nominal and command
//! keys. Every receiver refuses the big payloads undecoded and counts them, the peer tables
//! and the station's robot list stop at their cap, memory stays bounded, the control loop
//! runs on through the flood and keeps its deadlines after it, and the guarantees hold.
//!
//! `cargo test -p homeward-tests --test fleet_bounds -- --nocapture` prints the figures.

use std::time::Duration;

use homeward_agent::status::Status;
use homeward_common::ids::RobotId;
use homeward_common::keys;
use homeward_common::limits::PayloadClass;
use homeward_common::peers::DEFAULT_MAX_ROBOTS;
use homeward_common::wire::{self, Estimate};
use homeward_tests::swarm::{Recorder, Swarm, SwarmSpec};
use homeward_tests::{bench, forged_estimate, status, wait_until, Observer, DEADLINE};
use zenoh::qos::CongestionControl;

const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;
/// The incarnation of every invented robot (the recorder ignores it).
const FAKE_INCARNATION: u64 = 0xF1_00D;
const FAKE_IDS: usize = 10_000;
const FAKE_TOKENS: usize = 2_000;
/// Far above every payload bound, below Zenoh's 1 MiB `max_message_bytes`.
const BIG: usize = 900_000;
const BIG_PUTS: usize = 10;
/// What any process may grow by under the flood.
const RSS_BOUND_KB: u64 = 96 * 1024;

fn fake(i: usize, stamp: f64) -> Estimate {
    Estimate {
        position: [40.0, 40.0],
        ..forged_estimate(&format!("fake{i}"), FAKE_INCARNATION, 1, stamp, SPEC.k_e)
    }
}

/// kB, resident memory of process `pid`.
fn rss_kb(pid: u32) -> u64 {
    bench::proc_status_kb(pid, "VmRSS").expect("VmRSS of a running child")
}

/// Control periods of one agent: ticks run and deadlines missed (a late tick counts every
/// period it overran).
#[derive(Debug, Clone, Copy)]
struct LoopCounts {
    ticks: u64,
    missed: u64,
}

impl LoopCounts {
    fn periods(self) -> u64 {
        self.ticks + self.missed
    }
}

impl std::ops::Sub for LoopCounts {
    type Output = Self;
    fn sub(self, earlier: Self) -> Self {
        Self {
            ticks: self.ticks - earlier.ticks,
            missed: self.missed - earlier.missed,
        }
    }
}

fn loop_counts(observer: &Observer, robots: &[String]) -> Vec<LoopCounts> {
    robots
        .iter()
        .map(|r| {
            let s = observer.status(r).expect("status");
            LoopCounts {
                ticks: s.control.ticks,
                missed: s.control.missed_deadlines,
            }
        })
        .collect()
}

fn oversized(status: &Status, input: &str) -> u64 {
    status.inputs.get(input).map_or(0, |i| i.oversized)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_ids_and_oversized_payloads_stays_bounded() {
    let mut swarm = Swarm::new(SPEC);
    for r in swarm.robot_ids() {
        // An open fleet: no member list, so only the caps stand in the flood's way.
        swarm
            .agent_extra
            .insert(r, vec!["peers.members=[]".to_owned()]);
    }
    swarm.start_all();
    let recorder = Recorder::connect_ignoring(&swarm, &[FAKE_INCARNATION]).await;
    let observer = Observer::connect(&swarm.fleet, &swarm.seed()).await;
    let robots = swarm.robot_ids();
    recorder
        .wait_cycles(&mut swarm, &robots, 1, Duration::from_secs(120))
        .await;
    let station_status = observer.station_feed(&swarm.fleet, "dock", 4).await;
    let mut pids: Vec<(String, u32)> = robots
        .iter()
        .map(|r| (format!("agent {r}"), swarm.agent(r).pid()))
        .collect();
    pids.push((
        "station".into(),
        swarm.station.as_ref().expect("station").pid(),
    ));
    let before: Vec<u64> = pids.iter().map(|(_, p)| rss_kb(*p)).collect();
    let before_flood = loop_counts(&observer, &robots);

    // The flood, from one session in the fleet's network.
    let rogue = Recorder::connect_ignoring(&swarm, &[]).await.session;
    let fleet = swarm.fleet.clone();
    let mut tokens = Vec::new();
    for i in 0..FAKE_IDS {
        // Stamped as it is sent: a stamp shared by the whole flood would age past `max_age`
        // (a quarter second at ×40) before a slow machine had sent enough to fill a table.
        let now = SPEC.speedup * (homeward_transport::clock::wall_unix_now() - swarm.epoch);
        let e = fake(i, now);
        rogue
            .put(keys::estimate(&fleet, &e.robot), wire::encode(&e))
            .await
            .expect("put");
        if i < FAKE_TOKENS {
            tokens.push(
                rogue
                    .liveliness()
                    .declare_token(keys::alive_agent(&fleet, &e.robot))
                    .await
                    .expect("token"),
            );
        }
    }
    let r1 = RobotId::new("r1").expect("id");
    let big = vec![b'{'; BIG];
    for _ in 0..BIG_PUTS {
        for key in [
            keys::estimate(&fleet, &RobotId::new("fake0").expect("id")),
            keys::telemetry(&fleet, &r1),
            keys::nominal(&fleet, &r1),
            keys::command(&fleet, &r1),
        ] {
            rogue
                .put(key, big.clone())
                .congestion_control(CongestionControl::Block)
                .await
                .expect("big put");
        }
    }

    // Every receiver refused the big payloads undecoded, and the tables stopped at the cap.
    for r in &robots {
        let s = observer
            .wait_status(r, "oversized estimates refused, table capped", |s| {
                oversized(s, "estimate") > 0
                    && status::rejected(s, "table_full") > 0
                    && status::refused(s, "liveliness", "not_recorded") > 0
            })
            .await;
        let entries = s.peers.entries.len();
        assert!(
            entries <= 2 * DEFAULT_MAX_ROBOTS,
            "{r} holds {entries} peers"
        );
        eprintln!(
            "{r}: peers held {entries}, table_full {}, tokens not recorded {}, estimate inbox {:?}",
            status::rejected(&s, "table_full"),
            status::refused(&s, "liveliness", "not_recorded"),
            s.inputs.get("estimate")
        );
    }
    let s1 = observer
        .wait_status("r1", "oversized robot I/O refused", |s| {
            oversized(s, "telemetry") > 0 && oversized(s, "nominal") > 0
        })
        .await;
    eprintln!(
        "r1 telemetry inbox {:?}, nominal inbox {:?}",
        s1.inputs.get("telemetry"),
        s1.inputs.get("nominal")
    );
    let sim = wait_until(DEADLINE, "the robot refuses oversized commands", || {
        observer.sim("r1").filter(|s| s.commands.oversized > 0)
    })
    .await;
    eprintln!("r1 robot command inbox {:?}", sim.commands);
    let station = wait_until(DEADLINE, "the station refuses and caps", || {
        station_status.drain().pop().filter(|s| {
            s.counters.estimate_inbox.oversized > 0
                && s.counters
                    .rejected
                    .get("table_full")
                    .is_some_and(|n| *n > 0)
        })
    })
    .await;
    let listed = station.robots.len();
    assert!(
        listed <= 2 * DEFAULT_MAX_ROBOTS,
        "the station lists {listed}"
    );
    eprintln!(
        "station: robots listed {listed}, table_full {:?}, tokens not recorded {}, estimate inbox {:?}, status {} bytes",
        station.counters.rejected.get("table_full"),
        station.counters.liveliness_refused,
        station.counters.estimate_inbox,
        serde_json::to_vec(&station).map_or(0, |b| b.len())
    );
    assert!(
        PayloadClass::Estimate.max_bytes() < BIG && PayloadClass::Path.max_bytes() < BIG,
        "the payloads were oversized for every class"
    );

    let after_flood = loop_counts(&observer, &robots);

    // The fleet charges on through the flood's aftermath, with its deadlines and memory.
    recorder
        .wait_cycles(&mut swarm, &robots, 2, Duration::from_secs(120))
        .await;
    swarm.assert_running();
    recorder.assert_guarantees(&SPEC, |_| false);
    let end = loop_counts(&observer, &robots);
    for (k, r) in robots.iter().enumerate() {
        // A stalled loop misses nearly every period. Under the flood, on a saturated 2-core
        // machine, the loop must still run most periods; once it is over, nearly all (how
        // punctual it is belongs to the benchmarks).
        let (during, after) = (after_flood[k] - before_flood[k], end[k] - after_flood[k]);
        eprintln!(
            "{r}: missed {} of {} periods during the flood, {} of {} after it",
            during.missed,
            during.periods(),
            after.missed,
            after.periods()
        );
        assert!(during.ticks > 0 && after.ticks > 0);
        assert!(
            2 * during.missed <= during.periods(),
            "{r} missed {} of {} periods during the flood",
            during.missed,
            during.periods()
        );
        assert!(
            10 * after.missed <= after.periods(),
            "{r} missed {} of {} periods after the flood",
            after.missed,
            after.periods()
        );
    }
    for (k, (name, pid)) in pids.iter().enumerate() {
        let after = rss_kb(*pid);
        eprintln!(
            "{name}: RSS {} kB before the flood, {after} kB after",
            before[k]
        );
        assert!(
            after <= before[k] + RSS_BOUND_KB,
            "{name} grew from {} kB to {after} kB",
            before[k]
        );
    }
    drop(tokens);
}
