//! `homeward-sim simulate`: the capacity check refuses before starting, scenario files are
//! strict, and a tiny campaign writes the documented outputs.

use std::path::PathBuf;
use std::process::Command;

fn sim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_homeward-sim"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("homeward-sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn delta_t_above_the_limit_is_refused_before_starting() {
    let dir = temp_dir("refuse");
    let out = sim()
        .args([
            "simulate",
            "--scenario",
            "coverage",
            "--delta-t",
            "175",
            "--seeds",
            "1",
        ])
        .arg("--out")
        .arg(dir.join("runs"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("refused"), "{err}");
    assert!(err.contains("171.31"), "the limit must be named: {err}");
    assert!(err.contains("3.6946"), "the excess must be named: {err}");
    assert!(!dir.join("runs").exists(), "nothing may start");
}

#[test]
fn unknown_scenario_keys_are_refused() {
    let dir = temp_dir("strict");
    let file = dir.join("bad.toml");
    std::fs::write(&file, "robots = 2\n[battery]\nke = 0.1\n").expect("write");
    let out = sim()
        .args(["simulate", "--scenario"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("runs"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("ke"), "{err}");
}

#[test]
fn a_tiny_campaign_writes_runs_summary_and_plots() {
    let dir = temp_dir("tiny");
    let file = dir.join("tiny.toml");
    std::fs::write(
        &file,
        "name = \"tiny\"\nrobots = 2\nmax_time = 20.0\ndelta_t = 100.0\n\
         [mission.kind]\ntype = \"random_walk\"\n[mission.collision]\nenabled = true\n",
    )
    .expect("write");
    let runs = dir.join("runs");
    let out = sim()
        .args(["simulate", "--scenario"])
        .arg(&file)
        .args(["--seeds", "2", "--threads", "2", "--out"])
        .arg(&runs)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("scenario tiny"), "{stdout}");
    for seed in ["seed-000", "seed-001"] {
        let csv = std::fs::read_to_string(runs.join(seed).join("run.csv")).expect("csv");
        assert!(csv.starts_with("time,x_0,y_0,v_0,v_m_0,t_a_0,phase_0,h_s_0,h_c_0,x_1"));
        assert_eq!(csv.lines().count(), 21, "header + one row per second");
        let run: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(runs.join(seed).join("run.json")).expect("json"),
        )
        .expect("valid json");
        assert_eq!(run["robots"], 2);
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(runs.join("summary.json")).expect("json"))
            .expect("valid json");
    for key in [
        "runs",
        "runs_with_voltage_violation",
        "min_voltage_margin",
        "min_separation_error",
        "separation_errors",
        "station_overlaps",
        "fallbacks",
        "relaxations",
        "cycles",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks `{key}`");
    }
    assert_eq!(summary["runs"], 2);
    assert!(runs.join("sample_run.svg").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
