//! Tests of the agent's configuration: layering, validation and the refusals.

use super::*;
use homeward_common::homing::RobotModel;
use homeward_common::wire::ModelKind;
use homeward_transport::config::{Loader, Override};

#[test]
fn defaults_are_valid() {
    let c: AgentConfig = Loader::new(ENV_PREFIX).load().expect("defaults run");
    assert_eq!(c.robot.as_str(), "r1");
    assert!((c.max_age() - 1.0).abs() < 1e-12);
}

#[test]
fn errors_name_the_field() {
    let e = Loader::new(ENV_PREFIX)
        .overrides([Override::flag("--speedup", "clock.speedup", -1.0)])
        .load::<AgentConfig>()
        .expect_err("negative speedup");
    assert!(e.to_string().contains("clock.speedup"), "{e}");
    let e = Loader::new(ENV_PREFIX)
        .env([("HOMEWARD_MODEL__V_LB".to_owned(), "9".to_owned())])
        .load::<AgentConfig>()
        .expect_err("v_lb above v0");
    assert!(e.to_string().contains("v_lb"), "{e}");
    let e = Loader::new(ENV_PREFIX)
        .overrides([Override::flag("--robot", "robot", "a/b")])
        .load::<AgentConfig>()
        .expect_err("bad id");
    assert!(e.to_string().contains("--robot"), "{e}");
    let e = Loader::new(ENV_PREFIX)
        .overrides([Override::parse_assignment("--set", "peers.max_age_s=0.1").expect("p")])
        .load::<AgentConfig>()
        .expect_err("too small");
    assert!(e.to_string().contains("peers.max_age_s"), "{e}");
}

#[test]
fn path_mode_is_validated_with_lemma_12() {
    let load = |sets: &[&str]| {
        Loader::new(ENV_PREFIX)
            .overrides(
                sets.iter()
                    .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
            )
            .load::<AgentConfig>()
    };
    // The FW1 speed limit (0.3 m/s) is below the Scout Mini's sqrt(m0/m2) ≈ 0.87 m/s.
    let e = load(&["mode=path"]).expect_err("u_max too low");
    assert!(e.to_string().contains("model.u_max"), "{e}");
    let c = load(&["mode=path", "model.u_max=1.0"]).expect("valid");
    assert_eq!(c.mode, Mode::Path);
    let (h, st) = c.homing_params().expect("valid");
    assert!((h.u_max - 1.0).abs() < 1e-12 && st.v_star > 0.8);
    let e = load(&["mode=path", "model.u_max=1.0", "path.v_r=0.95"]).expect_err("unstable");
    let msg = e.to_string();
    assert!(
        msg.contains("path.v_r") && msg.contains("Lemma 12"),
        "{msg}"
    );
    let e = load(&["mode=path", "model.u_max=1.0", "path.tracking=0.4"]).expect_err("d > δ");
    assert!(e.to_string().contains("path.tracking"), "{e}");
    let e = load(&[
        "mode=path",
        "model.u_max=1.0",
        "path.policy={ type = \"threshold\", tau = 1.5 }",
    ])
    .expect_err("tau");
    assert!(e.to_string().contains("path.policy.tau"), "{e}");
    let c = load(&[
        "mode=path",
        "model.u_max=1.0",
        "path.robot={ type = \"single_integrator\", power = { m0 = 21.234, m1 = 31.4578, m2 = 27.8126 } }",
        "path.policy={ type = \"threshold\", tau = 0.3 }",
    ])
    .expect("valid");
    assert!(matches!(c.path.robot, RobotModel::SingleIntegrator { .. }));
    // Voltage mode ignores [path].
    load(&["path.v_r=0.95"]).expect("FW1 unchanged");
}

#[test]
fn the_printed_configuration_fills_in_the_computed_defaults() {
    let c: AgentConfig = Loader::new(ENV_PREFIX).load().expect("defaults run");
    let r = c.resolved().expect("resolves");
    assert_eq!(r.peers.max_age_s, Some(1.0));
    assert_eq!(r.peers.max_future_s, Some(1.0));
    assert_eq!(r.control.voltage_max, Some(8.6));
    let v_m = r.model.initial_v_m.expect("scheduled V_m filled in");
    assert!((v_m - r.agent_params().expect("valid").v_m_floor()).abs() < 1e-12);
    // What is printed loads back to the same configuration.
    let text = DaemonConfig::printable(&c).expect("prints");
    let back: AgentConfig = toml::from_str(&text).expect("the printed config parses");
    assert_eq!(back, r);
}

#[test]
fn the_example_config_parses() {
    let text = include_str!("../../agent.example.toml");
    let c: AgentConfig = toml::from_str(text).expect("example parses");
    c.validate().expect("example is valid");
}

fn load_sets(sets: &[&str]) -> Result<AgentConfig, ConfigError> {
    Loader::new(ENV_PREFIX)
        .overrides(
            sets.iter()
                .map(|s| Override::parse_assignment("--set", s).expect("assignment")),
        )
        .load::<AgentConfig>()
}

