//! The operators' dashboard in a real headless Chromium, with a real station, three agents and
//! their simulated robots on loopback: the page lists every robot with the station's and the
//! agents' figures, shows a real arrival on the charger timeline after it happens, answers a
//! what-if with the capacity queryable's numbers, and turns a SIGKILLed agent stale. The same
//! run is recorded to MCAP and read back with the third-party Python `mcap` reader.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use homeward_station::dashboard::feed::SnapshotMessage;
use homeward_station::service::status::{CapacityReply, StationStatus};
use homeward_tests::browser::{Browser, PageRow, PageRows};
use homeward_tests::station::{ScratchDir, StationSpec};
use homeward_tests::swarm::{exclusive, Recorder, Swarm, SwarmSpec};
use homeward_tests::{free_port, wait_until, Observer};
use serde::Deserialize;

const SPEC: SwarmSpec = SwarmSpec::THREE_ROBOTS_X40;
/// Wall time for anything the page must show (a frame comes 4 times a second).
const SHOWN: Duration = Duration::from_secs(30);

/// Polls the page until `cond` holds on its rows; returns them.
async fn rows_until(
    browser: &mut Browser,
    what: &str,
    cond: impl Fn(&PageRows) -> bool,
) -> PageRows {
    let end = std::time::Instant::now() + SHOWN;
    loop {
        let rows = browser.rows().await;
        if cond(&rows) {
            return rows;
        }
        assert!(
            std::time::Instant::now() < end,
            "the page never showed {what}: {rows:#?}"
        );
        browser.wait_frames(1).await;
    }
}

fn row<'a>(rows: &'a PageRows, robot: &str) -> &'a PageRow {
    rows.row(robot)
        .unwrap_or_else(|| panic!("no row for {robot}: {rows:#?}"))
}

/// The page's figures from the station are those of one station status exactly (the frame's
/// stamp names it); those from the agents are their last status or the one before.
async fn figures_match(browser: &mut Browser, swarm: &Swarm, observer: &Observer) {
    let feed = observer.station_feed(&swarm.fleet, "dock", 64).await;
    let mut statuses: Vec<StationStatus> = Vec::new();
    let end = std::time::Instant::now() + SHOWN;
    loop {
        let before: Vec<_> = swarm
            .robot_ids()
            .iter()
            .map(|r| observer.status(r))
            .collect();
        let page = browser.rows().await;
        let after: Vec<_> = swarm
            .robot_ids()
            .iter()
            .map(|r| observer.status(r))
            .collect();
        statuses.extend(feed.drain());
        let now = page.now;
        if let Some(st) = statuses.iter().find(|s| Some(s.stamp) == now) {
            for (k, robot) in swarm.robot_ids().iter().enumerate() {
                let shown = row(&page, robot);
                let seen = st
                    .robots
                    .iter()
                    .find(|r| r.robot == *robot)
                    .expect("the station knows the robot");
                for (field, value) in [
                    ("voltage", seen.voltage),
                    ("v_m", seen.v_m),
                    ("t_a", seen.t_a),
                ] {
                    assert_eq!(shown.number(field), value, "{robot} {field}");
                }
                let phase = serde_json::to_value(seen.phase).expect("a phase");
                assert_eq!(shown.text("phase"), phase.as_str(), "{robot} phase");
                let lb = seen.discharge.expect("a discharge").lower_bound();
                let margin = shown.number("margin").expect("margin");
                assert!((margin - (seen.voltage.expect("V") - lb)).abs() < 1e-12);
                let peers = shown.number("peers").map(|p| p as usize);
                let agent = [&before[k], &after[k]];
                assert!(
                    agent
                        .iter()
                        .copied()
                        .flatten()
                        .any(|a| Some(a.peers.in_view) == peers),
                    "{robot}: page peers {peers:?}, agent {:?}",
                    agent
                        .iter()
                        .copied()
                        .flatten()
                        .map(|a| a.peers.in_view)
                        .collect::<Vec<_>>()
                );
            }
            return;
        }
        assert!(
            std::time::Instant::now() < end,
            "no station status with the page's stamp {now:?}"
        );
        browser.wait_frames(1).await;
    }
}

