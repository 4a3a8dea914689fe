use super::*;
use homeward_common::battery::TABLE_5_1;
use homeward_transport::config::Validate as _;

fn config() -> RobotConfig {
    RobotConfig {
        start: Some([2.0, 0.0]),
        ..RobotConfig::default()
    }
}

fn command(stamp: f64, valid_until: f64, u: [f64; 2]) -> Vec<u8> {
    wire::encode_json(&Command {
        stamp,
        telemetry_stamp: Some(stamp),
        valid_until,
        u,
        v: None,
        omega: None,
        mode: CommandMode::Filtered,
    })
    .expect("valid command")
}

fn x(sim: &RobotSim, now: f64) -> f64 {
    sim.status(now).position[0]
}

#[test]
fn without_a_command_the_base_stands_still_and_the_battery_runs_down() {
    let mut sim = RobotSim::new(&config()).expect("valid");
    let (_, t0) = sim.tick(0.0).expect("tick");
    let (_, t1) = sim.tick(10.0).expect("tick");
    assert_eq!(t0.position, t1.position);
    let model = TABLE_5_1.battery();
    assert_eq!(t1.voltage, Some(model.discharge(8.1, 10.0)));
    assert_eq!(t1.stamp, 10.0);
    assert_eq!(sim.status(10.0).counters.idle_ticks, 2);
}

#[test]
fn a_command_holds_until_valid_until_then_the_base_stops() {
    let mut sim = RobotSim::new(&config()).expect("valid");
    sim.tick(0.0).expect("tick");
    sim.on_command(&command(0.0, 1.5, [0.1, 0.0]))
        .expect("accepted");
    sim.tick(1.0).expect("tick");
    assert!((x(&sim, 1.0) - 2.1).abs() < 1e-12);
    // Expires half-way through the next tick: half a tick of motion, then standstill.
    sim.tick(2.0).expect("tick");
    assert!((x(&sim, 2.0) - 2.15).abs() < 1e-12, "{}", x(&sim, 2.0));
    sim.tick(3.0).expect("tick");
    assert!((x(&sim, 3.0) - 2.15).abs() < 1e-12);
    let s = sim.status(3.0);
    assert_eq!(s.counters.expirations, 1);
    assert_eq!(s.counters.expired_ticks, 2);
    assert!(s.command.is_some_and(|c| !c.valid));
    // A fresh command moves it again.
    sim.on_command(&command(3.0, 5.0, [0.0, 0.2]))
        .expect("accepted");
    sim.tick(4.0).expect("tick");
    assert!((sim.status(4.0).position[1] - 0.2).abs() < 1e-12);
}

#[test]
fn stale_and_malformed_commands_are_refused_and_counted() {
    let mut sim = RobotSim::new(&config()).expect("valid");
    sim.tick(0.0).expect("tick");
    sim.on_command(&command(5.0, 9.0, [0.1, 0.0]))
        .expect("accepted");
    assert_eq!(
        sim.on_command(&command(4.0, 9.0, [-0.3, 0.0])),
        Err("out_of_order")
    );
    assert_eq!(sim.on_command(b"{\"stamp\": 1}"), Err("malformed"));
    assert_eq!(
        sim.on_command(&command(6.0, 9.0, [0.1, 0.0])[..10]),
        Err("malformed")
    );
    let s = sim.status(5.0);
    assert_eq!(s.counters.refused.get("out_of_order"), Some(&1));
    assert_eq!(s.counters.refused.get("malformed"), Some(&2));
    assert_eq!(s.command.map(|c| c.stamp), Some(5.0), "the good one stays");
}

