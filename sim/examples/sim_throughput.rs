//! Simulator throughput: robot-steps per second of one run.
//!
//! `cargo run --release -p homeward-sim --example sim_throughput -- [SCENARIO] [CYCLES] [SEED]`
//! (defaults: coverage, 1, 0). No files are written.

use homeward_sim::fleet::Fleet;
use homeward_sim::scenario::Scenario;
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("coverage", String::as_str);
    let cycles: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut scenario = match Scenario::built_in(name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    scenario.cycles = cycles;
    let fleet = match Fleet::new(&scenario, seed) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let start = Instant::now();
    let mut none = |_: f64, _: u32| {};
    match fleet.run(None, false, &mut none) {
        Ok((s, _)) => {
            let wall = start.elapsed().as_secs_f64();
            println!(
                "{name}: {} robots, {:.0} s simulated, {} robot-steps in {wall:.2} s = {:.0} robot-steps/s \
                 (cycles {}, min margin {:.4} V, min separation error {:?} s, overlaps {}, fallbacks {}, relaxations {})",
                s.robots,
                s.duration,
                s.robot_steps,
                s.robot_steps as f64 / wall,
                s.cycles,
                s.min_voltage_margin,
                s.min_separation_error,
                s.station_overlaps,
                s.fallbacks,
                s.relaxations
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
