//! End-to-end tests of `homeward-station capacity`, running the built binary.

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

fn station(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_homeward-station"))
        .args(args)
        .output()
        .expect("the homeward-station binary runs")
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).expect("stdout is a JSON capacity report")
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("`{key}` is a number in {v}"))
}

fn within_0_1_percent(got: f64, want: f64) -> bool {
    ((got - want) / want).abs() <= 1e-3
}

/// A fresh file under the system temp dir, removed on drop.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str, contents: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let unique = format!(
            "homeward-capacity-cli-{}-{}-{name}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        );
        let path = std::env::temp_dir().join(unique);
        std::fs::write(&path, contents).expect("temp file written");
        Self(path)
    }

    fn path(&self) -> &str {
        self.0.to_str().expect("temp path is UTF-8")
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

const TABLE_5_1: [&str; 13] = [
    "capacity", "--k-e", "0.0012", "--k-b", "1.1911", "--v0", "8.1", "--v-lb", "7.2", "--t-ch",
    "25", "--robots", "7",
];

#[test]
fn table_5_1_prints_delta_t_cr() {
    let out = station(&TABLE_5_1);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("171.3"), "{text}");
    assert!(text.contains("(5.38)"), "{text}");
    assert!(
        text.contains("quantity") && text.contains("equation"),
        "{text}"
    );
}

#[test]
fn no_arguments_default_to_table_5_1() {
    let out = station(&["capacity"]);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    assert!(stdout(&out).contains("171.3"));
}

#[test]
fn json_report_with_delta_t() {
    let mut args = TABLE_5_1.to_vec();
    args.extend(["--delta-t", "165", "--json"]);
    let out = station(&args);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    let v = json(&out);
    assert_eq!(v["model"], "exponential");
    assert_eq!(v["robots"], 7);
    assert!(within_0_1_percent(number(&v, "delta_t_cr"), 171.3), "{v}");
    assert_eq!(number(&v, "delta_t"), 165.0);
    assert_eq!(v["max_robots"], 7);
    let v_m_bar = number(&v, "v_m_bar");
    assert!(v_m_bar > 7.2 && v_m_bar < 8.1, "{v_m_bar}");
    assert_eq!(v["feasible"], true);
    assert_eq!(v["violations"], serde_json::json!([]));
    assert!(v["t_ch_cr"].as_f64().is_some());
}

#[test]
fn json_without_delta_t_has_nulls() {
    let out = station(&["capacity", "--json"]);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    let v = json(&out);
    assert!(v["delta_t"].is_null());
    assert!(v["v_m_bar"].is_null());
    assert!(v["max_robots"].is_null());
    assert_eq!(v["feasible"], true);
}

#[test]
fn delta_t_above_the_limit_exits_1() {
    let mut args = TABLE_5_1.to_vec();
    args.extend(["--delta-t", "180"]);
    let out = station(&args);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("delta_t_cr"), "{err}");
    // 180 − 171.305 = 8.695 s.
    assert!(err.contains("by 8.69"), "{err}");
    // The report is still printed.
    assert!(stdout(&out).contains("171.3"));

    // Same with --json: stdout parses and lists the violation.
    args.push("--json");
    let out = station(&args);
    assert_eq!(out.status.code(), Some(1));
    let v = json(&out);
    assert_eq!(v["feasible"], false);
    assert_eq!(v["violations"][0]["limit"], "delta_t_cr");
    let excess = number(&v["violations"][0], "excess");
    assert!((excess - 8.695).abs() < 0.01, "{excess}");
    assert_eq!(v["max_robots"], 6);
}

#[test]
fn charging_longer_than_delta_t_exits_1() {
    let out = station(&["capacity", "--t-ch", "30", "--delta-t", "25"]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains("t_ch 30 s exceeds delta_t 25 s by 5 s"),
        "{err}"
    );
}

