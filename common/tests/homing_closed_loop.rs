//! FW2 in closed loop: a robot explores away from the station on a fixed planner path and the
//! homing filter brings it back inside its energy budget (Theorems 6–9).

use homeward_common::cbf::ChargingStation;
use homeward_common::homing::{
    Admission, Homing, HomingInput, HomingParams, HomingSettings, RobotModel,
};
use homeward_common::path::TurningReserve;
use homeward_common::power::{PowerModel, UnicyclePower};
use homeward_common::unicycle::{HandleMap, Pose};
use homeward_common::Vec2;
use proptest::prelude::*;

const DT: f64 = 0.05;

fn params(robot: RobotModel, e_nom: f64, v_r: f64) -> HomingParams {
    let d = HomingParams::default();
    HomingParams {
        settings: HomingSettings {
            e_nom,
            v_r,
            robot,
            ..d.settings
        },
        station: ChargingStation {
            center: Vec2::zeros(),
            radius: 1.0,
        },
        ..d
    }
}

fn single_integrator() -> RobotModel {
    RobotModel::SingleIntegrator {
        power: UnicyclePower::default().linear(),
    }
}

/// What a run saw.
#[derive(Debug)]
struct Run {
    min_h_e: f64,
    /// J, `E_nom − E` when the robot first entered the charging region after leaving it.
    eoa: Option<f64>,
    max_s: f64,
    fallbacks: u64,
}

/// Explore with `nominal` (a function of position) from `start`, with the planner's fixed
/// waypoints `rest` (after the robot) offered once at the start, until arrival or `t_max`.
fn run_single_integrator(
    p: HomingParams,
    start: Vec2,
    rest: &[Vec2],
    nominal: impl Fn(Vec2) -> Vec2,
    t_max: f64,
) -> Run {
    let power = p.settings.robot.linear();
    let mut homing = Homing::new(p, start).expect("valid test input");
    let mut offered = vec![start];
    offered.extend_from_slice(rest);
    assert_eq!(
        homing.offer(&offered, start, 0.0, power.power(0.5)),
        Admission::Admitted
    );
    let (mut x, mut energy, mut last_power) = (start, 0.0, power.power(0.0));
    let mut run = Run {
        min_h_e: f64::INFINITY,
        eoa: None,
        max_s: 0.0,
        fallbacks: 0,
    };
    let mut left = !homing.arrived(x);
    let mut t = 0.0;
    while t < t_max {
        let step = homing.step(
            &HomingInput {
                position: x,
                energy,
                power: last_power,
                nominal: nominal(x),
                heading: None,
            },
            DT,
        );
        run.min_h_e = run.min_h_e.min(step.h_e);
        run.max_s = run.max_s.max(step.s);
        let u = Vec2::new(step.u[0], step.u[1]);
        last_power = power.power(u.norm());
        energy += last_power * DT;
        x += u * DT;
        t += DT;
        if !homing.arrived(x) {
            left = true;
        } else if left {
            run.eoa = Some(p.settings.e_nom - energy);
            break;
        }
    }
    run.fallbacks = homing.counters().fallbacks;
    run
}

#[test]
fn single_robot_on_a_fixed_path_returns_inside_its_budget() {
    let p = params(single_integrator(), 4000.0, 0.5);
    let rest = [Vec2::new(6.0, 6.0), Vec2::new(6.0, 0.0), Vec2::zeros()];
    let away = Vec2::new(-0.2, 0.6);
    let run = run_single_integrator(p, Vec2::new(6.0, 7.0), &rest, |_| away, 400.0);
    let eoa = run.eoa.expect("the robot came home");
    assert!(
        run.min_h_e >= -1e-6 * p.settings.e_nom,
        "h_e fell to {}",
        run.min_h_e
    );
    assert!(eoa >= 0.0, "arrived with {eoa} J over the budget");
    assert!(
        eoa <= 0.02 * p.settings.e_nom,
        "arrived with {eoa} J unused"
    );
    assert!(run.max_s > 0.9, "the reference did go home");
    assert_eq!(run.fallbacks, 0);
}

#[test]
fn admission_refuses_a_path_that_would_break_h_e_and_extends_by_spc() {
    let p = params(single_integrator(), 2000.0, 0.5);
    let start = Vec2::new(5.0, 0.0);
    let mut homing = Homing::new(p, start).expect("valid test input");
    let per_metre = p.settings.robot.linear().per_metre(p.settings.v_r);
    // 1500 J consumed: the straight 5 m home needs ≈ 5·88 J, a 30 m detour ≈ 2600 J.
    let energy = 1500.0;
    let detour = [
        start,
        Vec2::new(5.0, 15.0),
        Vec2::new(0.0, 15.0),
        Vec2::zeros(),
    ];
    let before = homing
        .path()
        .expect("valid test input")
        .waypoints()
        .to_vec();
    let admission = homing.offer(&detour, start, energy, p.settings.robot.linear().power(0.5));
    let Admission::Sequential { h_e } = admission else {
        panic!("admitted a path that breaks h_e: {admission:?}");
    };
    assert!(h_e < 0.0);
    let after = homing.path().expect("valid test input");
    assert_eq!(after.waypoints().len(), before.len() + 1);
    assert!((after.length() - 5.0).abs() < 1e-12, "SPC kept the length");
    // A short enough path is admitted.
    let short = [start, Vec2::new(2.0, 1.0), Vec2::zeros()];
    assert!(p.settings.e_nom - energy - per_metre * (5.5 - p.delta_m()) > 0.0);
    assert_eq!(
        homing.offer(&short, start, energy, p.settings.robot.linear().power(0.5)),
        Admission::Admitted
    );
    assert_eq!(homing.counters().sequential, 1);
}

