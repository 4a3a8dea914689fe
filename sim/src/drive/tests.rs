//! Tests of the drive plant: steady states against (A.2)/(A.9)/(A.14), the battery's modes
//! against (A.15)/(A.16), rest, the integrator's stability, and the Figure A.1 study.

use nalgebra::{Complex, Matrix2, Matrix4, Vector2};

use super::battery::{BatteryState, TwoCapacitorParams, CHOSEN_INITIAL_VOLTAGE};
use super::motor::{self, DriveParams, RobotState};
use super::study::{self, RoundedSquare, StudyConfig, CHOSEN_I_MAX};
use super::{battery_step, DriveError, DrivePlant, DEFAULT_STEP_SHARE};

const P: DriveParams = DriveParams::APPENDIX_A;
const B: TwoCapacitorParams = TwoCapacitorParams::TABLE_A2;

fn plant(handle: f64, heading: f64) -> DrivePlant {
    DrivePlant::new(
        P,
        B,
        handle,
        RobotState::at_rest(Vector2::new(1.0, -2.0), heading),
        BatteryState::charged(CHOSEN_INITIAL_VOLTAGE),
    )
    .expect("valid plant")
}

fn run(plant: &mut DrivePlant, u: Vector2<f64>, seconds: f64, dt: f64) {
    let steps = (seconds / dt).round() as u64;
    for _ in 0..steps {
        plant.step(&u, dt).expect("step");
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

#[test]
fn straight_motion_settles_at_the_a2_demand_less_the_p_droop_and_obeys_a9() {
    let heading: f64 = 0.6;
    let mut p = plant(0.1, heading);
    let u = 0.5 * Vector2::new(heading.cos(), heading.sin());
    let dt = p.default_step();
    // Many of the slowest mode's ~0.24 s time constants.
    run(&mut p, u, 6.0, dt);
    let r = *p.robot();
    let demand = motor::wheel_speed_demand(&P, r.heading, 0.1, &u);
    // Straight: the heading has not moved and both wheels agree.
    assert!((r.heading - heading).abs() < 1e-9, "{}", r.heading);
    assert!(close(r.wheel_speeds.x, r.wheel_speeds.y, 1e-9));
    // A P loop settles at droop × η_d, droop = K_t/(νΓ) from (A.9) and (A.12).
    for i in 0..2 {
        assert!(
            close(r.wheel_speeds[i], P.droop() * demand[i], 1e-6),
            "{} vs {}",
            r.wheel_speeds[i],
            P.droop() * demand[i]
        );
        assert!(close(
            r.wheel_speeds[i] / r.currents[i],
            P.speed_per_current(),
            1e-6
        ));
    }
    assert!(P.droop() > 0.95 && P.droop() < 1.0, "{}", P.droop());
    // The currents settle too: İ ≈ 0, so V = K_w η + R I.
    let volts = p.armature_voltage(&u);
    let back = P.k_w * r.wheel_speeds + P.resistance * r.currents;
    assert!(
        (volts - back).norm() < 1e-6 * volts.norm(),
        "{volts:?} {back:?}"
    );
}

#[test]
fn commanded_at_the_a14_speed_bound_the_robot_draws_i_max() {
    let cfg = StudyConfig::default();
    let limit = study::straight_at_limit(&cfg).expect("run");
    assert!(
        close(limit.measured_current_norm, CHOSEN_I_MAX, 1e-6),
        "{limit:?}"
    );
    assert!(close(
        limit.measured_speed_per_current,
        P.speed_per_current(),
        1e-6
    ));
    assert!(close(
        limit.measured_speed,
        limit.droop * limit.speed_bound,
        1e-6
    ));
    // Both motors at I_max/√2, so I_t = √2 I_max and dV_o/dt is the dominant mode's.
    let rate = B.output_rate_per_limit_amp() * CHOSEN_I_MAX;
    assert!(
        close(limit.measured_voltage_rate, rate, 1e-3),
        "{limit:?} vs {rate}"
    );
}

#[test]
fn constant_current_drains_z1_at_the_a16_rate() {
    let i_max = CHOSEN_I_MAX;
    let i_t = std::f64::consts::SQRT_2 * i_max;
    let mut b = BatteryState::charged(CHOSEN_INITIAL_VOLTAGE);
    let z0 = b.modal(&B).expect("invertible")[0];
    let (dt, seconds) = (1e-3, 20.0);
    for _ in 0..(seconds / dt) as u64 {
        b = battery_step(&b, &B, i_t, dt);
    }
    let z = b.modal(&B).expect("invertible");
    let predicted = B.z1_rate_at_limit(i_max);
    assert!(close((z[0] - z0) / seconds, predicted, 1e-9), "{z:?}");
    assert!(close(predicted, -2.0 * i_max / (B.c_b + B.c_c), 1e-12));
    // The fast mode has settled (λ ≈ −17 /s); the output then falls at ż₁/√2.
    let b1 = battery_step(&b, &B, i_t, dt);
    let rate = (b1.output_voltage(&B, i_t) - b.output_voltage(&B, i_t)) / dt;
    assert!(
        close(rate, predicted / std::f64::consts::SQRT_2, 1e-6),
        "{rate}"
    );
    // (A.18)'s k_e, as printed, is twice the dominant mode's output rate (and negative).
    assert!(close(
        B.k_e_as_printed(),
        2.0 * B.output_rate_per_limit_amp(),
        1e-12
    ));
    assert!(close(
        B.k_e_as_printed(),
        -2.0 * 2f64.sqrt() / (B.c_b + B.c_c),
        1e-12
    ));
}

#[test]
fn at_rest_with_no_command_nothing_moves_and_nothing_drains() {
    let mut p = plant(0.1, 1.1);
    let before = p;
    let dt = p.default_step();
    run(&mut p, Vector2::zeros(), 2.0, dt);
    assert_eq!(p.robot(), before.robot());
    assert_eq!(p.battery(), before.battery());
    assert_eq!(p.output_voltage(), CHOSEN_INITIAL_VOLTAGE);
    assert_eq!(p.total_current(), 0.0);
}

/// The linearised straight-line closed loop in (η, I): the fastest dynamics of the plant.
fn linear_loop() -> Matrix4<f64> {
    let j_inv = P.reduced_inertia(0.0).try_inverse().expect("invertible");
    let mut a = Matrix4::zeros();
    a.fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&(-P.viscous * j_inv));
    a.fixed_view_mut::<2, 2>(0, 2).copy_from(&(P.k_t * j_inv));
    let id = Matrix2::<f64>::identity();
    a.fixed_view_mut::<2, 2>(2, 0)
        .copy_from(&(-(P.k_w + P.k_p) / P.inductance * id));
    a.fixed_view_mut::<2, 2>(2, 2)
        .copy_from(&(-P.resistance / P.inductance * id));
    a
}

#[test]
fn the_default_step_keeps_every_closed_loop_mode_inside_rk4s_region() {
    let dt = DEFAULT_STEP_SHARE * P.electrical_time_constant();
    let eig = linear_loop().complex_eigenvalues();
    let fastest = eig.iter().map(|z| z.norm()).fold(0.0, f64::max);
    for z in eig.iter() {
        assert!(z.re < 0.0, "closed loop unstable: {eig:?}");
        let h = *z * dt;
        let gain =
            Complex::new(1.0, 0.0) + h + h * h / 2.0 + h * h * h / 6.0 + h * h * h * h / 24.0;
        assert!(
            gain.norm() < 1.0,
            "RK4 amplification {} at {h}",
            gain.norm()
        );
    }
    // The fastest mode is the electrical one, near R/L.
    assert!(close(fastest, P.resistance / P.inductance, 0.05), "{eig:?}");
}

#[test]
fn halving_the_step_changes_a_turning_run_by_little() {
    let (mut a, mut b) = (plant(0.1, 0.0), plant(0.1, 0.0));
    let u = Vector2::new(0.3, 0.4);
    let dt = a.default_step();
    run(&mut a, u, 1.0, dt);
    run(&mut b, u, 1.0, dt / 2.0);
    assert!((a.robot().position - b.robot().position).norm() < 1e-9);
    assert!((a.robot().currents - b.robot().currents).norm() < 1e-9);
    // 8.1 V summed over 10⁴ steps: rounding alone is ~1e-12.
    let dv = (a.output_voltage() - b.output_voltage()).abs();
    assert!(dv < 1e-9, "{dv}");
}

#[test]
fn a_step_coarser_than_half_l_over_r_is_refused() {
    let mut p = plant(0.1, 0.0);
    let max = p.max_step();
    assert!(matches!(
        p.step(&Vector2::new(0.1, 0.0), 1.01 * max),
        Err(DriveError::Step { .. })
    ));
    assert!(p.step(&Vector2::new(0.1, 0.0), max).is_ok());
    assert!(DrivePlant::new(P, B, 0.0, RobotState::default(), BatteryState::charged(8.1)).is_err());
}

#[test]
fn the_rounded_square_is_a_square_with_rounded_corners() {
    let s = RoundedSquare::APPENDIX_A;
    assert!((s.position(0.0) - Vector2::new(4.0, 0.0)).norm() < 1e-12);
    let n = 2000;
    for k in 0..n {
        let x = s.position(s.period() * k as f64 / n as f64);
        let side = x.x.abs().max(x.y.abs());
        assert!((0.99 * 4.0..=4.0 + 1e-9).contains(&side), "{x:?}");
    }
    // Clockwise (ω < 0): a quarter period later it is at (0, −4).
    assert!((s.position(s.period() / 4.0) - Vector2::new(0.0, -4.0)).norm() < 1e-9);
}

/// Figure A.1's claim, measured on the default study (one lap, l = 0.05, 0.1, 0.2 m).
#[test]
fn the_voltage_declines_faster_the_smaller_the_handle() {
    let cfg = StudyConfig::default();
    let runs: Vec<_> = cfg
        .handles
        .iter()
        .map(|&l| study::run_handle(&cfg, l).expect("run"))
        .collect();
    for r in &runs {
        // The (A.8) gain with the sign that drives toward x_d keeps the point near the target
        // (the printed sign would run away exponentially).
        assert!(
            r.rms_error < 1.0 && r.max_error < 2.0,
            "l {}: {r:?}",
            r.handle
        );
        assert!(r.voltage_rate < 0.0 && r.voltage_drop > 0.0);
    }
    let rates: Vec<f64> = runs.iter().map(|r| r.voltage_rate).collect();
    assert_eq!(
        study::smaller_drains_faster(&runs),
        Some(true),
        "rates {rates:?}"
    );
}

#[test]
fn advance_sub_steps_a_slow_clock_like_the_default_step() {
    let (mut a, mut b) = (plant(0.1, 0.3), plant(0.1, 0.3));
    let u = Vector2::new(0.2, -0.1);
    let dt = a.default_step();
    for _ in 0..10 {
        a.advance(&u, 0.05).expect("advance");
    }
    run(&mut b, u, 0.5, dt);
    assert!((a.time() - 0.5).abs() < 1e-12);
    assert!((a.robot().position - b.robot().position).norm() < 1e-9);
    assert!((a.output_voltage() - b.output_voltage()).abs() < 1e-9);
    assert!(a.output_voltage() < CHOSEN_INITIAL_VOLTAGE);
    a.recharge(CHOSEN_INITIAL_VOLTAGE);
    assert_eq!(*a.battery(), BatteryState::charged(CHOSEN_INITIAL_VOLTAGE));
    assert!(a.advance(&u, f64::NAN).is_err());
}

#[test]
fn the_metered_energy_is_what_the_battery_delivers() {
    let mut p = plant(0.1, 0.0);
    let u = Vector2::new(0.5, 0.0);
    p.advance(&u, 5.0).expect("settle");
    // Steady straight motion: the power is constant, so the energy is V_o I_t t.
    let power = p.output_voltage() * p.total_current();
    let energy = p.advance_metered(&u, 1.0).expect("metered");
    assert!(
        power > 0.5 && close(energy, power, 1e-3),
        "{energy} J, {power} W"
    );
    // Settled straight: the centre at the drooped command, not turning.
    let eta = p.robot().wheel_speeds;
    let speed = 0.5 * p.params().wheel_radius() * eta.sum();
    assert!(close(speed, 0.5 * p.params().droop(), 1e-3), "{speed}");
    assert!(p.params().yaw_rate(&eta).abs() < 1e-9);
    // Stopped where it stands, nothing more is drawn.
    p.halt();
    assert_eq!(p.total_current(), 0.0);
    assert_eq!(
        p.advance_metered(&Vector2::zeros(), 1.0).expect("rest"),
        0.0
    );
}

#[test]
fn a_small_pack_sets_a_finer_step() {
    use super::settings::DriveSettings;
    let tiny = DriveSettings {
        capacity_scale: 0.001,
        ..DriveSettings::APPENDIX_A
    };
    let at_rest = RobotState::at_rest(Vector2::zeros(), 0.0);
    let p =
        DrivePlant::from_settings(&tiny, 0.1, at_rest, BatteryState::charged(8.1)).expect("valid");
    let battery = 1.0 / tiny.battery().lambda().abs();
    assert!(battery < P.electrical_time_constant());
    assert!(close(p.default_step(), DEFAULT_STEP_SHARE * battery, 1e-12));
    let full = DrivePlant::from_settings(
        &DriveSettings::APPENDIX_A,
        0.1,
        at_rest,
        BatteryState::charged(8.1),
    )
    .expect("valid");
    assert!(close(
        full.default_step(),
        DEFAULT_STEP_SHARE * P.electrical_time_constant(),
        1e-12
    ));
}

#[test]
fn a_current_limited_driver_holds_its_limit_and_so_the_drain_bound() {
    use super::settings::DriveSettings;
    let limited = DriveSettings {
        capacity_scale: 0.5,
        current_limit: Some(0.5),
        ..DriveSettings::APPENDIX_A
    };
    let (u_max, v_r) = (0.3, 0.1);
    let bound = limited
        .drain_bound(u_max, v_r)
        .expect("a limit gives a bound");
    assert!(DriveSettings::APPENDIX_A.drain_bound(u_max, v_r).is_none());
    let at_rest = RobotState::at_rest(Vector2::zeros(), 0.0);
    let mut free = DrivePlant::from_settings(
        &DriveSettings {
            current_limit: None,
            ..limited
        },
        0.1,
        at_rest,
        BatteryState::charged(8.1),
    )
    .expect("valid");
    let mut p = DrivePlant::from_settings(&limited, 0.1, at_rest, BatteryState::charged(8.1))
        .expect("valid");
    // A start, a reversal and a spin: the commands that draw the most.
    let wheel_limit = 0.5 / std::f64::consts::SQRT_2;
    let (v_start, mut peak, mut free_peak) = (p.output_voltage(), 0.0f64, 0.0f64);
    let dt = 0.01;
    for (k, u) in [
        Vector2::new(0.3, 0.0),
        Vector2::new(-0.3, 0.0),
        Vector2::new(0.0, 0.3),
    ]
    .iter()
    .enumerate()
    {
        for _ in 0..300 {
            p.advance(u, dt).expect("limited");
            free.advance(u, dt).expect("free");
            peak = peak.max(p.robot().currents.abs().max());
            free_peak = free_peak.max(free.robot().currents.abs().max());
        }
        // Over each 3 s the terminal stays above what the bound allows.
        let t = 3.0 * (k + 1) as f64;
        let floor = v_start - bound.sag - bound.rate * t;
        assert!(
            p.output_voltage() >= floor,
            "{} V below {floor} V",
            p.output_voltage()
        );
    }
    assert!(peak <= wheel_limit * (1.0 + 1e-3), "a wheel drew {peak} A");
    assert!(
        free_peak > 2.0 * wheel_limit,
        "the free drive drew only {free_peak} A"
    );
    // The limit only slows the starts: the limited robot still got going.
    assert!(
        p.robot().wheel_speeds.norm() > 0.5,
        "{:?}",
        p.robot().wheel_speeds
    );
    let e = DriveSettings {
        current_limit: Some(0.0),
        ..limited
    }
    .validate()
    .expect_err("refused")
    .to_string();
    assert!(e.contains("plant.current_limit"), "{e}");
}
