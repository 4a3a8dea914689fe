//! Tests of the demo's planning and report.

use super::*;

#[test]
fn tolerance_adds_measurement_and_coordination_lags() {
    let t = Tolerance::new(30.0, 10.0, 30.0);
    assert!((t.gossip_period - 3.0).abs() < 1e-12);
    assert!((t.control_period - 1.0).abs() < 1e-12);
    assert!((t.tol - 8.0).abs() < 1e-12);
}

#[test]
fn initial_v_m_are_distinct_and_admissible() {
    let s = Scenario::built_in("random_walk").expect("built-in");
    let p = s.agent_params().expect("params");
    let v = initial_v_ms(&s).expect("v_m");
    assert_eq!(v.len(), 7);
    for (i, a) in v.iter().enumerate() {
        assert!(*a > p.v_m_floor() && *a < p.v_m_max, "{a}");
        for b in &v[i + 1..] {
            assert!((a - b).abs() > 1e-6, "Remark 4: {a} vs {b}");
        }
    }
}

#[test]
fn scenario_names_and_files_load() {
    assert_eq!(load_scenario("random_walk").expect("built-in").robots, 7);
    assert!(load_scenario("no-such-scenario").is_err());
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("three.toml");
    std::fs::write(&path, "robots = 3\ndelta_t = 200.0\n").expect("write");
    let s = load_scenario(path.to_str().expect("utf-8")).expect("file");
    assert_eq!((s.robots, s.name.as_str()), (3, "three"));
}