/// A robot with 600 J left of `e_nom` (having used `e_nom − 600`) whose reference has
/// started home: the path froze.
fn frozen_homing(readmit: bool, e_nom: f64) -> (Homing, Vec2) {
    let mut p = params(single_integrator(), e_nom, 0.5);
    p.settings.readmit = readmit;
    let start = Vec2::new(8.0, 0.0);
    let mut homing = Homing::new(p, start).expect("valid test input");
    // Little energy left: the reference must move at once.
    let mut x = start;
    for _ in 0..100 {
        let step = homing.step(
            &HomingInput {
                position: x,
                energy: e_nom - 600.0,
                power: 40.0,
                nominal: Vec2::new(0.5, 0.0),
                heading: None,
            },
            DT,
        );
        x += Vec2::new(step.u[0], step.u[1]) * DT;
    }
    assert!(homing.frozen());
    (homing, x)
}

#[test]
fn frozen_paths_refuse_new_plans() {
    // The thesis's rule (6.38): frozen until the station.
    let (mut homing, x) = frozen_homing(false, 600.0);
    let plan = [x, Vec2::new(4.0, 3.0), Vec2::zeros()];
    assert_eq!(homing.offer(&plan, x, 0.0, 40.0), Admission::Frozen);
    assert_eq!(homing.counters().frozen_refusals, 1);
}

#[test]
fn a_frozen_path_is_replaced_only_by_a_plan_well_inside_the_budget() {
    let (mut homing, x) = frozen_homing(true, 2000.0);
    let p = *homing.params();
    let per_metre = p.settings.robot.linear().per_metre(p.settings.v_r);
    // h_e at s = 0 of the straight plan from here, with `used` joules spent.
    let plan = [x, Vec2::zeros()];
    let h_e = |used: f64| p.settings.e_nom - used - per_metre * (x.norm() - p.delta_m());
    // As the robot is: the fresh plan is within 100 J of the margin, the path stays frozen.
    assert!(h_e(1400.0) - p.settings.energy_margin < 100.0);
    assert_eq!(homing.offer(&plan, x, 1400.0, 40.0), Admission::Frozen);
    assert!(homing.frozen());
    // With 1 kJ more (a corrected energy estimate): the plan replaces the path and the
    // reference goes back to the robot.
    match homing.offer(&plan, x, 400.0, 40.0) {
        Admission::Readmitted { h_e: got } => assert!((got - h_e(400.0)).abs() < 1e-6),
        other => panic!("expected a readmission, got {other:?}"),
    }
    assert_eq!(homing.s(), 0.0);
    assert!(!homing.frozen());
    assert_eq!(homing.counters().readmitted, 1);
}

#[test]
fn unicycle_reaches_the_station_inside_its_budget() {
    let power = UnicyclePower::default();
    let map = HandleMap::default();
    let p = params(
        RobotModel::Unicycle {
            power,
            reserve: TurningReserve {
                handle: map.handle,
                ..TurningReserve::default()
            },
        },
        5000.0,
        0.4,
    );
    let mut pose = Pose {
        centre: Vec2::new(7.0, 6.0),
        heading: 1.0,
    };
    let start = pose.handle_point(map.handle);
    let mut homing = Homing::new(p, start).expect("valid test input");
    let plan = [
        start,
        Vec2::new(8.0, 8.0),
        Vec2::new(8.0, 1.0),
        Vec2::new(2.0, 2.0),
        Vec2::zeros(),
    ];
    assert_eq!(
        homing.offer(&plan, start, 0.0, power.power(0.5, 0.0)),
        Admission::Admitted
    );
    let (mut energy, mut last_power, mut min_h_e) = (0.0, power.power(0.0, 0.0), f64::INFINITY);
    let mut eoa = None;
    let mut t = 0.0;
    while t < 600.0 {
        let x = pose.handle_point(map.handle);
        // The mission circles away from home.
        let nominal = 0.5 * Vec2::new(-(x.y - 8.0), x.x - 8.0).normalize();
        let step = homing.step(
            &HomingInput {
                position: x,
                energy,
                power: last_power,
                nominal,
                heading: Some(pose.heading),
            },
            DT,
        );
        min_h_e = min_h_e.min(step.h_e);
        let (v, w) = map.inputs(pose.heading, Vec2::new(step.u[0], step.u[1]));
        last_power = power.power(v, w);
        energy += last_power * DT;
        pose.advance(v, w, DT);
        t += DT;
        if homing.arrived(pose.handle_point(map.handle)) {
            eoa = Some(p.settings.e_nom - energy);
            break;
        }
    }
    let eoa = eoa.expect("the unicycle came home");
    assert!(
        eoa >= 0.0,
        "arrived {eoa} J over budget (min h_e {min_h_e})"
    );
    assert!(
        eoa <= 0.05 * p.settings.e_nom,
        "arrived with {eoa} J unused"
    );
    assert!(min_h_e >= -0.01 * p.settings.e_nom, "h_e fell to {min_h_e}");
}

