//! `io-latency-bench`: the agent's telemetry → command latency next to a bare Zenoh round trip
//! between two processes on the same machine, in the same run.
//!
//! ```text
//! cargo run --release -p homeward-tests --bin io-latency-bench -- [--n 2000] [--interval-us 2000]
//! ```
//!
//! The parent starts a real `homeward-agent` (robot I/O, speed-up 1) and itself as an `--echo`
//! child, each listening on its own loopback port, and joins both as a peer (multicast off).
//! It then alternates, every `interval-us`:
//! * **bare**: an 8-byte `put` on `bench/<run>/ping`, which the echo child puts back on
//!   `bench/<run>/pong` (both express): one round trip between two processes;
//! * **agent**: a nominal and a telemetry sample on `robot/b1/{nominal,telemetry}`, and the wait
//!   for the command whose `telemetry_stamp` is that sample's: decode, input checks, the FW1 step
//!   with the energy row binding (a QP solve), encode, publish — also a round trip.
//!
//! Latency is the parent's monotonic time from the put to the reply. It prints median and p99
//! of both paths and their ratio.

use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use homeward_common::ids::{FleetId, RobotId};
use homeward_common::keys;
use homeward_common::wire::{self, Command, Nominal, Telemetry};
use homeward_tests::bench::{self, summary};
use homeward_tests::free_port;
use homeward_transport::clock::wall_unix_now;
use homeward_transport::session::{self, ZenohSettings};
use tokio::sync::mpsc;

struct Args {
    echo: bool,
    listen: Option<String>,
    n: usize,
    interval_us: u64,
    run: String,
    agent_bin: Option<PathBuf>,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut a = Args {
        echo: false,
        listen: None,
        n: 2000,
        interval_us: 2000,
        run: format!("b{}", std::process::id()),
        agent_bin: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = || it.next().ok_or_else(|| anyhow!("{arg} needs a value"));
        match arg.as_str() {
            "--echo" => a.echo = true,
            "--listen" => a.listen = Some(value()?),
            "--n" => a.n = value()?.parse().context("--n")?,
            "--interval-us" => a.interval_us = value()?.parse().context("--interval-us")?,
            "--run" => a.run = value()?,
            "--agent-bin" => a.agent_bin = Some(PathBuf::from(value()?)),
            "-h" | "--help" => {
                println!("io-latency-bench [--n 2000] [--interval-us 2000] [--agent-bin PATH]");
                std::process::exit(0);
            }
            other => bail!("unknown argument `{other}`"),
        }
    }
    Ok(a)
}

/// The echo child: every ping back as a pong.
async fn echo(a: &Args) -> anyhow::Result<()> {
    let listen = a
        .listen
        .clone()
        .ok_or_else(|| anyhow!("--echo needs --listen"))?;
    let s = session::open(&ZenohSettings {
        listen: vec![listen],
        ..ZenohSettings::default()
    })
    .await?;
    let pong = s
        .declare_publisher(format!("bench/{}/pong", a.run))
        .express(true)
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let ping = s
        .declare_subscriber(format!("bench/{}/ping", a.run))
        .await
        .map_err(anyhow::Error::from_boxed)?;
    println!("ready");
    while let Ok(smp) = ping.recv_async().await {
        let b = smp.payload().to_bytes().into_owned();
        if b == b"done" {
            break;
        }
        pong.put(b).await.map_err(anyhow::Error::from_boxed)?;
    }
    Ok(())
}

/// `homeward-agent` next to this executable (`target/<profile>/`), unless given.
fn agent_bin(a: &Args) -> anyhow::Result<PathBuf> {
    if let Some(p) = &a.agent_bin {
        return Ok(p.clone());
    }
    let exe = std::env::current_exe()?;
    let dir = exe.parent().ok_or_else(|| anyhow!("no parent directory"))?;
    let bin = dir.join("homeward-agent");
    if !bin.is_file() {
        bail!(
            "{} not found: build it (`cargo build --release -p homeward-agent`) or pass --agent-bin",
            bin.display()
        );
    }
    Ok(bin)
}

/// A telemetry sample where the energy row binds against a nominal pulling away (a QP solve
/// per step); the position moves a little so that no sample looks frozen.
fn sample(stamp: f64, k: usize) -> Telemetry {
    // V = V_m (the floor of a one-robot fleet, 7.201 V) + Γ(2 m) + 1 mV.
    Telemetry {
        stamp,
        position: [2.0 + 1e-6 * k as f64, 0.0],
        heading: None,
        voltage: Some(7.201 + 0.02405 + 0.001),
        energy: None,
        power: None,
    }
}

