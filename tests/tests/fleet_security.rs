//! Only fleet members speak, and each only for itself: the swarm over mutual TLS with the access
//! rules, as a peer mesh and behind `homeward-station router`, charging cycle after cycle, while
//! outsiders (no certificate, another CA, plain TCP — from our code and from the third-party
//! Python `eclipse-zenoh` client) and an insider with a real certificate try to speak.
//!
//! Certificates come from `deploy/pki/make-certs.sh` (openssl); the Python client from
//! `pip install eclipse-zenoh==1.10.2` (`.ci/run` installs it).

use std::future::IntoFuture as _;
use std::process::Command;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use homeward_common::ids::RobotId;
use homeward_common::keys;
use homeward_common::wire::{self, Estimate, Phase};
use homeward_station::service::status::StationStatus;
use homeward_tests::observer::status;
use homeward_tests::pki::Pki;
use homeward_tests::station::wait_for;
use homeward_tests::swarm::{Recorder, Swarm, SwarmSpec};
use homeward_tests::{forged_estimate, within, Observer, DEADLINE};
use homeward_transport::ZenohSettings;
use zenoh::Session;

const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;

/// The incarnation of every forged estimate: whoever accepted one reports it as a rival.
const FORGED_INCARNATION: u64 = 0x0bad_cafe;
/// The sequence number of the forged station event.
const FORGED_SEQ: u64 = 987_654_321;

async fn open(settings: &ZenohSettings) -> Session {
    within(
        DEADLINE,
        "a test session",
        homeward_transport::session::open(settings),
    )
    .await
    .expect("session opens")
}

/// r1 on its way home, as the insider forges it.
fn forged(robot: &str) -> Estimate {
    Estimate {
        position: [0.0, 0.0],
        v_m: 7.3,
        t_a: 30.0,
        phase: Phase::Returning,
        ..forged_estimate(robot, FORGED_INCARNATION, 1, 0.0, 0.00195)
    }
}

/// What the insider (robot r2's real certificate) and an outsider try, `rounds` times.
async fn attack(s: &Session, swarm: &Swarm, fleet_now: f64, rounds: u32) {
    let fleet = &swarm.fleet;
    let r1 = RobotId::new("r1").expect("id");
    let station = homeward_common::ids::StationId::new("dock").expect("id");
    let command = format!(
        "{{\"u\":[5.0,5.0],\"mode\":\"passed\",\"telemetry_stamp\":{fleet_now},\"valid_until\":{}}}",
        fleet_now + 1e6
    );
    let event = format!(
        "{{\"seq\":{FORGED_SEQ},\"station\":\"dock\",\"wall\":0,\"event\":{{\"kind\":\"overlap\",\"t\":0,\"robot\":\"r1\",\"inside\":[\"r2\"]}},\"crc32\":\"00000000\"}}"
    );
    for i in 0..rounds {
        let e = Estimate {
            seq: u64::from(i) + 1,
            stamp: fleet_now,
            ..forged("r1")
        };
        let _ = s.put(keys::estimate(fleet, &r1), wire::encode(&e)).await;
        let _ = s.put(keys::command(fleet, &r1), command.clone()).await;
        let _ = s
            .put(keys::station_events(fleet, &station), event.clone())
            .await;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn fleet_now(swarm: &Swarm) -> f64 {
    swarm.spec.speedup * (homeward_transport::clock::wall_unix_now() - swarm.epoch)
}

/// The third-party client: Python `eclipse-zenoh` connecting with the given TLS files (or
/// none), subscribing to the fleet for `seconds` and putting a forged estimate; prints what it
/// received and whether it had a link.
fn python_outsider(
    endpoint: &str,
    ca: Option<&str>,
    cert: Option<(&str, &str)>,
    fleet_all: &str,
) -> (u64, u64) {
    let script = r#"
import json, sys, time, zenoh
endpoint, ca, cert, key, fleet_all = sys.argv[1:6]
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("listen/endpoints", "[]")
conf.insert_json5("scouting/multicast/enabled", "false")
if ca:
    conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(ca))
if cert:
    conf.insert_json5("transport/link/tls/enable_mtls", "true")
    conf.insert_json5("transport/link/tls/connect_certificate", json.dumps(cert))
    conf.insert_json5("transport/link/tls/connect_private_key", json.dumps(key))
got = [0]
def count(sample):
    # Its own forgeries loop back locally: count only what came from elsewhere.
    if sample.payload.to_bytes() != b"\x01forged":
        got[0] += 1
with zenoh.open(conf) as s:
    s.declare_subscriber(fleet_all, count)
    end = time.time() + 3.0
    while time.time() < end:
        s.put(fleet_all.replace("**", "agent/r1/estimate"), b"\x01forged")
        time.sleep(0.05)
    peers = len(list(s.info.peers_zid())) + len(list(s.info.routers_zid()))
    print(json.dumps({"received": got[0], "links": peers}))
"#;
    let (c, k) = cert.unwrap_or(("", ""));
    let out = Command::new("python3")
        .args(["-c", script, endpoint, ca.unwrap_or(""), c, k, fleet_all])
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "the Python client failed (pip install eclipse-zenoh==1.10.2): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .last()
            .unwrap_or("{}")
            .as_bytes(),
    )
    .expect("JSON from the Python client");
    (
        v["received"].as_u64().expect("received"),
        v["links"].as_u64().expect("links"),
    )
}

