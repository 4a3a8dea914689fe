//! Simulator tests: determinism, the thesis's invariants on a few short seeds, and small
//! hand-checkable cases. Sized for the dev profile (homeward-common at opt-level 0): short
//! batteries (k_e scaled up) and few cycles, so that the suite stays well under a minute.

use homeward_sim::campaign::{run_campaign, CampaignConfig};
use homeward_sim::fleet::Fleet;
use homeward_sim::mission::{MissionKind, RandomWalk};
use homeward_sim::scenario::Scenario;

/// A built-in scenario with its battery sped up `speedup` times (`k_e` scaled), `δ_t` at
/// `frac` of the resulting `δ_t,cr`, and `cycles` cycles.
fn fast(name: &str, robots: usize, speedup: f64, frac: f64, cycles: u32) -> Scenario {
    let mut s = Scenario::built_in(name).expect("built-in");
    s.robots = robots;
    s.battery.k_e *= speedup;
    s.cycles = cycles;
    s.record_period = 1.0;
    let cr = s.capacity().expect("valid").delta_t_cr();
    s.delta_t = frac * cr;
    s
}

fn run(s: &Scenario, seed: u64) -> (homeward_sim::fleet::RunSummary, Vec<u8>) {
    let mut csv = Vec::new();
    let mut none = |_: f64, _: u32| {};
    let (summary, _) = Fleet::new(s, seed)
        .expect("valid scenario")
        .run(Some(&mut csv), false, &mut none)
        .expect("run");
    (summary, csv)
}

#[test]
fn same_seed_gives_identical_bytes() {
    let mut s = fast("random_walk", 4, 4.0, 0.95, 1);
    s.max_time = 60.0;
    s.truth.noise_std = 0.002;
    s.gossip.drop_rate = 0.1;
    s.gossip.delay = 0.3;
    let (a, csv_a) = run(&s, 11);
    let (b, csv_b) = run(&s, 11);
    assert!(!csv_a.is_empty());
    assert_eq!(csv_a, csv_b, "same seed, different CSV");
    assert_eq!(
        serde_json::to_string(&a).expect("json"),
        serde_json::to_string(&b).expect("json")
    );
    let (_, csv_c) = run(&s, 12);
    assert_ne!(csv_a, csv_c, "different seeds gave the same run");
}

#[test]
fn campaign_results_do_not_depend_on_the_thread_count() {
    let mut s = fast("coverage", 3, 4.0, 0.95, 1);
    s.max_time = 40.0;
    let cfg = |threads| CampaignConfig {
        scenarios: vec![s.clone()],
        seeds: vec![1, 2, 3],
        out: None,
        threads,
        csv: false,
    };
    let none = |_: homeward_sim::campaign::Progress<'_>| {};
    let one = run_campaign(&cfg(1), &none).expect("campaign");
    let two = run_campaign(&cfg(2), &none).expect("campaign");
    let strip = |mut s: homeward_sim::campaign::ScenarioSummary| {
        s.timing.run_seconds = 0.0;
        s.timing.robot_steps_per_second = 0.0;
        serde_json::to_string(&s).expect("json")
    };
    assert_eq!(
        strip(one.summaries[0].clone()),
        strip(two.summaries[0].clone())
    );
}

/// The thesis's claims (section 5.7) on a few seeds: no V < V_lb, never two robots inside,
/// consecutive arrivals after the first cycle at least δ_t − 1 % apart.
fn assert_claims(s: &Scenario, seeds: std::ops::Range<u64>) {
    for seed in seeds {
        let (r, _) = run(s, seed);
        assert!(
            r.completed,
            "{} seed {seed}: only {} cycles",
            s.name, r.cycles
        );
        assert!(
            !r.voltage_violation,
            "{} seed {seed}: V < V_lb (margin {})",
            s.name, r.min_voltage_margin
        );
        assert_eq!(r.station_overlaps, 0, "{} seed {seed}: overlap", s.name);
        assert!(!r.separation_errors.is_empty());
        let worst = r.min_separation_error.expect("pairs after the first cycle");
        assert!(
            worst >= -0.01 * s.delta_t,
            "{} seed {seed}: separation error {worst} s below -1 % of {} s",
            s.name,
            s.delta_t
        );
    }
}

#[test]
fn coverage_keeps_the_invariants() {
    assert_claims(&fast("coverage", 4, 4.0, 0.96, 2), 0..2);
}

/// With the agent's default `β_s` = 0.1 the random walk's arrivals jitter by a few seconds
/// (the robot lingers near the station with `h_s` small and enters early, Lemma 8), and
/// separations fall 2–3 % below `δ_t`; `β_s` = 0.5 removes it (see the report of issue 3).
#[test]
fn random_walk_keeps_the_invariants() {
    let mut s = fast("random_walk", 4, 2.0, 0.96, 2);
    s.agent.gains.beta_s = 0.5;
    assert_claims(&s, 0..2);
}