#[test]
fn negative_k_e_exits_2_naming_it() {
    let out = station(&["capacity", "--k-e", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.contains("invalid --k-e: `k_e` = -1: must be finite and > 0"),
        "{err}"
    );
    assert!(stdout(&out).is_empty());
}

#[test]
fn other_invalid_parameters_exit_2_naming_them() {
    for (args, needle) in [
        (vec!["capacity", "--robots", "0"], "invalid --robots"),
        (vec!["capacity", "--t-ch", "-5"], "invalid --t-ch"),
        (vec!["capacity", "--delta-t", "0"], "invalid --delta-t"),
        (vec!["capacity", "--v-lb", "6.5"], "invalid --v-lb"),
        (vec!["capacity", "--k-b", "nan"], "invalid --k-b"),
        (
            vec!["capacity", "--model", "linear", "--e-lb", "14"],
            "invalid --e-lb",
        ),
        (
            vec!["capacity", "--k-ch", "0.5"],
            "--k-ch applies only to --model linear",
        ),
        (vec!["capacity", "--robots", "-3"], "--robots"),
    ] {
        let out = station(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
    }
}

#[test]
fn fleet_file_gives_the_heterogeneous_limit() {
    let fleet = TempFile::new(
        "fleet.toml",
        r#"
v0 = 8.1
v_lb = 7.2
t_ch = 25

[[robot]]
id = "slow"
k_e = 0.0012
k_b = 1.1911

[[robot]]
id = "fast"
k_e = 0.00195
k_b = 1.1911
v0 = 8.1

[[robot]]
id = "mid"
k_e = 0.0015
k_b = 1.1911
"#,
    );
    let out = station(&[
        "capacity",
        "--fleet",
        fleet.path(),
        "--json",
        "--delta-t",
        "150",
    ]);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    let v = json(&out);
    // Fastest discharger: T_a,full = ln(1.1911/0.2911)/0.00195 ≈ 722.5 s; (722.5 + 25)/3.
    let t_fast = (1.1911f64 / (1.1911 + 7.2 - 8.1)).ln() / 0.00195;
    let want = (t_fast + 25.0) / 3.0;
    assert!(within_0_1_percent(number(&v, "delta_t_cr"), want), "{v}");
    assert!(within_0_1_percent(number(&v, "t_a_full"), t_fast), "{v}");
    assert_eq!(v["robots"], 3);
    assert_eq!(v["neediest"], "fast");
    assert_eq!(v["slowest"], "slow");
    let per_robot = v["per_robot"].as_array().expect("per_robot list");
    assert_eq!(per_robot.len(), 3);
    for r in per_robot {
        let v_m_bar = number(r, "v_m_bar");
        assert!(v_m_bar > 7.2 && v_m_bar < 8.1, "{r}");
    }

    // The table names A and Z.
    let out = station(&["capacity", "--fleet", fleet.path()]);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    let text = stdout(&out);
    assert!(
        text.contains("A (neediest)") && text.contains("Z (slowest)"),
        "{text}"
    );
    assert!(text.contains(&format!("{want:.2}")), "{text}");

    // A separation fine for the slow robot but not for the fleet.
    let out = station(&["capacity", "--fleet", fleet.path(), "--delta-t", "300"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("delta_t_cr"), "{}", stderr(&out));
}

#[test]
fn bad_fleet_files_exit_2() {
    let unknown = TempFile::new(
        "unknown.toml",
        "v0 = 8.1\nv_lb = 7.2\nt_ch = 25\n[[robot]]\nid = \"a\"\nk_e = 0.0012\nk_b = 1.1911\nspeed = 2\n",
    );
    let out = station(&["capacity", "--fleet", unknown.path()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("speed"), "{}", stderr(&out));

    let other_v0 = TempFile::new(
        "v0.toml",
        "v0 = 8.1\nv_lb = 7.2\nt_ch = 25\n[[robot]]\nid = \"a\"\nk_e = 0.0012\nk_b = 1.1911\n\
         [[robot]]\nid = \"b\"\nk_e = 0.0012\nk_b = 1.1911\nv0 = 8.4\n",
    );
    let out = station(&["capacity", "--fleet", other_v0.path()]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.contains("common `v0`") && err.contains("robot `b`"),
        "{err}"
    );

    let bad_k_e = TempFile::new(
        "k_e.toml",
        "v0 = 8.1\nv_lb = 7.2\nt_ch = 25\n[[robot]]\nid = \"a\"\nk_e = -1\nk_b = 1.1911\n",
    );
    let out = station(&["capacity", "--fleet", bad_k_e.path()]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(err.contains("robot `a`") && err.contains("`k_e`"), "{err}");

    let empty = TempFile::new("empty.toml", "v0 = 8.1\nv_lb = 7.2\nt_ch = 25\n");
    let out = station(&["capacity", "--fleet", empty.path()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("[[robot]]"), "{}", stderr(&out));

    let out = station(&["capacity", "--fleet", "/nonexistent/homeward/fleet.toml"]);
    assert_eq!(out.status.code(), Some(2));

    // --fleet defines k_e and the robots itself.
    let out = station(&["capacity", "--fleet", empty.path(), "--k-e", "0.001"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn linear_table_4_1() {
    let out = station(&[
        "capacity", "--model", "linear", "--k-e", "0.012", "--k-ch", "0.5", "--e-max", "13.2",
        "--e-lb", "10", "--robots", "7",
    ]);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    let text = stdout(&out);
    assert!(text.contains("20.77"), "{text}");
    assert!(text.contains("6.4"), "{text}");
    assert!(text.contains("(4.32)"), "{text}");

    // Defaults are Table 4.1; JSON form.
    let out = station(&["capacity", "--model", "linear", "--json", "--delta-t", "15"]);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    let v = json(&out);
    assert_eq!(v["model"], "linear");
    assert!(within_0_1_percent(number(&v, "delta_t_cr"), 20.77), "{v}");
    assert!((number(&v, "t_ch") - 6.4).abs() < 1e-9);
    assert!(v["v_m_bar"].is_null());
    assert!(v["max_robots"].as_u64().is_some());

    // Below the recharge time: the lower end of the window (4.39).
    let out = station(&["capacity", "--model", "linear", "--delta-t", "5"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("t_ch_within_delta_t"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn help_lists_the_capacity_subcommand() {
    let out = station(&["--help"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(stdout(&out).contains("capacity"));
    let out = station(&[]);
    assert_eq!(out.status.code(), Some(2));
}
