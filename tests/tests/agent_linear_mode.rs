//! Chapter 4 (`mode = "linear"`) end to end: three `homeward-agent`s in linear mode and their
//! simulated robots (`homeward-sim robot`, `plant = "linear"`: Table 4.1's battery charging at
//! `k_ch` inside the region, no dock) over real Zenoh on 127.0.0.1, on a clock ×10. From the
//! feeds: every robot charges at least twice (agent status `state.charges` and the robot's
//! ground truth), `E ≥ E_lb` throughout (every telemetry sample, and the ground truth's least
//! `E`), never two robots inside the region at once (the station's [`ArrivalTracker`] fed with
//! every telemetry sample), and no agent refuses an estimate or suspects a peer.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use homeward_agent::status::Status;
use homeward_common::battery::TABLE_4_1;
use homeward_common::ids::FleetId;
use homeward_common::keys;
use homeward_common::occupancy::{ArrivalTracker, OccupancyConfig, OccupancyEvent};
use homeward_common::wire::{self, Telemetry};
use homeward_sim::robot::SimStatus;
use homeward_tests::{
    agent_bin, free_port, robot_args, sim_bin, unique, wait_until, within, Child, DEADLINE,
};
use homeward_transport::session::ZenohSettings;

const ROBOTS: usize = 3;
const SPEEDUP: f64 = 10.0;
/// Hz wall: the robots' telemetry and the agents' watchdog (0.2 s of fleet time per step).
const RATE_HZ: f64 = 50.0;
/// m, §4.5.1's charging radius.
const RADIUS: f64 = 0.2;
/// s, §4.5.1's `δ_t`.
const DELTA_T: f64 = 20.0;

/// What the test process records from the fleet.
#[derive(Default)]
struct Record {
    tracker: Option<ArrivalTracker>,
    events: Vec<OccupancyEvent>,
    /// V, least `E` per robot over every telemetry sample.
    min_e: BTreeMap<String, f64>,
    samples: BTreeMap<String, u64>,
    status: BTreeMap<String, Status>,
    sim: BTreeMap<String, SimStatus>,
}

fn sets(list: &[String]) -> Vec<String> {
    list.iter()
        .flat_map(|s| ["--set".to_owned(), s.clone()])
        .collect()
}