async fn parent(a: &Args) -> anyhow::Result<()> {
    let (agent_port, echo_port) = (free_port(), free_port());
    let epoch = wall_unix_now().floor();
    let fleet = FleetId::new(a.run.clone())?;
    let robot = RobotId::new("b1")?;
    let mut agent = tokio::process::Command::new(agent_bin(a)?)
        .args([
            "--fleet",
            fleet.as_str(),
            "--robot",
            "b1",
            "--epoch",
            &epoch.to_string(),
        ])
        .args(["--listen", &format!("tcp/127.0.0.1:{agent_port}")])
        .args([
            "--set",
            "control.telemetry_timeout_s=5",
            "--set",
            "status.rate_hz=0.2",
        ])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .context("starting homeward-agent")?;
    let mut child = tokio::process::Command::new(std::env::current_exe()?)
        .args([
            "--echo",
            "--run",
            &a.run,
            "--listen",
            &format!("tcp/127.0.0.1:{echo_port}"),
        ])
        .stdout(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .context("starting the echo child")?;
    let mut lines = tokio::io::AsyncBufReadExt::lines(tokio::io::BufReader::new(
        child.stdout.take().ok_or_else(|| anyhow!("no stdout"))?,
    ));
    tokio::time::timeout(Duration::from_secs(30), lines.next_line())
        .await
        .context("echo ready")??;
    let s = session::open(&ZenohSettings {
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: vec![
            format!("tcp/127.0.0.1:{agent_port}"),
            format!("tcp/127.0.0.1:{echo_port}"),
        ],
        ..ZenohSettings::default()
    })
    .await?;
    let ping = s
        .declare_publisher(format!("bench/{}/ping", a.run))
        .express(true)
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let telemetry = s
        .declare_publisher(keys::telemetry(&fleet, &robot))
        .express(true)
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let nominal = s
        .declare_publisher(keys::nominal(&fleet, &robot))
        .express(true)
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let (tx_pong, mut rx_pong) = mpsc::unbounded_channel();
    let _pong = s
        .declare_subscriber(format!("bench/{}/pong", a.run))
        .callback(move |_| {
            let _ = tx_pong.send(Instant::now());
        })
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let (tx_cmd, mut rx_cmd) = mpsc::unbounded_channel();
    let _commands = s
        .declare_subscriber(keys::command(&fleet, &robot))
        .callback(move |smp| {
            if let Ok(c) = wire::decode_json::<Command>(&smp.payload().to_bytes()) {
                let _ = tx_cmd.send((Instant::now(), c));
            }
        })
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let end = Instant::now() + Duration::from_secs(30);
    for p in [&ping, &telemetry, &nominal] {
        while !p.matching_status().await.is_ok_and(|m| m.matching()) {
            if Instant::now() > end {
                bail!("the agent or the echo child never matched");
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    let wait = Duration::from_secs(2);
    let (mut bare, mut io, mut filtered) = (Vec::new(), Vec::new(), 0usize);
    let mut tick = tokio::time::interval(Duration::from_micros(a.interval_us / 2));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    for k in 0..a.n + 20 {
        tick.tick().await;
        let t0 = Instant::now();
        ping.put(vec![0u8; 8])
            .await
            .map_err(anyhow::Error::from_boxed)?;
        let back = tokio::time::timeout(wait, rx_pong.recv())
            .await
            .context("pong")?;
        let rtt = back.ok_or_else(|| anyhow!("pong channel closed"))? - t0;
        tick.tick().await;
        let stamp = wall_unix_now() - epoch;
        let n = wire::encode_json(&Nominal {
            stamp,
            u: [0.3, 0.0],
        })?;
        let t = wire::encode_json(&sample(stamp, k))?;
        let t1 = Instant::now();
        nominal.put(n).await.map_err(anyhow::Error::from_boxed)?;
        telemetry.put(t).await.map_err(anyhow::Error::from_boxed)?;
        let (at, c) = loop {
            let (at, c) = tokio::time::timeout(wait, rx_cmd.recv())
                .await
                .context("no command answered the sample")?
                .ok_or_else(|| anyhow!("command channel closed"))?;
            if c.telemetry_stamp == Some(stamp) {
                break (at, c);
            }
        };
        // The first few pairs warm both paths up.
        if k >= 20 {
            bare.push(rtt.as_secs_f64() * 1e6);
            io.push((at - t1).as_secs_f64() * 1e6);
            filtered += usize::from(c.mode == wire::CommandMode::Filtered);
        }
    }
    ping.put(b"done".to_vec())
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let _ = tokio::time::timeout(Duration::from_secs(5), child.wait()).await;
    let _ = agent.start_kill();
    let _ = agent.wait().await;
    s.close().await.map_err(anyhow::Error::from_boxed)?;

    let (nb, b50, b99, _) = summary(bare);
    let (ni, i50, i99, _) = summary(io);
    println!(
        "io-latency-bench: {} pairs, one every {} µs, three processes, TCP loopback, express",
        a.n, a.interval_us
    );
    println!("{:<44} {:>6} {:>9} {:>9}", "path", "n", "p50 µs", "p99 µs");
    println!(
        "{:<44} {nb:>6} {b50:>9.1} {b99:>9.1}",
        "bare round trip (put -> echo -> put)"
    );
    println!(
        "{:<44} {ni:>6} {i50:>9.1} {i99:>9.1}",
        "telemetry -> agent step -> command"
    );
    println!(
        "ratio agent/bare: p50 {:.2}x, p99 {:.2}x ({filtered} of {ni} commands filtered by a QP)",
        i50 / b50,
        i99 / b99
    );
    Ok(())
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> std::process::ExitCode {
    bench::run("io-latency-bench", parse_args(), |a: Args| async move {
        if a.echo {
            echo(&a).await
        } else {
            parent(&a).await
        }
    })
    .await
}