/// The arrival the station logged first appears on the page's timeline at its time.
async fn arrival_on_timeline(browser: &mut Browser, swarm: &Swarm) {
    let (robot, t) = wait_until(Duration::from_secs(90), "a logged arrival", || {
        swarm
            .log_records()
            .iter()
            .find(|r| r.event.kind() == "arrival")
            .map(|r| (r.event.robot().to_owned(), r.event.t()))
    })
    .await;
    let end = std::time::Instant::now() + SHOWN;
    loop {
        let tl = browser.timeline().await;
        let shown = tl
            .intervals
            .iter()
            .any(|i| i.robot == robot && i.start == t);
        if shown {
            assert_eq!(
                tl.plotted.len(),
                SPEC.robots,
                "every robot's voltage is plotted: {tl:?}"
            );
            return;
        }
        assert!(
            std::time::Instant::now() < end,
            "the arrival of {robot} at {t} never showed on the timeline: {tl:#?}"
        );
        browser.wait_frames(1).await;
    }
}

/// The what-if form returns the capacity queryable's own numbers, and shows a refusal.
async fn what_if_matches_the_queryable(browser: &mut Browser, swarm: &Swarm, recorder: &Recorder) {
    let shown = browser.what_if(Some("5"), Some("150"), Some("30")).await;
    assert_eq!(shown.state, "answered", "{shown:?}");
    let key = format!(
        "homeward/@v1/{}/station/dock/capacity?robots=5;delta_t=150.0;t_ch=30.0",
        swarm.fleet
    );
    let replies = recorder.session.get(key.as_str()).await.expect("query");
    let reply = replies.recv_async().await.expect("a reply");
    let sample = reply.result().expect("an answer");
    let answer: CapacityReply =
        serde_json::from_slice(&sample.payload().to_bytes()).expect("a capacity reply");
    let report = &answer.report;
    assert_eq!(shown.number("delta_t_cr"), Some(report.delta_t_cr));
    assert_eq!(shown.number("max_robots"), report.max_robots.map(f64::from));
    assert_eq!(shown.number("v_m_bar"), answer.v_m_bar);
    assert_eq!(
        shown.fields.get("feasible"),
        Some(&report.feasible.to_string())
    );
    assert_eq!(report.robots, 5);

    let refused = browser.what_if(Some("0"), None, None).await;
    assert_eq!(refused.state, "error", "{refused:?}");
    assert!(
        refused
            .fields
            .get("problems")
            .is_some_and(|p| p.contains("robots")),
        "{refused:?}"
    );
}

/// What the Python `mcap` package read from a recording.
#[derive(Debug, Deserialize)]
struct McapRead {
    topics: BTreeMap<String, TopicRead>,
    /// The message count of the file's summary section.
    summary_count: Option<u64>,
}

/// One topic of a recording.
#[derive(Debug, Deserialize)]
struct TopicRead {
    /// Messages, every one of them parsed as JSON.
    count: u64,
    schema: String,
    schema_encoding: String,
    encoding: String,
}