#[test]
fn the_dock_holds_for_t_ch_then_swaps_the_battery() {
    let mut sim = RobotSim::new(&RobotConfig {
        start: Some([0.5, 0.0]),
        ..RobotConfig::default()
    })
    .expect("valid");
    sim.tick(0.0).expect("tick");
    sim.on_command(&command(0.0, 100.0, [-0.3, 0.0]))
        .expect("accepted");
    let mut t = 0.0;
    while !sim.status(t).docked {
        t += 0.1;
        sim.tick(t).expect("tick");
        assert!(t < 5.0, "never docked");
    }
    let docked_at = t;
    let v_docked = sim.status(t).voltage.expect("voltage plant");
    while t < docked_at + 24.9 {
        t += 0.1;
        sim.tick(t).expect("tick");
    }
    let s = sim.status(t);
    assert!(s.docked && s.charges == 0, "held for T_ch = 25 s");
    assert_eq!(
        s.voltage,
        Some(v_docked),
        "docked robots run on the station"
    );
    for _ in 0..3 {
        t += 0.1;
        sim.tick(t).expect("tick");
    }
    let s = sim.status(t);
    assert_eq!(s.charges, 1);
    // Swapped to 8.1 V, then discharging again off the dock for at most 0.3 s.
    let v = s.voltage.expect("voltage plant");
    assert!(v <= 8.1 && v > 8.1 - 0.0012 * 1.1911 * 0.31, "{v}");
    assert!(s.min_voltage.is_some_and(|m| m < v_docked + 1e-12));
}

#[test]
fn the_energy_plant_reports_energy_and_power() {
    let mut sim = RobotSim::new(&RobotConfig {
        plant: PlantKind::Energy,
        start: Some([2.0, 0.0]),
        ..RobotConfig::default()
    })
    .expect("valid");
    sim.tick(0.0).expect("tick");
    sim.on_command(&command(0.0, 10.0, [0.2, 0.0]))
        .expect("accepted");
    let (_, t) = sim.tick(1.0).expect("tick");
    assert_eq!(t.voltage, None);
    let (e, p) = (t.energy.expect("energy"), t.power.expect("power"));
    assert!(
        p > 21.0 && (e - p).abs() < 1e-9,
        "E = ∫P dt over 1 s: {e} J, {p} W"
    );
    assert!(t.heading.is_some(), "the default power model is a unicycle");
}

#[test]
fn the_linear_plant_charges_in_place_and_obeys_the_command_while_it_charges() {
    let cfg = RobotConfig {
        plant: PlantKind::Linear,
        start: Some([1.0, 0.0]),
        initial_voltage: Some(11.0),
        ..RobotConfig::default()
    };
    cfg.validate().expect("valid");
    let b = homeward_common::battery::TABLE_4_1;
    let mut sim = RobotSim::new(&cfg).expect("valid");
    sim.tick(0.0).expect("tick");
    // Outside: −k_e, the base standing still without a command.
    let (_, t) = sim.tick(10.0).expect("tick");
    assert!((t.voltage.expect("E") - (11.0 - 10.0 * b.k_e())).abs() < 1e-12);
    // Driven into the region (radius 0.3) at 0.1 m/s for 10 s: x = 0.
    sim.on_command(&command(10.0, 100.0, [-0.1, 0.0]))
        .expect("accepted");
    sim.tick(20.0).expect("tick");
    assert!(x(&sim, 20.0).abs() < 1e-9);
    // Inside, still moving as told (no dock), charging at k_ch.
    let e0 = sim.status(20.0).voltage.expect("E");
    sim.on_command(&command(20.0, 100.0, [0.01, 0.0]))
        .expect("accepted");
    let (_, t) = sim.tick(22.0).expect("tick");
    assert!((t.voltage.expect("E") - (e0 + 2.0 * b.k_ch())).abs() < 1e-9);
    assert!(
        (x(&sim, 22.0) - 0.02).abs() < 1e-9,
        "it moves while charging"
    );
    let st = sim.status(22.0);
    assert!(!st.docked);
    assert_eq!(st.charges, 0, "still inside");
    // Out again: one visit completed.
    sim.on_command(&command(22.0, 100.0, [0.2, 0.0]))
        .expect("accepted");
    sim.tick(25.0).expect("tick");
    let st = sim.status(25.0);
    assert_eq!(st.charges, 1);
    assert!(st.min_voltage.expect("min E") < 11.0);
    // A start above E_max and a differential drive are refused.
    let high = RobotConfig {
        initial_voltage: Some(13.3),
        ..cfg.clone()
    };
    assert!(high.validate().is_err());
    let drive = RobotConfig {
        kinematics: crate::plant::Kinematics::differential_drive(0.05),
        ..cfg
    };
    assert!(drive.validate().is_err());
}
