//! `homeward-sim robot`: one [`RobotSim`] over Zenoh, on the shared fleet clock. Every
//! `rate_hz` it advances the plant and publishes the nominal and the telemetry, exactly as a
//! robot stack and its mission controller would; it obeys `robot/<robot>/command` and
//! publishes its ground truth on `sim/<robot>/status`.

use std::time::Duration;

use anyhow::Context as _;
use clap::Args;
use homeward_common::keys;
use homeward_common::limits::PayloadClass;
use homeward_sim::robot::config::{RobotConfig, ENV_PREFIX};
use homeward_sim::robot::RobotSim;
use homeward_transport::flags::{self, CommonFlags};
use homeward_transport::logging;
use homeward_transport::{pubsub, Exit, FleetClock, Inbox, Shutdown};
use tokio::time::MissedTickBehavior;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::sample::Locality;
use zenoh::Session;

/// Flags of `homeward-sim robot`; every other field with `--set` (see `--print-config`).
#[derive(Debug, Args)]
pub struct RobotArgs {
    #[command(flatten)]
    pub common: CommonFlags,
}

/// The process: load, then run until SIGINT/SIGTERM.
pub fn run(args: RobotArgs) -> Exit {
    let loaded = args.common.load::<RobotConfig>(ENV_PREFIX, Vec::new());
    flags::run(
        "homeward-sim robot",
        loaded,
        args.common.print_config,
        run_robot,
    )
}

async fn put_json<T: serde::Serialize>(p: &Publisher<'_>, msg: &T) {
    match serde_json::to_vec(msg) {
        Ok(bytes) => {
            if let Err(e) = p.put(bytes).await {
                tracing::debug!(error = %e, key = %p.key_expr(), "put failed");
            }
        }
        Err(e) => tracing::warn!(error = %e, "not encodable"),
    }
}

async fn run_robot(
    cfg: RobotConfig,
    session: Session,
    mut shutdown: Shutdown,
) -> anyhow::Result<()> {
    let clock = FleetClock::new(cfg.clock);
    let mut sim = RobotSim::new(&cfg).context("building the simulated robot")?;
    let (fleet, robot) = (&cfg.fleet, &cfg.robot);
    let json = || Encoding::APPLICATION_JSON;
    let telemetry =
        pubsub::publisher(&session, keys::telemetry(fleet, robot), json(), true).await?;
    let nominal = pubsub::publisher(&session, keys::nominal(fleet, robot), json(), true).await?;
    let status = pubsub::publisher(&session, keys::sim_status(fleet, robot), json(), false).await?;
    let mut commands = Inbox::declare(
        &session,
        keys::command(fleet, robot),
        8,
        PayloadClass::RobotIo.max_bytes(),
        Locality::Any,
    )
    .await?;
    tracing::info!(fleet = %fleet, robot = %robot, plant = ?cfg.plant, rate_hz = cfg.rate_hz, "simulated robot running");

    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.rate_hz));
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut report = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.status_rate_hz));
    report.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut refused = 0u64;
    loop {
        tokio::select! {
            biased;
            _ = shutdown.recv() => break,
            c = commands.recv() => {
                let c = c.ok_or_else(|| anyhow::anyhow!("command subscriber closed"))?;
                if let Err(reason) = sim.on_command(&c.payload().to_bytes()) {
                    refused += 1;
                    if logging::worth_logging(refused) {
                        tracing::warn!(reason, refused, "command refused");
                    }
                }
            }
            _ = tick.tick() => {
                let now = clock.now();
                match sim.tick(now) {
                    Ok((n, t)) => {
                        put_json(&nominal, &n).await;
                        put_json(&telemetry, &t).await;
                    }
                    Err(e) => tracing::warn!(error = %e, "mission failed; nothing published this tick"),
                }
            }
            _ = report.tick() => {
                let mut st = sim.status(clock.now());
                st.commands = commands.stats();
                put_json(&status, &st).await;
            }
        }
    }
    put_json(&status, &sim.status(clock.now())).await;
    drop((telemetry, nominal, status, commands));
    if tokio::time::timeout(Duration::from_secs(1), session.close())
        .await
        .is_err()
    {
        tracing::warn!("closing the session timed out");
    }
    tracing::info!("simulated robot stopped");
    Ok(())
}