/// Reads the recording with the Python `mcap` package: per topic, its schema encoding and
/// name, message encoding, and how many messages parse as JSON.
fn read_back(path: &Path) -> McapRead {
    const SCRIPT: &str = r#"
import json, sys
from mcap.reader import make_reader
topics = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        json.loads(message.data)
        t = topics.setdefault(channel.topic, {"count": 0, "schema": schema.name,
            "schema_encoding": schema.encoding, "encoding": channel.message_encoding})
        t["count"] += 1
    summary = reader.get_summary()
    stats = summary.statistics.message_count if summary and summary.statistics else None
print(json.dumps({"topics": topics, "summary_count": stats}))
"#;
    let out = std::process::Command::new("python3")
        .args(["-c", SCRIPT])
        .arg(path)
        .output()
        .expect("python3 (the recording test reads MCAP with the `mcap` package)");
    assert!(
        out.status.success(),
        "the Python mcap reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("reader output")
}

fn check_recording(swarm: &mut Swarm, mcap: &Path) {
    let station = swarm.station.as_mut().expect("station");
    station.signal("TERM");
    let exit = station.wait_timeout(Duration::from_secs(20));
    assert!(exit.is_some_and(|s| s.success()), "station exit {exit:?}");
    let log = station.log();
    let closed = log
        .lines()
        .find(|l| l.contains("recording closed"))
        .unwrap_or_else(|| panic!("no `recording closed` line:\n{log}"));
    let written: u64 = closed
        .split_whitespace()
        .find_map(|w| w.strip_prefix("messages="))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no message count in `{closed}`"));

    let read = read_back(mcap);
    let topics = &read.topics;
    let count = |t: &str| topics.get(t).map_or(0, |v| v.count);
    let total: u64 = topics.values().map(|v| v.count).sum();
    assert_eq!(
        total, written,
        "the reader found every message the station wrote"
    );
    assert_eq!(read.summary_count, Some(written));
    assert_eq!(
        count("/station/dock/events"),
        swarm.log_records().len() as u64,
        "every durable event is recorded"
    );
    assert!(count("/station/dock/status") >= 20, "{topics:?}");
    for r in swarm.robot_ids() {
        assert!(
            count(&format!("/agent/{r}/estimate")) >= 20,
            "{r}: {topics:?}"
        );
        assert!(count(&format!("/agent/{r}/status")) >= 3, "{r}: {topics:?}");
    }
    for (topic, t) in topics {
        assert_eq!(t.encoding, "json", "{topic}");
        assert_eq!(t.schema_encoding, "jsonschema", "{topic}");
        assert!(t.schema.starts_with("homeward."), "{topic}: {}", t.schema);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_shows_the_fleet_live_in_a_real_browser_and_the_run_is_recorded() {
    let _one = exclusive().await;
    let mut swarm = Swarm::new(SPEC);
    let http = format!("127.0.0.1:{}", free_port());
    let mcap = swarm.dir().join("run.mcap");
    swarm.station_extra = vec![
        "--http".into(),
        http.clone(),
        "--record".into(),
        mcap.display().to_string(),
    ];
    swarm.start_all();
    let recorder = Recorder::connect(&swarm).await;
    let observer = Observer::connect(&swarm.fleet, &swarm.seed()).await;
    let robots = swarm.robot_ids();
    wait_until(SHOWN, "the dashboard listening", || {
        std::net::TcpStream::connect(&http).ok()
    })
    .await;

    let mut browser = Browser::launch().await;
    browser.open(&format!("http://{http}/")).await;
    rows_until(
        &mut browser,
        "a row per robot with its agent's figures",
        |p| {
            robots.iter().all(|r| {
                p.row(r)
                    .is_some_and(|x| !x.stale && x.number("peers").is_some())
            })
        },
    )
    .await;
    figures_match(&mut browser, &swarm, &observer).await;
    arrival_on_timeline(&mut browser, &swarm).await;
    what_if_matches_the_queryable(&mut browser, &swarm, &recorder).await;

    // A tablet held upright: one column, nothing wider than the screen (the table scrolls in
    // its own box); then back to a laptop's width.
    let tablet = browser.viewport(600, 1000).await;
    assert_eq!(tablet.columns, 1, "{tablet:?}");
    assert!(tablet.overflow <= 0.0, "{tablet:?}");
    let laptop = browser.viewport(1280, 1000).await;
    assert!(laptop.columns >= 2, "{laptop:?}");
    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard.png");
    browser.screenshot(&shot).await;
    let png = std::fs::read(&shot).expect("screenshot");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 20_000,
        "{} bytes",
        png.len()
    );
    eprintln!("dashboard screenshot: {}", shot.display());

    swarm.kill_agent("r3");
    let page = rows_until(&mut browser, "r3 stale after its agent was killed", |p| {
        p.row("r3").is_some_and(|x| x.stale)
    })
    .await;
    for r in ["r1", "r2"] {
        assert!(!row(&page, r).stale, "{r} is alive: {page:#?}");
    }
    assert!(
        row(&page, "r3")
            .text("alarms")
            .is_some_and(|a| a.contains("stale")),
        "{page:#?}"
    );
    // The one error the page may log is the 400 of the what-if refused on purpose.
    let errors = browser.errors().await;
    let unexpected: Vec<_> = errors
        .iter()
        .filter(|e| !(e.url.contains("/api/capacity?robots=0") && e.text.contains("400")))
        .collect();
    assert!(
        unexpected.is_empty(),
        "the page logged errors: {unexpected:?}"
    );
    drop(browser);

    check_recording(&mut swarm, &mcap);
}

/// One raw HTTP/1.1 exchange; the status code and the body read so far (a stream is cut after
/// its headers and first bytes).
fn http(addr: &str, request: &str) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    write!(s, "{request}").expect("write");
    let mut buf = vec![0u8; 64 * 1024];
    let mut got = Vec::new();
    while let Ok(n) = s.read(&mut buf) {
        if n == 0 {
            break;
        }
        got.extend_from_slice(&buf[..n]);
        if String::from_utf8_lossy(&got).contains("text/event-stream") {
            break;
        }
    }
    let text = String::from_utf8_lossy(&got).into_owned();
    let code = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no status line in {text:?}"));
    (code, text)
}

fn get(addr: &str, path: &str, header: &str) -> (u16, String) {
    http(
        addr,
        &format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\n{header}Connection: close\r\n\r\n"),
    )
}

/// With a token, nothing is served without it; only GETs are routed; what-if fields that are
/// not numbers never reach the queryable; a second stream past `max_clients` is refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_serves_only_token_holders_and_only_reads() {
    const TOKEN: &str = "a-fleet-token-of-32-characters-x";
    let dir = ScratchDir::new("dashboard-token");
    let addr = format!("127.0.0.1:{}", free_port());
    let token_set = format!("dashboard.token=\"{TOKEN}\"");
    let extra = [
        "--http",
        addr.as_str(),
        "--set",
        token_set.as_str(),
        "--set",
        "dashboard.max_clients=1",
    ];
    let spec = StationSpec {
        fleet: "dash",
        station: "dock",
        dir: dir.path(),
        radius: 0.3,
        delta_t: 100.0,
        t_ch: 25.0,
        extra: &extra,
    };
    let mut station = spec.spawn(None, 1);
    wait_until(SHOWN, "the dashboard listening", || {
        std::net::TcpStream::connect(&addr).ok()
    })
    .await;
    let bearer = format!("Authorization: Bearer {TOKEN}\r\n");
    assert_eq!(get(&addr, "/", "").0, 401);
    assert_eq!(
        get(
            &addr,
            "/api/snapshot",
            "Authorization: Bearer wrong-token-of-the-same-size\r\n"
        )
        .0,
        401
    );
    assert_eq!(get(&addr, &format!("/?token={TOKEN}x"), "").0, 401);
    let (code, page) = get(&addr, &format!("/?token={TOKEN}"), "");
    assert_eq!(code, 200);
    assert!(
        page.contains("content-security-policy: default-src 'self'"),
        "{page}"
    );
    let (code, snap) = get(&addr, "/api/snapshot", &bearer);
    assert_eq!(code, 200, "{snap}");
    let body = snap.split_once("\r\n\r\n").map_or("", |(_, b)| b);
    let v: SnapshotMessage = serde_json::from_str(body).expect("a snapshot");
    assert_eq!(v.frame.dashboard.unauthorised, 3);
    let (code, text) = get(&addr, "/api/status", &bearer);
    assert_eq!(code, 200, "{text}");
    assert!(
        text.contains("\"agents\":{}"),
        "no agent in this fleet: {text}"
    );

    let post = format!("POST /api/capacity HTTP/1.1\r\nHost: {addr}\r\n{bearer}Content-Length: 0\r\nConnection: close\r\n\r\n");
    assert_eq!(http(&addr, &post).0, 405, "the page only reads");
    for bad in ["robots=8;v0=3", "robots=abc", "delta_t=-5", "t_ch=inf"] {
        let (code, text) = get(&addr, &format!("/api/capacity?{bad}"), &bearer);
        assert_eq!(code, 400, "{bad}: {text}");
    }
    // No robot seen and no configured battery: the queryable's own refusal comes back.
    let (code, text) = get(&addr, "/api/capacity?robots=3", &bearer);
    assert_eq!(code, 400, "{text}");
    assert!(text.contains("error"), "{text}");

    // One stream at a time: the first is served, the second refused while the first is open.
    let first = std::net::TcpStream::connect(&addr).expect("connect");
    {
        use std::io::{Read, Write};
        let mut first = &first;
        write!(
            first,
            "GET /api/stream HTTP/1.1\r\nHost: {addr}\r\n{bearer}\r\n"
        )
        .expect("write");
        let mut head = [0u8; 512];
        first
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        let n = first.read(&mut head).expect("stream headers");
        let head = String::from_utf8_lossy(&head[..n]);
        assert!(
            head.starts_with("HTTP/1.1 200") && head.contains("text/event-stream"),
            "{head}"
        );
    }
    assert_eq!(get(&addr, "/api/stream", &bearer).0, 503);
    drop(first);
    station.proc.signal("TERM");
    let exit = station.proc.wait_timeout(Duration::from_secs(20));
    assert!(
        exit.is_some_and(|s| s.success()),
        "station exit {exit:?}: {}",
        station.proc.log_tail(20)
    );
}
