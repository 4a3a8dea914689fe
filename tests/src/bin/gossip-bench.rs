//! `gossip-bench`: estimate publish → peer receive latency next to a bare Zenoh put →
//! subscriber, between two processes, in the same run.
//!
//! ```text
//! cargo run --release -p homeward-tests --bin gossip-bench -- [--n 2000] [--interval-us 2000] [--transport both|tcp|quic]
//! ```
//!
//! The parent spawns itself as the `--sink` child and connects to it over loopback (peer
//! mode, multicast off): plain TCP, mutual TLS over QUIC (certificates of a fresh fleet CA made
//! by `deploy/pki/make-certs.sh`, both ends presenting one), or — the default — both, one
//! after the other in the same run, so the cost of security is a ratio of two measurements
//! taken together. On each link it alternates, every `interval-us`:
//! * **bare**: `put` of 8 bytes (the wall-clock send time in ns) on `bench/<run>/bare`;
//! * **estimate**: a full Homeward estimate — the agent's publisher settings (express,
//!   `CongestionControl::Drop`), `wire::encode_into`, stamped on the fleet clock (speedup 1,
//!   epoch 0: Unix seconds) — on the fleet's `agent/<robot>/estimate` key.
//!
//! The sink receives both like the agent does (RingChannel handler, `recv_async` in a tokio
//! task); for estimates it also runs the agent's acceptance path (`PeerTable::offer_bytes`:
//! strict decode, validation, ordering). Latency = receive wall time − send wall time, both
//! processes reading the same system clock. It prints median and p99 of both paths and their
//! ratio.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use homeward_common::battery::TABLE_5_1;
use homeward_common::ids::{FleetId, RobotId};
use homeward_common::keys;
use homeward_common::peers::{PeerTable, PeerTableConfig};
use homeward_common::wire::{self, Estimate, Phase};
use homeward_tests::bench::{self, summary};
use homeward_tests::pki::Pki;
use homeward_transport::clock::wall_unix_now;
use homeward_transport::session::{self, ZenohSettings};
use tokio::io::AsyncBufReadExt;
use zenoh::handlers::RingChannel;
use zenoh::qos::CongestionControl;