#[test]
fn unstable_return_speeds_are_refused_with_the_limit() {
    let p = params(single_integrator(), 4000.0, 0.95);
    let err = Homing::new(p, Vec2::new(3.0, 0.0)).expect_err("refused");
    assert!(err.to_string().contains("Lemma 12"), "{err}");
    let mut p = params(single_integrator(), 4000.0, 0.5);
    p.settings.tracking = 1.5;
    let err = Homing::new(p, Vec2::new(3.0, 0.0)).expect_err("refused");
    assert!(err.to_string().contains("tracking"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, .. ProptestConfig::default() })]

    /// Whatever the direction the mission pulls in and the path's shape, the barrier stays
    /// non-negative and the robot comes home within its budget.
    #[test]
    fn barrier_stays_non_negative_in_closed_loop(
        heading in 0.0..std::f64::consts::TAU,
        corner in (-8.0..8.0f64, -8.0..8.0f64),
        v_r in 0.2..0.8f64,
    ) {
        let p = params(
            RobotModel::SingleIntegrator { power: PowerModel::new(21.234, 31.4578, 27.8126).expect("valid test input") },
            2500.0,
            v_r,
        );
        let start = Vec2::new(4.0, 3.0);
        let rest = [Vec2::new(corner.0, corner.1), Vec2::zeros()];
        // The claim is about robots that start in the safe set: a path home longer than the
        // budget allows is refused by (6.47a), and such a case proves nothing here.
        let mut probe = Homing::new(p, start).expect("valid test input");
        let plan = [start, rest[0], rest[1]];
        prop_assume!(
            probe.offer(&plan, start, 0.0, p.settings.robot.linear().power(0.5)) == Admission::Admitted
        );
        let away = 0.6 * Vec2::new(heading.cos(), heading.sin());
        let run = run_single_integrator(p, start, &rest, |_| away, 600.0);
        prop_assert!(run.min_h_e >= -1e-6 * p.settings.e_nom, "h_e fell to {}", run.min_h_e);
        let eoa = run.eoa.expect("came home");
        prop_assert!(eoa >= 0.0, "{} J over budget", -eoa);
    }
}

#[test]
fn on_the_way_home_the_robot_follows_the_reference_not_the_mission() {
    use homeward_common::homing::ReturnNominal;
    let start = Vec2::new(8.0, 0.0);
    let mut runs = Vec::new();
    for return_nominal in [ReturnNominal::Reference, ReturnNominal::Mission] {
        let mut p = params(single_integrator(), 1500.0, 0.5);
        p.settings.return_nominal = return_nominal;
        let mut homing = Homing::new(p, start).expect("valid");
        let (mut x, mut energy, mut sideways) = (start, 0.0, 0.0f64);
        let power = p.settings.robot.linear();
        for _ in 0..2000 {
            // The mission pulls sideways, across the straight path home.
            let step = homing.step(
                &HomingInput {
                    position: x,
                    energy,
                    power: power.power(0.5),
                    nominal: Vec2::new(0.0, 0.5),
                    heading: None,
                },
                DT,
            );
            let u = Vec2::new(step.u[0], step.u[1]);
            if step.frozen && x.norm() > p.station.radius {
                // Across the straight line home (the station is at the origin).
                let home = -x / x.norm();
                sideways = sideways.max((u.x * home.y - u.y * home.x).abs());
            }
            energy += power.power(u.norm()) * DT;
            x += u * DT;
            if homing.arrived(x) && step.frozen {
                break;
            }
        }
        assert!(homing.arrived(x), "{return_nominal:?}: came home");
        runs.push((sideways, p.settings.e_nom - energy));
    }
    let ((ref_side, ref_eoa), (mission_side, mission_eoa)) = (runs[0], runs[1]);
    assert!(
        ref_side < 0.1,
        "following the reference: {ref_side} m/s sideways"
    );
    assert!(
        mission_side > 0.2,
        "keeping u_nom: {mission_side} m/s sideways"
    );
    assert!(
        ref_eoa >= 0.0 && mission_eoa >= 0.0,
        "{ref_eoa} {mission_eoa}"
    );
}