#[test]
fn linear_mode_is_validated_and_errors_name_the_field() {
    let c = load_sets(&["mode=linear"]).expect("the defaults run (Table 4.1, §4.5.1 gains)");
    assert_eq!(c.mode, Mode::Linear);
    let p = c.linear_params().expect("valid");
    assert_eq!(p.battery, homeward_common::battery::TABLE_4_1);
    assert_eq!(p.delta_t, 20.0);
    assert_eq!(c.peer_table().model, ModelKind::Linear);
    assert_eq!(c.peer_table().keep_arrival, Some(20.0));
    assert_eq!(c.voltage_max(), 13.7, "E_max + 0.5");
    // FW1 keeps its own table rules.
    let fw1 = load_sets(&[]).expect("valid");
    assert_eq!(fw1.peer_table().model, ModelKind::Exponential);
    assert_eq!(fw1.peer_table().keep_arrival, None);
    for (set, field) in [
        ("linear.k_c=0", "linear.k_c"),
        ("linear.beta_l=2", "linear.beta_l"),
        ("linear.rho=1", "linear.rho"),
        ("linear.delta_t=-1", "linear.delta_t"),
        ("linear.battery.k_ch=0", "linear.battery.k_ch"),
        ("linear.battery.e_lb=14", "linear.battery.e_lb"),
        // k_ov ≥ k_ch δ / u_max = 0.5 × 0.3 / 0.3.
        ("linear.k_ov=0.4", "linear.k_ov"),
        ("linear.initial_e_min=9", "linear.initial_e_min"),
        ("control.voltage_max=13", "control.voltage_max"),
        // δ_t so long that no E_min fits below Ē_m (4.28).
        ("linear.delta_t=400", "linear.delta_t"),
    ] {
        let e = load_sets(&["mode=linear", set]).expect_err(set);
        assert!(e.to_string().contains(field), "{set}: {e}");
    }
    // Settings of the other frameworks that the linear core cannot honour.
    let e = load_sets(&["mode=linear", "estimator.enabled=true"]).expect_err("estimator");
    assert!(e.to_string().contains("estimator.enabled"), "{e}");
    let e = load_sets(&["mode=linear", "power_fit.enabled=true"]).expect_err("power fit");
    assert!(e.to_string().contains("power_fit.enabled"), "{e}");
    // [linear] is ignored in voltage mode.
    load_sets(&["linear.k_c=0"]).expect("FW1 unchanged");
}

#[test]
fn linear_initial_e_min_is_scheduled_by_fleet_index_and_printed() {
    let c =
        load_sets(&["mode=linear", "model.fleet_size=3", "model.fleet_index=2"]).expect("valid");
    let p = c.linear_params().expect("valid");
    let top = homeward_common::capacity::linear_e_m_bar(&p.battery, p.delta_t);
    let e = c.initial_e_min(&p);
    assert!((e - (top - 2.0 * 0.012 * 20.0)).abs() < 1e-12, "{e}");
    let r = c.resolved().expect("resolves");
    assert_eq!(r.linear.initial_e_min, Some(e));
    let text = DaemonConfig::printable(&c).expect("prints");
    let back: AgentConfig = toml::from_str(&text).expect("parses");
    assert_eq!(back, r);
}

#[test]
fn a_drain_bound_reaches_the_filter_and_bad_ones_are_named() {
    let c: AgentConfig =
        toml::from_str("[model]\ndrain_bound = { rate = 0.0016, sag = 0.008 }").expect("parses");
    c.validate().expect("valid");
    let bound = c.agent_params().expect("valid").drain_bound.expect("set");
    assert_eq!((bound.rate, bound.sag), (0.0016, 0.008));
    let bad: AgentConfig =
        toml::from_str("[model]\ndrain_bound = { rate = -1.0, sag = 0.0 }").expect("parses");
    let e = bad.agent_params().expect_err("negative rate").to_string();
    assert!(e.contains("drain_bound.rate"), "{e}");
    // The sag sits below V_m: it must leave V_m room under v_m_max.
    let big: AgentConfig =
        toml::from_str("[model]\ndrain_bound = { rate = 0.001, sag = 0.8 }").expect("parses");
    let e = big
        .agent_params()
        .expect_err("sag past v_m_max")
        .to_string();
    assert!(e.contains("drain_bound.sag"), "{e}");
    let floor = c.agent_params().expect("valid").v_m_floor();
    let plain = AgentConfig::default()
        .agent_params()
        .expect("valid")
        .v_m_floor();
    assert!((floor - plain - 0.008).abs() < 1e-12, "{floor} {plain}");
    let e = load_sets(&[
        "mode=path",
        "model.drain_bound.rate=0.001",
        "model.drain_bound.sag=0",
    ])
    .expect_err("not FW1");
    assert!(e.to_string().contains("model.drain_bound"), "{e}");
    assert!(toml::from_str::<AgentConfig>("[model]\ndrain_bound = { rate = 0.001 }").is_err());
}