struct Args {
    sink: bool,
    listen: Option<String>,
    n: usize,
    interval_us: u64,
    run: String,
    /// The certificates' folder: mutual TLS (the sink's `--tls`).
    tls: Option<PathBuf>,
    /// What the parent measures: `tcp`, `quic` or `both`.
    transport: String,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut a = Args {
        sink: false,
        listen: None,
        n: 2000,
        interval_us: 2000,
        run: format!("b{}", std::process::id()),
        tls: None,
        transport: "both".to_owned(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = || it.next().ok_or_else(|| anyhow!("{arg} needs a value"));
        match arg.as_str() {
            "--sink" => a.sink = true,
            "--listen" => a.listen = Some(value()?),
            "--n" => a.n = value()?.parse().context("--n")?,
            "--interval-us" => a.interval_us = value()?.parse().context("--interval-us")?,
            "--run" => a.run = value()?,
            "--tls" => a.tls = Some(PathBuf::from(value()?)),
            "--transport" => {
                a.transport = value()?;
                if !["tcp", "quic", "both"].contains(&a.transport.as_str()) {
                    bail!("--transport is tcp, quic or both, not `{}`", a.transport);
                }
            }
            "-h" | "--help" => {
                println!(
                    "gossip-bench [--n 2000] [--interval-us 2000] [--transport both|tcp|quic]"
                );
                std::process::exit(0);
            }
            other => bail!("unknown argument `{other}`"),
        }
    }
    Ok(a)
}

fn now_ns() -> u64 {
    (wall_unix_now() * 1e9) as u64
}

fn stats(v: Vec<f64>) -> serde_json::Value {
    let (n, p50, p99, max) = summary(v);
    serde_json::json!({"n": n, "p50_us": p50, "p99_us": p99, "max_us": max})
}

fn fleet() -> anyhow::Result<(FleetId, RobotId)> {
    Ok((FleetId::new("bench")?, RobotId::new("sender")?))
}

async fn sink(a: &Args) -> anyhow::Result<()> {
    let listen = a
        .listen
        .clone()
        .ok_or_else(|| anyhow!("--sink needs --listen"))?;
    let s = session::open(&ZenohSettings {
        listen: vec![listen],
        tls: a.tls.clone().map(|dir| Pki { dir }.tls("agent.sink")),
        ..ZenohSettings::default()
    })
    .await?;
    let (fleet, _) = fleet()?;
    let bare = s
        .declare_subscriber(format!("bench/{}/bare", a.run))
        .with(RingChannel::new(1024))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let est = s
        .declare_subscriber(keys::estimates_all(&fleet))
        .with(RingChannel::new(1024))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let done = s
        .declare_subscriber(format!("bench/{}/done", a.run))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    println!("ready");
    let mut table = PeerTable::new(
        RobotId::new("sink")?,
        1,
        PeerTableConfig {
            max_age: 10.0,
            max_future: 1.0,
            require_liveliness: false,
            members: None,
            // The bench sends thousands of estimates in seconds of fleet time.
            max_seq_rate: 1e6,
            ..PeerTableConfig::default()
        },
    );
    let (mut lb, mut le, mut rejected) = (Vec::new(), Vec::new(), 0u64);
    loop {
        tokio::select! {
            r = bare.recv_async() => {
                let smp = r.map_err(|e| anyhow!("{e}"))?;
                let t = now_ns();
                let b = smp.payload().to_bytes();
                if let Ok(sent) = <[u8; 8]>::try_from(&b[..]) {
                    lb.push((t.saturating_sub(u64::from_le_bytes(sent))) as f64 / 1e3);
                }
            }
            r = est.recv_async() => {
                let smp = r.map_err(|e| anyhow!("{e}"))?;
                let Some(robot) = keys::parse_robot_from_estimate_key(&fleet, smp.key_expr().as_str()) else { continue };
                let now = wall_unix_now();
                match table.offer_bytes(&robot, &smp.payload().to_bytes(), now) {
                    Ok(_) => {
                        let stamp = table.get(&robot).map_or(now, |e| e.estimate.stamp);
                        le.push((wall_unix_now() - stamp) * 1e6);
                    }
                    Err(_) => rejected += 1,
                }
            }
            _ = done.recv_async() => break,
        }
    }
    println!(
        "{}",
        serde_json::json!({"bare": stats(lb), "estimate": stats(le), "rejected": rejected})
    );
    s.close().await.map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// One measurement over plain TCP (`pki` none) or mutual TLS over QUIC: the sink's figures.
async fn measure(a: &Args, pki: Option<&Pki>) -> anyhow::Result<serde_json::Value> {
    let port = homeward_tests::free_port();
    let scheme = if pki.is_some() { "quic" } else { "tcp" };
    let endpoint = format!("{scheme}/127.0.0.1:{port}");
    let mut args = vec!["--sink", "--listen", &endpoint, "--run", &a.run];
    let dir = pki.map(|p| p.dir.display().to_string());
    if let Some(d) = &dir {
        args.extend(["--tls", d]);
    }
    let mut child = tokio::process::Command::new(std::env::current_exe()?)
        .args(&args)
        .stdout(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .context("spawning the sink")?;
    let stdout = child.stdout.take().ok_or_else(|| anyhow!("no stdout"))?;
    let mut lines = tokio::io::BufReader::new(stdout).lines();
    let ready = tokio::time::timeout(Duration::from_secs(30), lines.next_line())
        .await
        .context("sink start")??;
    if ready.as_deref() != Some("ready") {
        bail!("sink said {ready:?}");
    }
    let s = session::open(&ZenohSettings {
        listen: vec![format!("{scheme}/127.0.0.1:0")],
        connect: vec![endpoint],
        tls: pki.map(|p| p.tls("agent.sender")),
        ..ZenohSettings::default()
    })
    .await?;
    let (fleet, robot) = fleet()?;
    let bare = s
        .declare_publisher(format!("bench/{}/bare", a.run))
        .congestion_control(CongestionControl::Drop)
        .express(true)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let est = s
        .declare_publisher(keys::estimate(&fleet, &robot))
        .congestion_control(CongestionControl::Drop)
        .express(true)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let end = Instant::now() + Duration::from_secs(30);
    for p in [&bare, &est] {
        while !p
            .matching_status()
            .await
            .map(|m| m.matching())
            .unwrap_or(false)
        {
            if Instant::now() > end {
                bail!("the sink never matched");
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    let mut e = Estimate {
        robot,
        seq: 0,
        incarnation: 1,
        stamp: 0.0,
        position: [1.0, 2.0],
        voltage: 7.9,
        v_m: 7.4,
        // (5.20) of the voltage and V_m below: a self-consistent estimate, as agents send.
        t_a: TABLE_5_1.battery().arrival_time(7.9, 7.4),
        phase: Phase::Mission,
        discharge: TABLE_5_1.into(),
    };
    let mut buf = Vec::with_capacity(128);
    let half = Duration::from_micros(a.interval_us / 2);
    let mut tick = tokio::time::interval(half);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    for _ in 0..a.n {
        tick.tick().await;
        bare.put(now_ns().to_le_bytes().to_vec())
            .await
            .map_err(|e| anyhow!("{e}"))?;
        tick.tick().await;
        e.seq += 1;
        e.stamp = wall_unix_now();
        wire::encode_into(&e, &mut buf);
        est.put(buf.clone()).await.map_err(|e| anyhow!("{e}"))?;
    }
    tokio::time::sleep(Duration::from_millis(200)).await; // drain: load generator, not a sync
    s.put(format!("bench/{}/done", a.run), "done")
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let line = tokio::time::timeout(Duration::from_secs(30), lines.next_line())
        .await
        .context("sink result")??
        .ok_or_else(|| anyhow!("sink closed without a result"))?;
    let v: serde_json::Value = serde_json::from_str(&line)?;
    let _ = tokio::time::timeout(Duration::from_secs(5), child.wait()).await;
    s.close().await.map_err(|e| anyhow!("{e}"))?;
    Ok(v)
}

fn us(v: &serde_json::Value, path: &str, k: &str) -> f64 {
    v[path][k].as_f64().unwrap_or(f64::NAN)
}

async fn parent(a: &Args) -> anyhow::Result<()> {
    let pki_dir = std::env::temp_dir().join(format!("gossip-bench-pki-{}", a.run));
    // Both links: TCP, QUIC, QUIC, TCP, so that neither gains from going first (a warm cache,
    // a quieter machine); each ratio is of the means over its two runs.
    let order: &[&str] = match a.transport.as_str() {
        "tcp" => &["tcp"],
        "quic" => &["quic"],
        _ => &["tcp", "quic", "quic", "tcp"],
    };
    let pki = order
        .contains(&"quic")
        .then(|| Pki::new(&pki_dir, &["agent.sink", "agent.sender"]));
    let mut runs: Vec<(&str, serde_json::Value)> = Vec::new();
    for link in order {
        let v = measure(a, pki.as_ref().filter(|_| *link == "quic")).await;
        if v.is_err() {
            let _ = std::fs::remove_dir_all(&pki_dir);
        }
        runs.push((link, v?));
    }
    let _ = std::fs::remove_dir_all(&pki_dir);
    println!(
        "gossip-bench: {} pairs, one every {} µs, two processes, loopback, express",
        a.n, a.interval_us
    );
    println!(
        "{:<6} {:<34} {:>8} {:>10} {:>10}",
        "link", "path", "n", "p50 µs", "p99 µs"
    );
    for (link, v) in &runs {
        for (name, key) in [
            ("bare zenoh put -> subscriber", "bare"),
            ("estimate publish -> peer accept", "estimate"),
        ] {
            println!(
                "{:<6} {:<34} {:>8} {:>10.1} {:>10.1}",
                link,
                name,
                v[key]["n"].as_u64().unwrap_or(0),
                us(v, key, "p50_us"),
                us(v, key, "p99_us")
            );
        }
        println!(
            "{link:<6} ratio estimate/bare: p50 {:.2}x, p99 {:.2}x (rejected: {})",
            us(v, "estimate", "p50_us") / us(v, "bare", "p50_us"),
            us(v, "estimate", "p99_us") / us(v, "bare", "p99_us"),
            v["rejected"]
        );
    }
    let mean = |link: &str, path: &str, k: &str| {
        let v: Vec<f64> = runs
            .iter()
            .filter(|(l, _)| *l == link)
            .map(|(_, v)| us(v, path, k))
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    if order.len() > 1 {
        let ratio = |path: &str, k: &str| mean("quic", path, k) / mean("tcp", path, k);
        println!(
            "mutual TLS over QUIC / TCP (means of two runs each), estimate: p50 {:.2}x, p99 {:.2}x; bare put: p50 {:.2}x, p99 {:.2}x",
            ratio("estimate", "p50_us"),
            ratio("estimate", "p99_us"),
            ratio("bare", "p50_us"),
            ratio("bare", "p99_us"),
        );
    }
    Ok(())
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> std::process::ExitCode {
    bench::run("gossip-bench", parse_args(), |a: Args| async move {
        if a.sink {
            sink(&a).await
        } else {
            parent(&a).await
        }
    })
    .await
}
