//! Swarm test 2: the Table 5.2 fleet — 7 agents, `k_e` 0.00195, `δ_t` 105 s (`δ_t,cr` 106.8 s),
//! `T_ch` 25 s, random-walk missions — run by `homeward-sim demo` (one station, seven agents and
//! seven simulated robots over Zenoh on loopback), checked on its `report.json`: no
//! `V < V_lb`, never two robots inside, consecutive arrivals at least `δ_t − tol` apart.

use std::path::PathBuf;
use std::time::Duration;

use homeward_sim::demo_report::Report;
use homeward_tests::{agent_bin, sim_bin, station_bin, unique, Child};

// ×10 with the fleet-clock periods of ×25 at 125/25 Hz (T_c 0.2 s, T_g 1 s): a CI run at ×25 on
// two cores had steady separations 4–8 s short (the documented runs: within 0.8 s), wall-clock
// jitter and start-up skew counting 2.5× more in fleet seconds there.
const SPEEDUP: f64 = 10.0;
const CONTROL_HZ: f64 = 50.0;
const GOSSIP_HZ: f64 = 10.0;

/// Stops the demo with SIGTERM (it then stops and reaps its own children) if the test fails
/// before it exits; the `Child` inside SIGKILLs whatever is left.
struct Demo(Child);

impl Drop for Demo {
    fn drop(&mut self) {
        if self.0.try_status().is_none() {
            self.0.signal("TERM");
            let _ = self.0.wait_timeout(Duration::from_secs(10));
        }
    }
}

#[test]
fn seven_agents_of_table_5_2_keep_the_guarantees() {
    // tol = 2 (T_g + T_c): T_g = 10 / 10 Hz = 1 s, T_c = 10 / 50 Hz = 0.2 s on the fleet clock,
    // so tol = 2.4 s (derivation in `SwarmSpec::tolerance` and the demo's `Tolerance`).
    let t_g = SPEEDUP / GOSSIP_HZ;
    let t_c = SPEEDUP / CONTROL_HZ;
    let tol = 2.0 * (t_g + t_c);
    let out: PathBuf = std::env::temp_dir().join(unique("demo-5-2"));
    let agent = agent_bin();
    let args: Vec<String> = [
        "demo",
        "--robots",
        "7",
        "--scenario",
        "random_walk",
        "--cycles",
        "2",
        "--speedup",
        &SPEEDUP.to_string(),
        "--control-rate",
        &CONTROL_HZ.to_string(),
        "--gossip-rate",
        &GOSSIP_HZ.to_string(),
        "--quiet",
        "--out",
        &out.to_string_lossy(),
        "--agent-bin",
        &agent.to_string_lossy(),
        "--station-bin",
        &station_bin().to_string_lossy(),
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    let mut demo = Demo(Child::spawn("demo", &sim_bin(), &args, &[]));
    // 2 cycles ≈ 2 × 745 s fleet ≈ 150 s wall at ×10; the demo gives up by itself after
    // (cycles + 2) cycles + 30 s ≈ 300 s.
    let status = demo
        .0
        .wait_timeout(Duration::from_secs(420))
        .unwrap_or_else(|| panic!("the demo did not finish:\n{}", demo.0.log_tail(40)));
    let report: Report = serde_json::from_slice(
        &std::fs::read(out.join("report.json"))
            .unwrap_or_else(|e| panic!("no report.json ({e}):\n{}", demo.0.log_tail(40))),
    )
    .expect("report.json decodes as the demo's Report");
    let (d, r) = (&report.demo, &report.summary);
    assert!(
        status.success(),
        "the demo exited with {status}:\n{}\nreport demo section: {d:?}",
        demo.0.log_tail(40)
    );
    assert_eq!(d.stopped_by, "cycles");
    assert!(d.children_reaped, "every child is gone");
    assert!(
        d.exit_codes.len() == 15 && d.exit_codes.values().all(|c| *c == Some(0)),
        "every child exited 0 on SIGTERM: {:?}",
        d.exit_codes
    );
    assert!(
        (d.tolerance.tol - tol).abs() < 1e-9,
        "the demo derives the same tol"
    );
    assert_eq!(r.robots, 7);
    assert!(r.cycles.first().copied().unwrap_or(0) >= 2);
    assert_eq!(r.runs_with_voltage_violation, 0);
    let margin = r.min_voltage_margin;
    assert!(
        margin >= 0.0,
        "a battery fell below V_lb: min V - V_lb = {margin} V"
    );
    assert_eq!(r.station_overlaps, 0, "two robots were inside at once");
    let errors = &r.separation_errors;
    assert!(errors.len() >= 6, "steady separations measured: {errors:?}");
    let worst = errors.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        worst >= -tol,
        "consecutive arrivals closer than δ_t − tol = 105 − {tol} s (tol = 2 (T_g + T_c), \
         T_g = {t_g} s, T_c = {t_c} s): errors {errors:?}"
    );
    for plot in ["sample_run.svg", "separation_errors.svg"] {
        assert!(out.join(plot).exists(), "{plot} drawn");
    }
    let _ = std::fs::remove_dir_all(&out);
}