fn spawn_agent(fleet: &FleetId, k: usize, epoch: f64, ports: &[u16]) -> Child {
    let robot = format!("r{}", k + 1);
    let mut args: Vec<String> = [
        "--fleet",
        fleet.as_str(),
        "--robot",
        &robot,
        "--speedup",
        &SPEEDUP.to_string(),
        "--epoch",
        &epoch.to_string(),
        "--zenoh-cfg",
        "scouting/multicast/enabled:false",
        "--listen",
        &format!("tcp/127.0.0.1:{}", ports[k]),
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    if k > 0 {
        args.extend([
            "--connect".to_owned(),
            format!("tcp/127.0.0.1:{}", ports[0]),
        ]);
    }
    args.extend(sets(&[
        "mode=linear".into(),
        format!("linear.delta_t={DELTA_T}"),
        format!("station.radius={RADIUS}"),
        format!("model.fleet_index={k}"),
        format!("model.fleet_size={ROBOTS}"),
        format!("control.rate_hz={RATE_HZ}"),
        "gossip.rate_hz=20".into(),
        "status.rate_hz=4".into(),
        "control.command_ttl_s=0.1".into(),
        "peers.members=[\"r1\",\"r2\",\"r3\"]".into(),
    ]));
    Child::spawn(&robot, &agent_bin(), &args, &[])
}

fn spawn_robot(fleet: &FleetId, k: usize, epoch: f64, ports: &[u16]) -> Child {
    let robot = format!("r{}", k + 1);
    let extra = [
        "plant=\"linear\"".to_owned(),
        format!("station.radius={RADIUS}"),
        format!("seed={k}"),
    ];
    let connect = format!("tcp/127.0.0.1:{}", ports[k]);
    let args = robot_args(fleet, &robot, SPEEDUP, epoch, &connect, RATE_HZ, &extra);
    Child::spawn(&format!("{robot}.robot"), &sim_bin(), &args, &[])
}

async fn subscribe(
    session: &zenoh::Session,
    fleet: &FleetId,
    rec: &Arc<Mutex<Record>>,
) -> Vec<zenoh::pubsub::Subscriber<()>> {
    let (r, f) = (rec.clone(), fleet.clone());
    let telemetry = session
        .declare_subscriber(keys::telemetry_all(fleet))
        .callback(move |s| {
            let Some(robot) = keys::parse_robot_from_telemetry_key(&f, s.key_expr().as_str())
            else {
                return;
            };
            let Ok(t) = wire::decode_json::<Telemetry>(&s.payload().to_bytes()) else {
                return;
            };
            let Some(e) = t.voltage else { return };
            let mut g = r.lock().unwrap_or_else(|p| p.into_inner());
            let id = robot.to_string();
            let min = g.min_e.entry(id.clone()).or_insert(f64::INFINITY);
            *min = min.min(e);
            *g.samples.entry(id.clone()).or_insert(0) += 1;
            let d = t.position[0].hypot(t.position[1]);
            let Record {
                tracker, events, ..
            } = &mut *g;
            if let Some(tr) = tracker.as_mut() {
                tr.observe(t.stamp, &id, d, events);
            }
        })
        .await
        .expect("telemetry subscriber");
    let (r, f) = (rec.clone(), fleet.clone());
    let status = session
        .declare_subscriber(keys::agent_status_all(fleet))
        .callback(move |s| {
            let Some(robot) = keys::parse_robot_from_agent_status_key(&f, s.key_expr().as_str())
            else {
                return;
            };
            if let Ok(v) = serde_json::from_slice::<Status>(&s.payload().to_bytes()) {
                r.lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .status
                    .insert(robot.to_string(), v);
            }
        })
        .await
        .expect("status subscriber");
    let (r, f) = (rec.clone(), fleet.clone());
    let sim = session
        .declare_subscriber(keys::sim_status_all(fleet))
        .callback(move |s| {
            let Some(robot) = keys::parse_robot_from_sim_status_key(&f, s.key_expr().as_str())
            else {
                return;
            };
            if let Ok(v) = serde_json::from_slice::<SimStatus>(&s.payload().to_bytes()) {
                r.lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .sim
                    .insert(robot.to_string(), v);
            }
        })
        .await
        .expect("sim status subscriber");
    vec![telemetry, status, sim]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_linear_agents_charge_in_place_twice_each_one_at_a_time() {
    let fleet = FleetId::new(unique("lin")).expect("valid fleet id");
    let epoch = homeward_transport::clock::wall_unix_now().floor();
    let ports: Vec<u16> = (0..ROBOTS).map(|_| free_port()).collect();
    let rec = Arc::new(Mutex::new(Record {
        tracker: Some(ArrivalTracker::new(OccupancyConfig::new(RADIUS, DELTA_T))),
        ..Record::default()
    }));
    let mut children: Vec<Child> = Vec::new();
    for k in 0..ROBOTS {
        children.push(spawn_agent(&fleet, k, epoch, &ports));
        children.push(spawn_robot(&fleet, k, epoch, &ports));
    }
    let settings = ZenohSettings {
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: vec![format!("tcp/127.0.0.1:{}", ports[0])],
        overrides: vec!["scouting/multicast/enabled:false".into()],
        ..ZenohSettings::default()
    };
    let session = within(
        DEADLINE,
        "test session",
        homeward_transport::session::open(&settings),
    )
    .await
    .expect("test session");
    let _subs = subscribe(&session, &fleet, &rec).await;
    let robots: Vec<String> = (1..=ROBOTS).map(|k| format!("r{k}")).collect();
    let with = |f: &dyn Fn(&Record) -> bool| f(&rec.lock().unwrap_or_else(|p| p.into_inner()));

    // Every agent sees the other two.
    wait_until(DEADLINE, "every agent has its two peers in view", || {
        with(&|r| {
            robots.iter().all(|id| {
                r.status
                    .get(id)
                    .is_some_and(|s| s.peers.in_view == ROBOTS - 1)
            })
        })
        .then_some(())
    })
    .await;
    wait_two_charges_each(&rec, &robots, &mut children).await;
    check_guarantees(&rec.lock().unwrap_or_else(|p| p.into_inner()), &robots);
    drop(children);
}

/// Waits (80 s wall at most) until every robot has charged twice by its agent's status and by
/// its ground truth; panics with the counts, or with the log of a child that exited.
async fn wait_two_charges_each(rec: &Mutex<Record>, robots: &[String], children: &mut [Child]) {
    // Two charges each: the third robot's first arrival is ≈ 185 s of fleet time, its second
    // ≈ 135 s later (about 32 s of wall time at ×10); 80 s leaves room for a loaded machine.
    let charged_twice = |r: &Record| {
        robots.iter().all(|id| {
            r.status
                .get(id)
                .and_then(|s| s.state.as_ref())
                .is_some_and(|st| st.charges >= 2)
                && r.sim.get(id).is_some_and(|s| s.charges >= 2)
        })
    };
    let deadline = Duration::from_secs(80);
    let end = std::time::Instant::now() + deadline;
    while !charged_twice(&rec.lock().unwrap_or_else(|p| p.into_inner())) {
        for c in children.iter_mut() {
            assert!(
                c.try_status().is_none(),
                "{} exited:\n{}",
                c.name(),
                c.log_tail(30)
            );
        }
        if std::time::Instant::now() >= end {
            let g = rec.lock().unwrap_or_else(|p| p.into_inner());
            let charges: Vec<_> = robots
                .iter()
                .map(|id| {
                    (
                        id.clone(),
                        g.status
                            .get(id)
                            .and_then(|s| s.state.as_ref())
                            .map(|s| s.charges),
                        g.sim.get(id).map(|s| s.charges),
                    )
                })
                .collect();
            panic!("timed out after {deadline:?} waiting for two charges each: {charges:?}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// `E ≥ E_lb` in every sample and in the ground truth, no estimate refused (for its model or
/// any other reason), no peer suspected, never two robots inside at once.
fn check_guarantees(g: &Record, robots: &[String]) {
    let e_lb = TABLE_4_1.e_lb();
    for id in robots {
        let min = g.min_e[id];
        let truth = g.sim[id]
            .min_voltage
            .expect("the linear plant reports its least E");
        eprintln!(
            "{id}: {} telemetry samples, least E {min:.4} V (ground truth {truth:.4} V), highest E {:.4} V, charges {}",
            g.samples[id],
            g.sim[id].max_energy.unwrap_or(f64::NAN),
            g.sim[id].charges
        );
        assert!(min >= e_lb, "{id}: E fell to {min} V below E_lb {e_lb} V");
        // h_ov (4.19) ejects the robot at E_max; one 0.2 s tick charges at most k_ch · 0.2 s.
        let highest = g.sim[id]
            .max_energy
            .expect("the linear plant reports its highest E");
        let e_max = TABLE_4_1.e_max();
        assert!(
            highest <= e_max + 0.2 * TABLE_4_1.k_ch(),
            "{id}: E reached {highest} V above E_max {e_max} V"
        );
        assert!(
            truth >= e_lb,
            "{id}: the true E fell to {truth} V below E_lb"
        );
        let s = &g.status[id];
        let refused: BTreeMap<&String, &u64> = s
            .rejected
            .get("estimate")
            .map(|m| m.iter().filter(|(_, n)| **n > 0).collect())
            .unwrap_or_default();
        eprintln!("{id}: estimates refused {refused:?}");
        assert!(refused.is_empty(), "{id} refused estimates: {refused:?}");
        assert_eq!(
            s.rejected
                .get("estimate")
                .and_then(|m| m.get("other_model"))
                .copied(),
            Some(0),
            "{id} refused a peer of the other model"
        );
        let verdicts: u64 = s.suspicions.values().sum();
        assert_eq!(
            verdicts, 0,
            "{id} suspected an honest peer: {:?}",
            s.suspicions
        );
    }
    let tracker = g.tracker.as_ref().expect("tracker");
    let gaps: Vec<f64> = tracker.separations().iter().map(|s| s.separation).collect();
    eprintln!("arrival gaps (s): {gaps:.2?}");
    assert!(!gaps.is_empty(), "no two arrivals recorded");
    // Samples every 0.2 s of fleet time on a loaded machine: 1 s of slack.
    assert!(
        gaps.iter().all(|&g| g >= DELTA_T - 1.0),
        "arrivals closer than δ_t = {DELTA_T} s: {gaps:.2?}"
    );
    assert_eq!(
        tracker.overlaps(),
        0,
        "two robots were inside at once: {:?}",
        g.events
            .iter()
            .filter(|e| matches!(e, OccupancyEvent::Overlap { .. }))
            .collect::<Vec<_>>()
    );
}
