//! Debug helper: print the arrivals and separations of one run.
//!
//! `cargo run --release -p homeward-common --example sim_debug -- SCENARIO CYCLES SEED`
use homeward_sim::fleet::Fleet;
use homeward_sim::scenario::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut s = Scenario::built_in(args.first().map_or("coverage", String::as_str))?;
    s.cycles = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(2);
    if let Some(patch) = args.get(3) {
        // A JSON merge of top-level sections, e.g. '{"mission": {...}}'.
        let mut v = serde_json::to_value(&s)?;
        let p: serde_json::Value = serde_json::from_str(patch)?;
        if let (Some(o), Some(po)) = (v.as_object_mut(), p.as_object()) {
            for (k, pv) in po {
                o.insert(k.clone(), pv.clone());
            }
        }
        s = serde_json::from_value(v)?;
    }
    let seed = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(0);
    let mut none = |_: f64, _: u32| {};
    let (r, _) = Fleet::new(&s, seed)?.run(None, false, &mut none)?;
    for a in &r.arrivals {
        println!(
            "arrival t={:9.1} robot={} V={:.5} V_m={:.5}",
            a.t, a.robot, a.voltage, a.v_m
        );
    }
    for p in &r.separations {
        println!(
            "sep t={:9.1} {}->{} sep={:8.2} err={:8.2} first={}",
            p.t, p.earlier, p.later, p.separation, p.error, p.first_cycle
        );
    }
    println!(
        "relaxation stages {:?} returning {}",
        r.relaxation_stages, r.relaxations_returning
    );
    println!(
        "relaxations {} fallbacks {} modified {} steps {}",
        r.relaxations, r.fallbacks, r.modified, r.robot_steps
    );
    Ok(())
}
