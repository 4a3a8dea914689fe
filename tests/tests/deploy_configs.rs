//! Drift tests of the example configurations: each is loaded by the real configuration
//! machinery of its daemon, so an example that no longer parses, names an unknown field or
//! fails validation fails CI.
//!
//! * `agent/agent.example.toml` (every default) and `deploy/config/agent.example.toml` (a real
//!   robot's) through `homeward_agent::config::AgentConfig` and the shared `Loader`; the deploy
//!   one must also mention every field of the agent's configuration.
//! * `deploy/config/station.example.toml` through `homeward-station run --config` (the station
//!   crate has no library target): the service must come up on it, and exit 0 on SIGTERM.
//! * `deploy/zenoh/*.json5` through Zenoh's own parser.

use std::path::{Path, PathBuf};
use std::time::Duration;

use homeward_agent::config::{AgentConfig, ENV_PREFIX};
use homeward_tests::swarm::station_bin;
use homeward_tests::{free_port, unique, Child, DEADLINE};
use homeward_transport::config::{Loader, Override};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Loads an agent example through the agent's loader (no environment), with `overrides`.
fn load_agent(path: &Path, overrides: Vec<Override>) -> AgentConfig {
    Loader::new(ENV_PREFIX)
        .file(Some(path))
        .overrides(overrides)
        .load::<AgentConfig>()
        .unwrap_or_else(|e| panic!("{} does not load: {e}", path.display()))
}

#[test]
fn the_agent_example_loads() {
    let cfg = load_agent(&repo().join("agent/agent.example.toml"), Vec::new());
    cfg.zenoh
        .to_config()
        .expect("zenoh settings of the example");
}

#[test]
fn the_deploy_agent_example_loads_and_is_a_robot_config() {
    let path = repo().join("deploy/config/agent.example.toml");
    // The example points at /etc/homeward/zenoh.json5: use the deploy peer file instead.
    let zenoh_file = repo().join("deploy/zenoh/peer-small-fleet.json5");
    let cfg = load_agent(
        &path,
        vec![Override::flag(
            "test",
            "zenoh.config_file",
            zenoh_file.display().to_string(),
        )],
    );
    assert_eq!(cfg.clock.speedup, 1.0, "deployment runs on the wall clock");
    assert_eq!(cfg.clock.epoch, 0.0);
    assert!(
        !cfg.peers.members.is_empty(),
        "the fleet's members are listed"
    );
    cfg.agent_params().expect("the model is valid");
    cfg.zenoh
        .to_config()
        .expect("the example's zenoh settings over the deploy peer file");
}

/// `(section, key)` of every leaf of a TOML table, one level of sub-tables deep.
fn leaves(table: &toml::Table, prefix: &str, out: &mut Vec<(String, String)>) {
    for (k, v) in table {
        match v {
            toml::Value::Table(t) if prefix.is_empty() => leaves(t, k, out),
            toml::Value::Table(t) => leaves(t, &format!("{prefix}.{k}"), out),
            _ => out.push((prefix.to_owned(), k.clone())),
        }
    }
}

#[test]
fn the_deploy_agent_example_mentions_every_field() {
    let text = std::fs::read_to_string(repo().join("deploy/config/agent.example.toml"))
        .expect("read the example");
    let defaults = toml::Table::try_from(AgentConfig::default()).expect("defaults serialise");
    let mut all = Vec::new();
    leaves(&defaults, "", &mut all);
    // Optional fields whose default is unset do not serialise; list them by hand.
    for (s, k) in [
        ("peers", "max_age_s"),
        ("peers", "max_future_s"),
        ("control", "voltage_max"),
        ("model", "initial_v_m"),
        ("path", "delta_m"),
        ("linear", "initial_e_min"),
        ("zenoh", "lease_ms"),
        ("zenoh", "config_file"),
        ("", "state_dir"),
    ] {
        all.push((s.to_owned(), k.to_owned()));
    }
    let mentioned = |key: &str| {
        text.lines().any(|l| {
            let l = l.trim_start().trim_start_matches('#').trim_start();
            l.strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        })
    };
    let missing: Vec<String> = all
        .iter()
        .filter(|(_, key)| !mentioned(key))
        .map(|(s, k)| {
            if s.is_empty() {
                k.clone()
            } else {
                format!("{s}.{k}")
            }
        })
        .collect();
    assert!(
        missing.is_empty(),
        "deploy/config/agent.example.toml does not mention these agent fields: {missing:?}"
    );
}

#[test]
fn the_deploy_zenoh_configs_parse() {
    for name in [
        "peer-small-fleet.json5",
        "client-large-fleet.json5",
        "router.json5",
    ] {
        let path = repo().join("deploy/zenoh").join(name);
        zenoh::Config::from_file(&path)
            .unwrap_or_else(|e| panic!("{} does not parse: {e}", path.display()));
    }
}

#[test]
fn the_deploy_station_example_starts_the_service() {
    let example = repo().join("deploy/config/station.example.toml");
    let text = std::fs::read_to_string(&example).expect("read the example");
    let table: toml::Table = text.parse().expect("the example is TOML");
    assert!(
        table["members"].as_array().is_some_and(|m| !m.is_empty()),
        "the station example lists the fleet's members"
    );
    let dir = std::env::temp_dir().join(unique("station-example"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let port = free_port();
    // The example listens on the station host's address and logs under /var/lib: the flags
    // replace exactly those (as the systemd unit replaces station and state_dir).
    let args: Vec<String> = [
        "run",
        "--config",
        &example.to_string_lossy(),
        "--listen",
        &format!("tcp/127.0.0.1:{port}"),
        "--zenoh-cfg",
        "listen/exit_on_failure:false",
        "--state-dir",
        &dir.to_string_lossy(),
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    let mut station = Child::spawn("station-example", &station_bin(), &args, &[]);
    let end = std::time::Instant::now() + DEADLINE;
    loop {
        if let Some(status) = station.try_status() {
            panic!(
                "homeward-station exited ({status}) on the example config:\n{}",
                station.log_tail(20)
            );
        }
        if station.log().contains("station up") {
            break;
        }
        assert!(
            std::time::Instant::now() < end,
            "the station did not come up on the example within {DEADLINE:?}:\n{}",
            station.log_tail(20)
        );
        std::thread::sleep(Duration::from_millis(25));
    }
    station.signal("TERM");
    let status = station
        .wait_timeout(DEADLINE)
        .expect("the station stops on SIGTERM");
    assert!(
        status.success(),
        "exit status {status}:\n{}",
        station.log_tail(20)
    );
    assert!(
        dir.join("homeward-station-dock1.log").exists(),
        "the event log goes to the state directory"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
