//! `router-setup-bench`: how long a fleet of N agents takes to come up behind
//! `homeward-station router` over mutual TLS (QUIC) with the access rules, until every agent
//! sees every other agent's liveliness token — and, in the same run, how long N bare Zenoh client
//! sessions of this process, with the same certificates, take to do the same through the same
//! router (the floor).
//!
//! ```text
//! cargo run --release -p homeward-tests --bin router-setup-bench -- [--robots 50]
//! ```
//!
//! The agents are the real `homeward-agent` processes, one per robot, with certificates from
//! `deploy/pki/make-certs.sh`, in client mode; no robot stack runs, so they only connect,
//! declare their token and publish their status (4 Hz), from which the peers they see alive
//! are read by a dashboard session. The bare sessions go first (the router already up): each
//! holds agent `r<k>`'s certificate and token and watches the others' tokens; they close before
//! the agents start.

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use homeward_common::ids::RobotId;
use homeward_common::keys;
use homeward_tests::bench;
use homeward_tests::swarm::{Swarm, SwarmSpec};
use homeward_tests::Observer;
use homeward_transport::ZenohSettings;

struct Args {
    robots: usize,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut a = Args { robots: 50 };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--robots" => {
                a.robots = it
                    .next()
                    .ok_or_else(|| anyhow!("--robots needs a value"))?
                    .parse()
                    .context("--robots")?;
                if a.robots < 2 {
                    bail!("--robots must be at least 2");
                }
            }
            "-h" | "--help" => {
                println!("router-setup-bench [--robots 50]");
                std::process::exit(0);
            }
            other => bail!("unknown argument `{other}`"),
        }
    }
    Ok(a)
}

/// Peers an agent's status shows alive.
fn alive_peers(status: &homeward_agent::status::Status) -> usize {
    status
        .peers
        .entries
        .iter()
        .filter(|p| p.alive == Some(true))
        .count()
}

const DEADLINE: Duration = Duration::from_secs(180);

/// s until every agent of the swarm sees the other `n − 1` alive.
async fn agents(swarm: &mut Swarm, n: usize) -> anyhow::Result<(f64, u64, u64)> {
    let t0 = Instant::now();
    for k in 0..n {
        swarm.start_agent(k);
    }
    let observer = Observer::connect_with(&swarm.fleet, &swarm.session_settings("observer")).await;
    let robots = swarm.robot_ids();
    let mut report = Instant::now();
    loop {
        let linked = robots
            .iter()
            .filter(|r| observer.status(r).is_some_and(|s| alive_peers(&s) == n - 1))
            .count();
        if linked == n {
            break;
        }
        if report.elapsed() > Duration::from_secs(5) {
            report = Instant::now();
            let heard = robots
                .iter()
                .filter(|r| observer.status(r).is_some())
                .count();
            let least = robots
                .iter()
                .filter_map(|r| observer.status(r).map(|s| alive_peers(&s)))
                .min()
                .unwrap_or(0);
            eprintln!(
                "{:6.1} s: {heard} of {n} agents heard, {linked} see every peer, the fewest peers seen {least}",
                t0.elapsed().as_secs_f64()
            );
        }
        if t0.elapsed() > DEADLINE {
            bail!("after {DEADLINE:?} only {linked} of {n} agents saw every peer");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let setup = t0.elapsed().as_secs_f64();
    let router_rss = swarm
        .router
        .as_ref()
        .map_or(0, |c| bench::proc_status_kb(c.pid(), "VmRSS").unwrap_or(0));
    let agent_rss: u64 = robots
        .iter()
        .map(|r| bench::proc_status_kb(swarm.agent(r).pid(), "VmRSS").unwrap_or(0))
        .sum();
    Ok((setup, router_rss, agent_rss / n as u64))
}

/// s until `n` bare client sessions, as agents `r1..rn`, each see all `n` agent tokens
/// through the router.
async fn bare(swarm: &Swarm, n: usize) -> anyhow::Result<f64> {
    let pki = &swarm
        .security
        .as_ref()
        .ok_or_else(|| anyhow!("a secure swarm"))?
        .pki;
    let t0 = Instant::now();
    let mut sessions = Vec::new();
    let mut seen = Vec::new();
    for k in 1..=n {
        let mut settings: ZenohSettings = swarm.session_settings("test");
        settings.tls = Some(pki.tls(&format!("agent.r{k}")));
        let s = homeward_transport::session::open(&settings).await?;
        let set = Arc::new(Mutex::new(BTreeSet::new()));
        let set2 = set.clone();
        let sub = s
            .liveliness()
            .declare_subscriber(keys::alive_agents_all(&swarm.fleet))
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_owned();
                let mut g = set2.lock().unwrap_or_else(|e| e.into_inner());
                if sample.kind() == zenoh::sample::SampleKind::Put {
                    g.insert(key);
                } else {
                    g.remove(&key);
                }
            })
            .await
            .map_err(anyhow::Error::from_boxed)?;
        let token = s
            .liveliness()
            .declare_token(keys::alive_agent(
                &swarm.fleet,
                &RobotId::new(format!("r{k}"))?,
            ))
            .await
            .map_err(anyhow::Error::from_boxed)?;
        sessions.push((s, sub, token));
        seen.push(set);
    }
    loop {
        let done = seen
            .iter()
            .filter(|s| s.lock().unwrap_or_else(|e| e.into_inner()).len() == n)
            .count();
        if done == n {
            break;
        }
        if t0.elapsed() > DEADLINE {
            bail!("after {DEADLINE:?} only {done} of {n} bare sessions saw every token");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let t = t0.elapsed().as_secs_f64();
    for (s, _, _) in sessions {
        let _ = s.close().await;
    }
    Ok(t)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> std::process::ExitCode {
    bench::run("router-setup-bench", parse_args(), |a: Args| async move {
        let spec = SwarmSpec {
            robots: a.robots,
            speedup: 1.0,
            control_rate_hz: 10.0,
            gossip_rate_hz: 5.0,
            ..SwarmSpec::THREE_ROBOTS_X40
        };
        let mut swarm = Swarm::secure(spec, true);
        swarm.start_router();
        let floor = bare(&swarm, a.robots).await?;
        let (setup, router_rss, agent_rss) = agents(&mut swarm, a.robots).await?;
        println!(
            "router-setup-bench: {} agents behind homeward-station router, mutual TLS over QUIC, access rules",
            a.robots
        );
        println!(
            "agents: every agent saw its {} peers alive {setup:.2} s after the first was started (status at 4 Hz)",
            a.robots - 1
        );
        println!(
            "bare:   {} client sessions of one process saw all {} tokens in {floor:.2} s",
            a.robots, a.robots
        );
        println!("ratio agents/bare: {:.2}x", setup / floor);
        println!("RSS: router {router_rss} kB, agents {agent_rss} kB each (mean)");
        Ok(())
    })
    .await
}
