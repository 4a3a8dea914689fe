//! The safety filter against an independent exact solver, and its acceptance guarantees.

use homeward_common::filter::exact::ExactQp;
use homeward_common::filter::{
    ClarabelQp, FallbackReason, FilterSettings, Objective, Resolution, Row, RowClass, SafetyFilter,
    SolveStatus, SpeedLimit, StageSolver, DIM,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random feasible instance: rows built around a random point `z0` with non-negative slack.
fn instance(rng: &mut ChaCha8Rng) -> (Objective, Vec<Row>) {
    let m = rng.gen_range(1..=5);
    let z0: [f64; DIM] = std::array::from_fn(|_| rng.gen_range(-2.0..2.0));
    let rows = (0..m)
        .map(|_| {
            let a: [f64; DIM] = std::array::from_fn(|_| rng.gen_range(-3.0..3.0));
            let slack = if rng.gen_bool(0.3) {
                0.0
            } else {
                rng.gen_range(0.0..1.0)
            };
            Row {
                a,
                rhs: a[0] * z0[0] + a[1] * z0[1] + a[2] * z0[2] - slack,
                class: RowClass::Coordination,
                stages: 1,
            }
        })
        .collect();
    let objective = Objective {
        weights: std::array::from_fn(|_| rng.gen_range(0.1..3.0)),
        nominal: std::array::from_fn(|_| rng.gen_range(-4.0..4.0)),
        speed_limit: None,
    };
    (objective, rows)
}

#[test]
fn clarabel_matches_the_exact_solver_on_10000_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5afe);
    let mut clarabel = ClarabelQp::default();
    let exact = ExactQp::new();
    let mut worst = 0.0f64;
    for k in 0..10_000 {
        let (objective, rows) = instance(&mut rng);
        let z_exact = exact
            .solve(&objective, &rows)
            .expect("feasible by construction");
        let (z, report) = clarabel.solve_stage(&objective, &rows);
        assert_eq!(report.status, SolveStatus::Solved, "instance {k}");
        let err = (0..DIM)
            .map(|i| (z[i] - z_exact[i]).abs())
            .fold(0.0, f64::max);
        worst = worst.max(err);
        assert!(err < 1e-6, "instance {k}: clarabel {z:?} exact {z_exact:?}");
    }
    eprintln!("largest |z_clarabel − z_exact| over 10 000 instances: {worst:e}");
}

#[test]
fn accepted_commands_satisfy_every_kept_row_and_the_speed_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut filter = SafetyFilter::new(FilterSettings::default());
    let tol = FilterSettings::default().row_tol;
    for k in 0..3_000 {
        let (mut objective, mut rows) = instance(&mut rng);
        objective.speed_limit = Some(SpeedLimit {
            max: rng.gen_range(0.5..3.0),
            axes: [0, 1],
        });
        // Half of the rows only in stage 0, so that stage 1 is a relaxation.
        for (i, r) in rows.iter_mut().enumerate() {
            r.stages = if i % 2 == 0 { 0b11 } else { 0b01 };
        }
        let out = filter.filter(&objective, &rows, 2, [0.0; DIM]);
        let stage = match out.resolution {
            Resolution::PassedThrough | Resolution::Modified => 0,
            Resolution::Relaxed { stage } => stage,
            Resolution::Fallback { .. } => continue,
        };
        for r in rows.iter().filter(|r| r.in_stage(stage)) {
            assert!(
                r.holds(&out.z, tol),
                "instance {k}: row broken, slack {}",
                r.slack(&out.z)
            );
        }
        let speed = out.z[0].hypot(out.z[1]);
        assert!(
            speed <= objective.speed_limit.expect("set").max + 1e-12,
            "instance {k}"
        );
    }
}

#[test]
fn the_cone_changes_nothing_when_the_exact_optimum_is_slow_enough() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut clarabel = ClarabelQp::default();
    let exact = ExactQp::new();
    let mut checked = 0;
    for _ in 0..2_000 {
        let (mut objective, rows) = instance(&mut rng);
        let z_exact = exact.solve(&objective, &rows).expect("feasible");
        let speed = z_exact[0].hypot(z_exact[1]);
        objective.speed_limit = Some(SpeedLimit {
            max: speed * 1.5 + 0.1,
            axes: [0, 1],
        });
        let (z, report) = clarabel.solve_stage(&objective, &rows);
        assert_eq!(report.status, SolveStatus::Solved);
        let err = (0..DIM)
            .map(|i| (z[i] - z_exact[i]).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-6, "{z:?} vs {z_exact:?}");
        checked += 1;
    }
    assert_eq!(checked, 2_000);
}

