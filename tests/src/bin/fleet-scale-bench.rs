//! `fleet-scale-bench`: a station, N agents and N simulated robots in real time (control 10 Hz,
//! gossip 5 Hz) over mutual TLS (QUIC links) with the access rules, for minutes, and what it
//! costs on this machine: missed control deadlines, peers in view, estimate age, CPU and memory per process,
//! and the guarantees measured from every estimate and telemetry sample.
//!
//! ```text
//! cargo run --release -p homeward-tests --bin fleet-scale-bench -- \
//!     [--robots 50] [--topology mesh|router] [--minutes 10] [--warmup-s 30] [--plain]
//! ```
//!
//! `--plain`: plain TCP without access rules (either topology), to tell what security costs.
//!
//! Topologies:
//! * `mesh`: the station and every agent are peers (each connects to the station, gossip
//!   completes the mesh) with the gossip autoconnect strategy `greater-zid` between peers,
//!   so only one side of each pair dials and a pair holds one link; each simulated robot is a
//!   client of its own agent, as a robot stack on the robot's computer would be.
//! * `router`: a `homeward-station router`, every other process its client.
//!
//! The fleet: Table 5.2's battery, `T_ch` 5 s (below `T_ch,cr` for 100 robots), `δ_t` 0.9
//! `δ_t,cr` (5.38) for N robots, so the schedule is feasible and every robot coordinates with
//! every other. The measurement window starts after the warm-up: counters are differences
//! over the window, CPU is the process's user + system time over the window's wall time (100 %
//! = one core), memory is the resident set at the end and its peak (`VmHWM`).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use homeward_agent::status::Status;
use homeward_common::battery::TABLE_5_1;
use homeward_common::capacity::ExponentialCapacity;
use homeward_common::keys;
use homeward_common::wire;
use homeward_tests::bench;
use homeward_tests::swarm::{Measured, Recorder, Swarm, SwarmSpec, V_LB};
use homeward_tests::Observer;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Topology {
    Mesh,
    Router,
}

struct Args {
    robots: usize,
    topology: Topology,
    minutes: f64,
    warmup_s: f64,
    /// Plain TCP without access rules (mesh only), to tell TLS costs from the rest.
    plain: bool,
    /// s: after the window, the station's dashboard measured this long closed, then open in
    /// a real browser (0: no dashboard).
    dashboard_s: f64,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut a = Args {
        robots: 50,
        topology: Topology::Mesh,
        minutes: 10.0,
        warmup_s: 30.0,
        dashboard_s: 0.0,
        plain: false,
    };
    let mut it = std::env::args().skip(1);
    let value = |flag: &str, it: &mut std::iter::Skip<std::env::Args>| {
        it.next().ok_or_else(|| anyhow!("{flag} needs a value"))
    };
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--robots" => a.robots = value("--robots", &mut it)?.parse().context("--robots")?,
            "--minutes" => a.minutes = value("--minutes", &mut it)?.parse().context("--minutes")?,
            "--warmup-s" => {
                a.warmup_s = value("--warmup-s", &mut it)?
                    .parse()
                    .context("--warmup-s")?;
            }
            "--topology" => {
                a.topology = match value("--topology", &mut it)?.as_str() {
                    "mesh" => Topology::Mesh,
                    "router" => Topology::Router,
                    other => bail!("--topology: `{other}` is neither `mesh` nor `router`"),
                }
            }
            "--plain" => a.plain = true,
            "--dashboard-s" => {
                a.dashboard_s = value("--dashboard-s", &mut it)?
                    .parse()
                    .context("--dashboard-s")?;
            }
            "-h" | "--help" => {
                println!(
                    "fleet-scale-bench [--robots 50] [--topology mesh|router] [--minutes 10] [--warmup-s 30] [--plain] [--dashboard-s 60]"
                );
                std::process::exit(0);
            }
            other => bail!("unknown argument `{other}`"),
        }
    }
    if !(2..=200).contains(&a.robots) {
        bail!("--robots must be 2..=200, not {}", a.robots);
    }
    if !(a.minutes > 0.0 && a.minutes.is_finite()) {
        bail!("--minutes must be positive, not {}", a.minutes);
    }
    if !(a.warmup_s >= 0.0 && a.warmup_s.is_finite()) {
        bail!("--warmup-s must be 0 or more, not {}", a.warmup_s);
    }
    Ok(a)
}

