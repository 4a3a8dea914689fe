//! Tests of the agent's configuration: layering, validation and the refusals.

use super::*;
use homeward_common::homing::RobotModel;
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