/// One robot, one cycle: it arrives when its voltage has fallen to (just about) `V_m`, so the
/// arrival time is (5.20) evaluated at the arrival voltage, within a control period; it is never
/// later than (5.20) at `V_m`, and the early part is what Lemma 8 allows for `β_s` (measured:
/// 2.5 s with the default `β_s` = 0.1; 0.3 s with `β_s` = 1).
#[test]
fn one_robot_arrives_at_the_predicted_time() {
    for (beta_s, early) in [(0.1, 3.0), (1.0, 0.5)] {
        let mut s = Scenario::built_in("coverage").expect("built-in");
        s.robots = 1;
        s.cycles = 1;
        s.record_period = 0.0;
        s.agent.gains.beta_s = beta_s;
        let v_m = s.initial_v_ms().expect("valid")[0];
        let model = s.model().expect("valid");
        let (r, _) = run(&s, 5);
        assert_eq!(r.arrivals.len(), 1);
        let a = r.arrivals[0];
        // (5.20) from V0 down to the voltage on entry: exact for the exact plant.
        let at_entry = model.arrival_time(model.v0(), a.voltage);
        assert!(
            (a.t - at_entry).abs() <= s.dt + 1e-9,
            "arrived at {} s, (5.20) at the entry voltage gives {at_entry} s",
            a.t
        );
        let predicted = model.arrival_time(model.v0(), v_m);
        assert!(a.t <= predicted + s.dt, "late: {} s > {predicted} s", a.t);
        assert!(
            predicted - a.t <= early,
            "beta_s {beta_s}: {} s early",
            predicted - a.t
        );
        assert!(
            a.voltage >= s.battery.v_lb,
            "arrived below V_lb: {}",
            a.voltage
        );
        // One charge: held T_ch, swapped.
        assert_eq!(r.charges, vec![1]);
        assert!(r.separations.is_empty());
    }
}

#[test]
fn random_walk_with_obstacles_places_nine_cylinders_clear_of_the_station() {
    let s = Scenario::built_in("random_walk_obstacles").expect("built-in");
    let f = Fleet::new(&s, 3).expect("valid");
    assert_eq!(f.obstacles().len(), 9);
    for o in f.obstacles() {
        assert_eq!(o.radius, 0.15);
        assert!(o.center().norm() > s.mission.station.delta_safe + o.radius);
        assert!(s.arena.contains(o.center(), o.radius));
    }
    for (p, v) in f.robots() {
        assert_eq!(v, s.battery.v0);
        assert!(f
            .obstacles()
            .iter()
            .all(|o| (o.center() - p).norm() > o.radius));
    }
    assert!(matches!(
        s.mission.kind,
        MissionKind::RandomWalk(RandomWalk { .. })
    ));
}

#[test]
fn unicycle_robots_run_the_same_missions() {
    let mut s = fast("random_walk", 3, 4.0, 0.95, 1);
    s.body.kinematics = homeward_sim::plant::Kinematics::Unicycle { handle: 0.05 };
    s.max_time = 100.0;
    let (r, csv) = run(&s, 2);
    assert!(r.steps > 900);
    assert!(!csv.is_empty());
    assert!(!r.voltage_violation);
}

#[test]
fn differential_drive_robots_run_on_their_motor_driven_batteries() {
    let mut s = fast("random_walk", 3, 4.0, 0.95, 1);
    s.body.kinematics = homeward_sim::plant::Kinematics::differential_drive(0.05);
    s.max_time = 30.0;
    let (r, _) = run(&s, 2);
    assert!(r.steps >= 299, "{}", r.steps);
    // The voltage is Appendix A's battery drained by the motor currents: it falls.
    let v0 = s.battery.v0;
    let margin_at_start = v0 - s.battery.v_lb;
    assert!(
        r.min_voltage_margin < margin_at_start,
        "{}",
        r.min_voltage_margin
    );
    assert!(r.min_voltage_margin.is_finite() && !r.voltage_violation);
}

#[test]
fn motor_driven_robots_leave_the_station_once_charged_though_their_packs_sag() {
    // The random walk at 4× Table 5.2's drain, the drive's pack scaled to match; leaving the
    // station, each robot's start-up current sags its pack below V0 − charged_tolerance.
    let mut s = fast("random_walk", 3, 4.0, 0.95, 2);
    s.body.kinematics = homeward_sim::plant::Kinematics::DifferentialDrive {
        handle: 0.1,
        plant: homeward_sim::drive::settings::DriveSettings {
            capacity_scale: 0.125,
            ..homeward_sim::drive::settings::DriveSettings::APPENDIX_A
        },
    };
    s.record_period = 0.0;
    let (r, _) = run(&s, 1);
    // Every robot completes both charges: none is held in a station that no longer charges it.
    assert!(r.completed, "{:?} after {} s", r.charges, r.duration);
    assert!(r.charges.iter().all(|&c| c >= 2), "{:?}", r.charges);
    assert_eq!(r.station_overlaps, 0);
}