/// What `/proc` says about one process.
#[derive(Debug, Clone, Copy, Default)]
struct ProcSample {
    /// s of CPU, user + system.
    cpu_s: f64,
    /// kB, resident now.
    rss_kb: u64,
    /// kB, peak resident.
    hwm_kb: u64,
}

/// Clock ticks of `/proc/<pid>/stat` per second (`USER_HZ`, 100 on every Linux target).
const USER_HZ: f64 = 100.0;

fn proc_sample(pid: u32) -> Option<ProcSample> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // After the command name, which may hold spaces: state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ProcSample {
        cpu_s: ticks / USER_HZ,
        rss_kb: bench::proc_status_kb(pid, "VmRSS").unwrap_or(0),
        hwm_kb: bench::proc_status_kb(pid, "VmHWM").unwrap_or(0),
    })
}

/// Of each pair of peers only the one with the greater Zenoh id dials: one link per pair.
const GREATER_ZID: &str =
    "scouting/gossip/autoconnect_strategy:{peer:{to_peer:\"greater-zid\",to_router:\"always\"}}";

/// Every process of the swarm by kind (`station`, `router`, `agent`, `robot`): (name, pid).
fn processes(swarm: &mut Swarm) -> Vec<(&'static str, String, u32)> {
    let mut v = Vec::new();
    if let Some(c) = &swarm.station {
        v.push(("station", "station".to_owned(), c.pid()));
    }
    if let Some(c) = &swarm.router {
        v.push(("router", "router".to_owned(), c.pid()));
    }
    for (r, c) in &swarm.agents {
        v.push(("agent", r.clone(), c.pid()));
    }
    for (r, c) in &swarm.robots {
        v.push(("robot", r.clone(), c.pid()));
    }
    v
}

/// What the agents' status said over the window.
#[derive(Debug, Default)]
struct Sampled {
    /// Least peers in view of any agent, per sample.
    least_in_view: Vec<usize>,
    /// Mean peers in view over the agents, per sample.
    mean_in_view: Vec<f64>,
    /// Least peers alive (liveliness token up) of any agent, per sample.
    least_alive: Vec<usize>,
    /// s, age of every peer estimate in every agent's table at its status.
    ages: Vec<f64>,
    /// ms, the agents' publish→accept latency p50 and p99 over their last window.
    latency_p50: Vec<f64>,
    latency_p99: Vec<f64>,
}

impl Sampled {
    fn take(&mut self, statuses: &[Status]) {
        let in_view = statuses.iter().map(|s| s.peers.in_view).min();
        let alive = statuses
            .iter()
            .map(|s| {
                s.peers
                    .entries
                    .iter()
                    .filter(|p| p.alive == Some(true))
                    .count()
            })
            .min();
        self.least_in_view.extend(in_view);
        if !statuses.is_empty() {
            self.mean_in_view.push(
                statuses.iter().map(|s| s.peers.in_view as f64).sum::<f64>()
                    / statuses.len() as f64,
            );
        }
        self.least_alive.extend(alive);
        for s in statuses {
            self.ages
                .extend(s.peers.entries.iter().filter_map(|p| p.age_s));
            self.latency_p50.extend(s.gossip.latency_ms_p50);
            self.latency_p99.extend(s.gossip.latency_ms_p99);
        }
    }
}

/// The latest status of every agent, typed; an error naming the silent ones.
fn statuses(observer: &Observer, robots: &[String]) -> anyhow::Result<Vec<Status>> {
    let mut v = Vec::with_capacity(robots.len());
    let mut silent = Vec::new();
    for r in robots {
        match observer.status(r) {
            Some(s) => v.push(s),
            None => silent.push(r.as_str()),
        }
    }
    if silent.is_empty() {
        Ok(v)
    } else {
        Err(anyhow!("no status from {silent:?}"))
    }
}

/// Sum of `f` over `statuses`.
fn total(statuses: &[Status], f: impl Fn(&Status) -> u64) -> u64 {
    statuses.iter().map(f).sum()
}