fn row(a: [f64; DIM], rhs: f64, stages: u8) -> Row {
    Row {
        a,
        rhs,
        class: RowClass::Coordination,
        stages,
    }
}

fn objective(nominal: [f64; DIM]) -> Objective {
    Objective {
        weights: [1.0; DIM],
        nominal,
        speed_limit: None,
    }
}

#[test]
fn a_feasible_nominal_passes_through_without_a_solve() {
    let mut f = SafetyFilter::new(FilterSettings::default());
    let out = f.filter(
        &objective([1.0, 0.0, 0.0]),
        &[row([1.0, 0.0, 0.0], 0.5, 1)],
        1,
        [0.0; DIM],
    );
    assert_eq!(out.resolution, Resolution::PassedThrough);
    assert_eq!(out.solves, 0);
    assert_eq!(out.z, [1.0, 0.0, 0.0]);
}

#[test]
fn an_active_row_is_met_with_equality() {
    let mut f = SafetyFilter::new(FilterSettings::default());
    let out = f.filter(
        &objective([0.0, 0.0, 0.0]),
        &[row([1.0, 0.0, 0.0], 0.5, 1)],
        1,
        [0.0; DIM],
    );
    assert_eq!(out.resolution, Resolution::Modified);
    assert!((out.z[0] - 0.5).abs() < 1e-7);
}

#[test]
fn contradictory_rows_are_relaxed_in_stage_order_then_fall_back() {
    let mut f = SafetyFilter::new(FilterSettings::default());
    // z0 ≥ 1 and z0 ≤ −1 cannot both hold; the second is dropped in stage 1.
    let rows = [
        row([1.0, 0.0, 0.0], 1.0, 0b11),
        row([-1.0, 0.0, 0.0], 1.0, 0b01),
    ];
    let out = f.filter(&objective([0.0; DIM]), &rows, 2, [9.0; DIM]);
    assert_eq!(out.resolution, Resolution::Relaxed { stage: 1 });
    assert!((out.z[0] - 1.0).abs() < 1e-7);
    assert_eq!(out.solves, 2);
    // Kept in every stage: nothing to relax, the fallback is returned.
    let rows = [
        row([1.0, 0.0, 0.0], 1.0, 0b11),
        row([-1.0, 0.0, 0.0], 1.0, 0b11),
    ];
    let out = f.filter(&objective([0.0; DIM]), &rows, 2, [9.0; DIM]);
    assert_eq!(
        out.resolution,
        Resolution::Fallback {
            reason: FallbackReason::Infeasible
        }
    );
    assert_eq!(out.z, [9.0; DIM]);
}

#[test]
fn non_finite_data_is_refused_before_solving() {
    let mut f = SafetyFilter::new(FilterSettings::default());
    let out = f.filter(&objective([f64::NAN, 0.0, 0.0]), &[], 1, [0.0; DIM]);
    assert_eq!(
        out.resolution,
        Resolution::Fallback {
            reason: FallbackReason::NonFiniteData
        }
    );
    assert_eq!(out.solves, 0);
    let out = f.filter(
        &objective([0.0; DIM]),
        &[row([f64::INFINITY, 0.0, 0.0], 1.0, 1)],
        1,
        [0.0; DIM],
    );
    assert_eq!(out.solves, 0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    /// Whatever the data, the filter returns finite numbers and never panics.
    #[test]
    fn the_filter_never_panics(
        nominal in proptest::array::uniform3(-1e3f64..1e3),
        a in proptest::array::uniform3(-1e3f64..1e3),
        rhs in -1e3f64..1e3,
        max in 0.0f64..10.0,
    ) {
        let mut f = SafetyFilter::new(FilterSettings::default());
        let mut obj = objective(nominal);
        obj.speed_limit = Some(SpeedLimit { max, axes: [0, 1] });
        let out = f.filter(&obj, &[row(a, rhs, 1)], 1, [0.0; DIM]);
        prop_assert!(out.z.iter().all(|v| v.is_finite()));
    }
}