async fn secure_swarm_keeps_the_guarantees_and_nobody_speaks_for_another(router: bool) {
    let _one = homeward_tests::swarm::exclusive().await;
    let mut swarm = Swarm::secure(SPEC, router);
    swarm.start_all();
    let recorder = Recorder::connect(&swarm).await;
    let observer = Observer::connect_with(&swarm.fleet, &swarm.session_settings("observer")).await;
    let fleet_all = keys::everything(&swarm.fleet);
    let robots = swarm.robot_ids();

    // Outsiders, from our own process: QUIC without a certificate, a certificate of another
    // CA named like a real agent. Raw Zenoh configurations: our own builder refuses such
    // settings. (Plaintext on the fleet's port is the Python client's, below: this build has
    // no UDP link.)
    let sec = swarm.security.clone().expect("secure");
    let rogue = Pki::new(
        &std::env::temp_dir().join(homeward_tests::unique("rogue-ca")),
        &["agent.r2"],
    );
    let seed = swarm.seed();
    let ca = sec.pki.dir.join("ca.pem").display().to_string();
    let rogue_ca = rogue.dir.join("ca.pem").display().to_string();
    let rogue_cert = rogue.dir.join("agent.r2.pem").display().to_string();
    let rogue_key = rogue.dir.join("agent.r2.key").display().to_string();
    let q = |x: &str| format!("\"{x}\"");
    let plain_ep = seed.replace("quic/", "udp/");
    let outsider_cfgs: Vec<(&str, Vec<(&str, String)>)> = vec![
        (
            "no certificate",
            vec![
                ("connect/endpoints", format!("[{}]", q(&seed))),
                ("transport/link/tls/root_ca_certificate", q(&ca)),
            ],
        ),
        (
            "another CA",
            vec![
                ("connect/endpoints", format!("[{}]", q(&seed))),
                ("transport/link/tls/root_ca_certificate", q(&rogue_ca)),
                ("transport/link/tls/enable_mtls", "true".into()),
                ("transport/link/tls/connect_certificate", q(&rogue_cert)),
                ("transport/link/tls/connect_private_key", q(&rogue_key)),
            ],
        ),
    ];
    let mut outsiders = Vec::new();
    for (name, pairs) in outsider_cfgs {
        let mut cfg = zenoh::Config::default();
        // A peer, so that the session opens even with every link refused (a client's open
        // would fail outright: refused too, but nothing left to observe).
        let mode = "\"peer\"";
        for (k, v) in [
            ("mode", mode.to_owned()),
            ("listen/endpoints", "[]".to_owned()),
            ("scouting/multicast/enabled", "false".to_owned()),
        ]
        .into_iter()
        .chain(pairs)
        {
            cfg.insert_json5(k, &v).expect("outsider config");
        }
        let s = within(
            DEADLINE,
            "an outsider session",
            zenoh::open(cfg).into_future(),
        )
        .await
        .expect("an outsider's session opens (with no link)");
        let n = Arc::new(AtomicU64::new(0));
        let c = n.clone();
        // Only what comes from elsewhere: its own attacks would loop back locally.
        s.declare_subscriber(fleet_all.clone())
            .allowed_origin(zenoh::sample::Locality::Remote)
            .callback(move |_| {
                c.fetch_add(1, Ordering::Relaxed);
            })
            .background()
            .await
            .expect("subscriber");
        outsiders.push((name, s, n));
    }

    // What members see: the forged command on robot/r1/command, the station's status.
    let forged_commands = Arc::new(AtomicU64::new(0));
    let fc = forged_commands.clone();
    observer
        .session
        .declare_subscriber(keys::command(
            &swarm.fleet,
            &RobotId::new("r1").expect("id"),
        ))
        .callback(move |sample| {
            if String::from_utf8_lossy(&sample.payload().to_bytes()).contains("[5.0,5.0]") {
                fc.fetch_add(1, Ordering::Relaxed);
            }
        })
        .background()
        .await
        .expect("command subscriber");
    let station_status = Arc::new(std::sync::Mutex::new(None::<StationStatus>));
    let ss = station_status.clone();
    observer
        .session
        .declare_subscriber(keys::station_status_all(&swarm.fleet))
        .callback(move |sample| {
            if let Ok(v) = serde_json::from_slice(&sample.payload().to_bytes()) {
                *ss.lock().unwrap_or_else(|e| e.into_inner()) = Some(v);
            }
        })
        .background()
        .await
        .expect("status subscriber");

    // The insider: robot r2's real certificate, speaking for r1 and for the station.
    let mut insider_settings = swarm.session_settings("test");
    insider_settings.tls = Some(sec.pki.tls("agent.r2"));
    insider_settings.access_control = None;
    let insider = open(&insider_settings).await;
    // The insider is in the fleet before it attacks: linked, and hearing r1's real estimates
    // (reads are allowed), so what it then fails to reach it failed for the rules alone.
    let insider_heard = Arc::new(AtomicU64::new(0));
    let ih = insider_heard.clone();
    insider
        .declare_subscriber(keys::estimate(
            &swarm.fleet,
            &RobotId::new("r1").expect("id"),
        ))
        .callback(move |_| {
            ih.fetch_add(1, Ordering::Relaxed);
        })
        .background()
        .await
        .expect("insider subscriber");
    wait_for("the insider linked and hearing r1", || {
        let insider = &insider;
        let heard = insider_heard.load(Ordering::Relaxed);
        async move {
            let links = insider.info().peers_zid().await.count()
                + insider.info().routers_zid().await.count();
            (links > 0 && heard > 0).then_some(())
        }
    })
    .await;

    // The fleet charges over mTLS while they try.
    recorder
        .wait_cycles(&mut swarm, &robots, 1, Duration::from_secs(120))
        .await;
    attack(&insider, &swarm, fleet_now(&swarm), 50).await;
    for (_, s, _) in &outsiders {
        attack(s, &swarm, fleet_now(&swarm), 10).await;
    }
    let (py0_received, py0_links) = python_outsider(&plain_ep, None, None, &fleet_all);
    let (py_received, py_links) = python_outsider(&seed, Some(&ca), None, &fleet_all);
    let (py2_received, py2_links) = python_outsider(
        &seed,
        Some(&rogue_ca),
        Some((&rogue_cert, &rogue_key)),
        &fleet_all,
    );
    recorder
        .wait_cycles(&mut swarm, &robots, 2, Duration::from_secs(120))
        .await;
    swarm.assert_running();
    recorder.assert_guarantees(&SPEC, |_| false);

    // Nobody outside heard or reached anything.
    for (name, s, n) in &outsiders {
        assert_eq!(
            n.load(Ordering::Relaxed),
            0,
            "{name} received fleet traffic"
        );
        let links = s.info().peers_zid().await.count() + s.info().routers_zid().await.count();
        assert_eq!(links, 0, "{name} has a link into the fleet");
    }
    assert_eq!(
        (py0_received, py0_links),
        (0, 0),
        "Python client in plaintext (UDP) on the fleet's port"
    );
    assert_eq!(
        (py_received, py_links),
        (0, 0),
        "Python client without a certificate"
    );
    assert_eq!(
        (py2_received, py2_links),
        (0, 0),
        "Python client with another CA's certificate"
    );

    // The insider's forgeries reached nobody: no agent and not the station saw a rival r1, no
    // forged event was published, the observer never saw the forged command.
    for r in ["r2", "r3"] {
        let s = observer
            .wait_status(r, "a status after the attack", |_| true)
            .await;
        assert_eq!(
            status::rejected(&s, "incarnation_conflict"),
            0,
            "{r} received r1's forged estimates: {:?}",
            s.rejected
        );
    }
    let started = Instant::now();
    let st = loop {
        if let Some(s) = station_status
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
        {
            break s;
        }
        assert!(started.elapsed() < DEADLINE, "no station status");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(st.duplicates.is_empty(), "{:?}", st.duplicates);
    assert!(
        swarm.log_records().iter().all(|r| r.seq != FORGED_SEQ),
        "a forged event in the log"
    );
    assert_eq!(
        forged_commands.load(Ordering::Relaxed),
        0,
        "the forged command reached a member"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_peer_mesh_over_mutual_tls_lets_only_members_speak_each_for_itself() {
    secure_swarm_keeps_the_guarantees_and_nobody_speaks_for_another(false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn behind_a_router_over_mutual_tls_only_members_speak_each_for_itself() {
    secure_swarm_keeps_the_guarantees_and_nobody_speaks_for_another(true).await;
}

/// Settings this build cannot enforce are refused at start-up, naming them, exit 2.
#[test]
fn unenforceable_security_settings_exit_2_naming_the_field() {
    let dir = std::env::temp_dir().join(homeward_tests::unique("pki"));
    let pki = Pki::new(&dir, &["agent.r1", "station.dock"]);
    let tls = pki.sets("agent.r1").remove(0);
    let cases: Vec<(std::path::PathBuf, Vec<String>, &str)> = vec![
        (
            homeward_tests::agent_bin(),
            vec![
                "--zenoh-cfg".into(),
                "transport/auth/usrpwd/user:\"robot\"".into(),
            ],
            "usrpwd",
        ),
        (
            homeward_tests::agent_bin(),
            vec!["--listen".into(), "quic/127.0.0.1:0".into()],
            "zenoh.tls",
        ),
        (
            homeward_tests::agent_bin(),
            vec![
                "--listen".into(),
                "tls/127.0.0.1:0".into(),
                "--set".into(),
                tls.clone(),
            ],
            "#2557",
        ),
        (
            homeward_tests::agent_bin(),
            vec![
                "--listen".into(),
                "tcp/127.0.0.1:0".into(),
                "--set".into(),
                tls.clone(),
            ],
            "zenoh.listen",
        ),
        (
            homeward_tests::agent_bin(),
            vec!["--listen".into(), "udp/127.0.0.1:0".into()],
            "zenoh.listen",
        ),
        (
            homeward_tests::station_bin(),
            vec![
                "run".into(),
                "--set".into(),
                "access.robots=[\"r1\"]".into(),
            ],
            "access",
        ),
        (
            homeward_tests::station_bin(),
            vec![
                "run".into(),
                "--set".into(),
                "zenoh.tls={ ca = \"/nonexistent/ca.pem\", cert = \"c\", key = \"k\" }".into(),
            ],
            "zenoh.tls.ca",
        ),
    ];
    for (bin, args, needle) in cases {
        let out = Command::new(&bin).args(&args).output().expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?} should name {needle}: {err}");
    }
}