fn spec(robots: usize) -> anyhow::Result<SwarmSpec> {
    let base = SwarmSpec {
        robots,
        speedup: 1.0,
        control_rate_hz: 10.0,
        gossip_rate_hz: 5.0,
        t_ch: 5.0,
        ..SwarmSpec::THREE_ROBOTS_X40
    };
    let battery = TABLE_5_1.with_k_e(base.k_e)?;
    let cap = ExponentialCapacity::new(battery, V_LB, base.t_ch, robots as u64)?;
    Ok(SwarmSpec {
        delta_t: 0.9 * cap.delta_t_cr(),
        ..base
    })
}

/// How long the fleet may take to see itself whole before the measurement starts regardless.
const SETUP: Duration = Duration::from_secs(180);

/// Starts the swarm of `a` and waits (at most [`SETUP`]) until every agent sees every other
/// alive; the time it took, or `None`.
async fn start(a: &Args) -> anyhow::Result<(Swarm, Observer, Option<f64>)> {
    let spec = spec(a.robots)?;
    let behind_router = a.topology == Topology::Router;
    let mut swarm = if a.plain {
        let mut swarm = Swarm::new(spec);
        swarm.behind_router = behind_router;
        swarm
    } else {
        Swarm::secure(spec, behind_router)
    };
    let robots = swarm.robot_ids();
    for r in &robots {
        // At 10 Hz a command lives 5 periods; a dashboard-rate status.
        swarm.agent_extra.insert(
            r.clone(),
            vec![
                "control.command_ttl_s=0.5".into(),
                "status.rate_hz=1".into(),
            ],
        );
        let mut robot = vec!["status_rate_hz=1".to_owned()];
        if a.topology == Topology::Mesh {
            // A client gives up if its agent is not listening yet: keep trying, as a supervised
            // robot stack would be restarted.
            robot.extend([
                "zenoh.mode=\"client\"".into(),
                "zenoh.listen=[]".into(),
                "zenoh.overrides=[\"connect/timeout_ms:-1\"]".into(),
            ]);
        }
        swarm.robot_extra.insert(r.clone(), robot);
    }
    if a.topology == Topology::Mesh {
        swarm.zenoh_cfg.push(GREATER_ZID.into());
    }
    if a.dashboard_s > 0.0 {
        let addr = format!("127.0.0.1:{}", homeward_tests::free_port());
        swarm.station_extra = vec!["--http".into(), addr];
    }
    let t0 = Instant::now();
    swarm.start_all();
    let observer = Observer::connect_with(&swarm.fleet, &swarm.session_settings("observer")).await;
    let n = a.robots;
    loop {
        swarm.assert_running();
        let linked = robots
            .iter()
            .filter(|r| {
                observer.status(r).is_some_and(|s| {
                    s.peers
                        .entries
                        .iter()
                        .filter(|p| p.alive == Some(true))
                        .count()
                        == n - 1
                })
            })
            .count();
        if linked == n {
            return Ok((swarm, observer, Some(t0.elapsed().as_secs_f64())));
        }
        if t0.elapsed() > SETUP {
            // What a fleet that never converges runs like is a figure too.
            eprintln!(
                "fleet-scale-bench: after {SETUP:?} only {linked} of {n} agents see every peer alive; measuring anyway"
            );
            break;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    Ok((swarm, observer, None))
}

/// The least `V − V_lb` in the robots' own estimates: what the agents measured, which is
/// the truth with the noise off (in a mesh the robots' telemetry reaches only their agents).
struct Margins {
    least: Arc<Mutex<(f64, u64)>>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl Margins {
    async fn subscribe(observer: &Observer, swarm: &Swarm) -> anyhow::Result<Self> {
        let least = Arc::new(Mutex::new((f64::INFINITY, 0u64)));
        let l = least.clone();
        let fleet = swarm.fleet.clone();
        let sub = observer
            .session
            .declare_subscriber(keys::estimates_all(&swarm.fleet))
            .callback(move |sample| {
                let robot = keys::parse_robot_from_estimate_key(&fleet, sample.key_expr().as_str());
                let Ok(e) = wire::decode(&sample.payload().to_bytes()) else {
                    return;
                };
                if robot.as_ref() == Some(&e.robot) {
                    let mut g = l.lock().unwrap_or_else(|p| p.into_inner());
                    g.0 = g.0.min(e.voltage - V_LB);
                    g.1 += 1;
                }
            })
            .await
            .map_err(anyhow::Error::from_boxed)
            .context("estimate subscriber")?;
        Ok(Self { least, _sub: sub })
    }

    fn least(&self) -> (f64, u64) {
        *self.least.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn arrivals(m: &Measured) -> u64 {
    m.tracker.cycles().map(|(_, c)| u64::from(c)).sum()
}

fn pct(v: Vec<f64>) -> String {
    let (n, p50, p99, max) = bench::summary(v);
    format!("p50 {p50:.1}, p99 {p99:.1}, max {max:.1} (n = {n})")
}

fn usize_range(v: &[usize]) -> String {
    let min = v.iter().min().copied().unwrap_or(0);
    let max = v.iter().max().copied().unwrap_or(0);
    format!("{min}..={max}")
}

/// Per kind: mean and max CPU %, mean and max RSS and peak RSS (MiB).
fn print_processes(
    before: &BTreeMap<(String, String), ProcSample>,
    after: &BTreeMap<(String, String), ProcSample>,
    window_s: f64,
) {
    let mut kinds: BTreeMap<&str, Vec<(f64, f64, f64)>> = BTreeMap::new();
    for ((kind, name), end) in after {
        let Some(start) = before.get(&(kind.clone(), name.clone())) else {
            continue;
        };
        kinds.entry(kind.as_str()).or_default().push((
            100.0 * (end.cpu_s - start.cpu_s) / window_s,
            end.rss_kb as f64 / 1024.0,
            end.hwm_kb as f64 / 1024.0,
        ));
    }
    let mut sum_cpu = 0.0;
    for (kind, v) in &kinds {
        let n = v.len() as f64;
        let mean = |f: fn(&(f64, f64, f64)) -> f64| v.iter().map(f).sum::<f64>() / n;
        let max = |f: fn(&(f64, f64, f64)) -> f64| v.iter().map(f).fold(0.0, f64::max);
        sum_cpu += v.iter().map(|x| x.0).sum::<f64>();
        println!(
            "  {kind:8} ×{:<3} CPU mean {:5.1} % max {:5.1} %   RSS mean {:6.1} MiB max {:6.1} MiB   peak max {:6.1} MiB",
            v.len(),
            mean(|x| x.0),
            max(|x| x.0),
            mean(|x| x.1),
            max(|x| x.1),
            max(|x| x.2),
        );
    }
    println!("  all processes: {sum_cpu:.0} % CPU (of 100 % per core)");
}

async fn run(a: Args) -> anyhow::Result<()> {
    let (mut swarm, observer, setup_s) = start(&a).await?;
    let setup = match setup_s {
        Some(s) => format!(
            "every agent saw its {} peers alive after {s:.1} s",
            a.robots - 1
        ),
        None => format!(
            "not every agent saw its {} peers alive within {SETUP:?}",
            a.robots - 1
        ),
    };
    let recorder = Recorder::connect(&swarm).await;
    let margins = Margins::subscribe(&observer, &swarm).await?;
    let robots = swarm.robot_ids();
    let topology = match a.topology {
        Topology::Mesh => "peer mesh (greater-zid autoconnect), robots clients of their agents",
        Topology::Router => "clients of homeward-station router",
    };
    eprintln!(
        "fleet-scale-bench: {} robots, {topology}; {setup}; δ_t {:.2} s",
        a.robots, swarm.spec.delta_t
    );
    tokio::time::sleep(Duration::from_secs_f64(a.warmup_s)).await;
    swarm.assert_running();
    let sample = |swarm: &mut Swarm| -> BTreeMap<(String, String), ProcSample> {
        processes(swarm)
            .into_iter()
            .filter_map(|(k, n, pid)| proc_sample(pid).map(|s| ((k.to_owned(), n), s)))
            .collect()
    };
    let first = statuses(&observer, &robots)?;
    let before = sample(&mut swarm);
    let t0 = Instant::now();
    let window = Duration::from_secs_f64(60.0 * a.minutes);
    let mut sampled = Sampled::default();
    let mut next_report = Duration::from_secs(60);
    let mut ended_early = Vec::new();
    while t0.elapsed() < window {
        tokio::time::sleep(Duration::from_secs(5)).await;
        ended_early = swarm.exited();
        if !ended_early.is_empty() {
            // A crashed process ends the window; what was measured until then is reported.
            eprintln!(
                "fleet-scale-bench: children exited after {:.0} s: {ended_early:?}",
                t0.elapsed().as_secs_f64()
            );
            break;
        }
        let now = statuses(&observer, &robots)?;
        sampled.take(&now);
        if t0.elapsed() >= next_report {
            next_report += Duration::from_secs(60);
            let missed = total(&now, |s| s.control.missed_deadlines)
                - total(&first, |s| s.control.missed_deadlines);
            eprintln!(
                "{:5.0} s: least peers in view {}, missed deadlines {missed}, arrivals {}",
                t0.elapsed().as_secs_f64(),
                sampled.least_in_view.last().copied().unwrap_or(0),
                recorder.with(arrivals),
            );
        }
    }
    let window_s = t0.elapsed().as_secs_f64();
    let after = sample(&mut swarm);
    // The latest status of each agent (an agent whose router died keeps its last one).
    let last = statuses(&observer, &robots)?;
    let diff = |f: fn(&Status) -> u64| total(&last, f) - total(&first, f);
    let ticks = diff(|s| s.control.ticks);
    let missed = diff(|s| s.control.missed_deadlines);
    let steps = diff(|s| s.control.steps);
    let fallbacks = diff(|s| s.control.fallbacks);
    let worst_late = last
        .iter()
        .map(|s| s.control.max_lateness_ms)
        .fold(0.0, f64::max);

    println!(
        "fleet-scale-bench: {} robots, {topology}, {}; control {} Hz, gossip {} Hz, δ_t {:.2} s; {:.1} min measured after {:.0} s warm-up",
        a.robots,
        if a.plain {
            "plain TCP"
        } else {
            "mutual TLS + access rules"
        },
        swarm.spec.control_rate_hz,
        swarm.spec.gossip_rate_hz,
        swarm.spec.delta_t,
        window_s / 60.0,
        a.warmup_s
    );
    println!("setup: {setup}");
    if !ended_early.is_empty() {
        println!(
            "ENDED EARLY after {:.1} min: {ended_early:?} (logs kept below)",
            window_s / 60.0
        );
    }
    println!(
        "control: {ticks} ticks, {missed} missed deadlines ({:.3} %), worst lateness {worst_late:.1} ms (whole run), {steps} steps, {fallbacks} fallback steps",
        100.0 * missed as f64 / ticks.max(1) as f64
    );
    println!(
        "peers in view (least of any agent per 5 s sample): {} of {}; alive: {}",
        usize_range(&sampled.least_in_view),
        a.robots - 1,
        usize_range(&sampled.least_alive)
    );
    println!(
        "peers in view, mean over the agents per sample: {}; staleness age in force {:.2} s",
        pct(sampled.mean_in_view.clone()),
        last.first().map_or(f64::NAN, |s| s.gossip.max_age_s)
    );
    let mut refused: BTreeMap<String, u64> = BTreeMap::new();
    for (s, f) in last.iter().zip(&first) {
        for (input, reasons) in &s.rejected {
            for (reason, n) in reasons {
                let before = f.rejected.get(input).and_then(|r| r.get(reason)).copied();
                *refused.entry(format!("{input}/{reason}")).or_default() +=
                    n - before.unwrap_or(0).min(*n);
            }
        }
    }
    refused.retain(|_, n| *n > 0);
    println!("refused by the agents over the window: {refused:?}");
    println!(
        "estimate age in the agents' tables at status time, ms: {}",
        pct(sampled.ages.iter().map(|s| 1e3 * s).collect())
    );
    println!(
        "estimate age on acceptance (stamp → accepted), ms, over the agents' windows: medians {}",
        pct(sampled.latency_p50.clone()),
    );
    println!(
        "                                                                    99th percentiles {}",
        pct(sampled.latency_p99.clone())
    );
    let (least, n) = margins.least();
    println!("least V − V_lb in any robot's estimate: {least:.3} V over {n} estimates");
    let (delta_t, tol) = (swarm.spec.delta_t, swarm.spec.tolerance());
    recorder.with(|m| {
        let short = m
            .separations()
            .iter()
            .filter(|s| !s.first_cycle && s.separation < delta_t - tol)
            .count();
        println!(
            "guarantees (recorder, whole run): least V − V_lb {:.3} V over {} telemetry samples reaching it; {} arrivals, {} overlaps, {short} of {} later-cycle separations below δ_t − tol ({tol:.2} s)",
            m.min_margin(),
            m.samples.values().sum::<u64>(),
            arrivals(m),
            m.tracker.overlaps(),
            m.separations().iter().filter(|s| !s.first_cycle).count(),
        );
    });
    println!("processes (CPU over the window, 100 % = one core; RSS at the end):");
    print_processes(&before, &after, window_s);
    if a.dashboard_s > 0.0 && ended_early.is_empty() {
        measure_dashboard(&mut swarm, a.dashboard_s).await?;
    }
    if !ended_early.is_empty() {
        // The swarm's children and logs are kept for the post-mortem.
        swarm.assert_running();
    }
    Ok(())
}

/// `GET path` on the dashboard; the body.
fn http_get(addr: &str, path: &str) -> anyhow::Result<String> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr)?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut out = String::new();
    s.read_to_string(&mut out)?;
    let body = out.split_once("\r\n\r\n").map(|(_, b)| b).unwrap_or("");
    Ok(body.to_owned())
}

fn stream_bytes(addr: &str) -> anyhow::Result<(u64, usize)> {
    let body = http_get(addr, "/api/snapshot")?;
    let v: serde_json::Value = serde_json::from_str(&body).context("snapshot JSON")?;
    let sent = v["frame"]["dashboard"]["stream_bytes"]
        .as_u64()
        .unwrap_or(0);
    Ok((sent, body.len()))
}

/// The station's CPU with the dashboard closed, then open in a real browser; the page's load
/// and render cost; the stream's bytes per second.
async fn measure_dashboard(swarm: &mut Swarm, secs: f64) -> anyhow::Result<()> {
    let addr = swarm.station_extra[1].clone();
    let pid = swarm.station.as_ref().context("station")?.pid();
    let span = Duration::from_secs_f64(secs);
    let cpu = |pid| proc_sample(pid).map_or(f64::NAN, |s| s.cpu_s);
    let (c0, t0) = (cpu(pid), Instant::now());
    tokio::time::sleep(span).await;
    let closed = 100.0 * (cpu(pid) - c0) / t0.elapsed().as_secs_f64();
    let mut browser = homeward_tests::browser::Browser::launch().await;
    browser.open(&format!("http://{addr}/")).await;
    let (b0, snapshot_bytes) = stream_bytes(&addr)?;
    let (c1, t1) = (cpu(pid), Instant::now());
    tokio::time::sleep(span).await;
    let open = 100.0 * (cpu(pid) - c1) / t1.elapsed().as_secs_f64();
    let (b1, _) = stream_bytes(&addr)?;
    let rate = (b1 - b0) as f64 / t1.elapsed().as_secs_f64();
    let perf = browser.perf().await;
    let (n, p50, p99, max) = bench::summary(perf.render_ms.clone());
    println!("dashboard ({secs:.0} s closed, then {secs:.0} s open in headless chromium):");
    println!("  station CPU: {closed:.1} % closed, {open:.1} % open (100 % = one core)");
    println!(
        "  stream: {:.0} bytes/s to the page; snapshot {snapshot_bytes} bytes",
        rate
    );
    let ms = |v: Option<f64>| v.map_or("-".to_owned(), |m| format!("{m:.0}"));
    println!(
        "  page: loaded in {} ms ({} bytes), first live frame drawn {} ms after navigation started",
        ms(perf.load_ms),
        perf.load_bytes,
        ms(perf.first_frame_ms)
    );
    println!(
        "  render per frame over {n} frames: p50 {p50:.1} ms, p99 {p99:.1} ms, max {max:.1} ms"
    );
    Ok(())
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> std::process::ExitCode {
    bench::run("fleet-scale-bench", parse_args(), run).await
}
