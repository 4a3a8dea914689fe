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
fn clarabel_matches_the_exact_solver_on_100000_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5afe);
    let mut clarabel = ClarabelQp::default();
    let exact = ExactQp::new();
    let (mut worst, mut worst_kkt, mut clarabel_failed, mut loose) = (0.0f64, 0.0f64, 0, 0);
    for k in 0..100_000 {
        let (objective, rows) = instance(&mut rng);
        let z_exact = exact
            .solve(&objective, &rows)
            .expect("feasible by construction");
        // The certificate decides; Clarabel's interior point agrees to its own accuracy.
        let (residual, signs) = kkt_residual(&objective, &rows, &z_exact);
        worst_kkt = worst_kkt.max(residual);
        assert!(residual < 1e-8 && signs, "instance {k}: not a KKT point");
        let (z, report) = clarabel.solve_stage(&objective, &rows);
        if !matches!(
            report.status,
            SolveStatus::Solved | SolveStatus::AlmostSolved
        ) {
            clarabel_failed += 1;
            continue;
        }
        let err = max_diff(&z, &z_exact);
        worst = worst.max(err);
        assert!(err < 1e-4, "instance {k}: clarabel {z:?} exact {z_exact:?}");
        if err > 1e-6 {
            loose += 1;
        }
    }
    eprintln!(
        "100 000 instances: largest |z_clarabel − z_exact| {worst:e}, {loose} above 1e-6; largest KKT residual of the exact points {worst_kkt:e}; Clarabel did not solve {clarabel_failed}"
    );
    assert!(clarabel_failed < 100);
}

/// A random feasible instance with a speed limit on `(z_0, z_1)` that the point the rows were
/// built around keeps; the limit binds in most instances.
fn coned_instance(rng: &mut ChaCha8Rng) -> (Objective, Vec<Row>) {
    let (mut objective, rows) = instance(rng);
    // instance() draws z0 first; rebuild a limit from the rows' common point is not possible,
    // so take one above the speed of a feasible point found by the exact polyhedral solve.
    let z = ExactQp::new()
        .solve(&objective, &rows)
        .expect("feasible by construction");
    let speed = z[0].hypot(z[1]);
    let max = if rng.gen_bool(0.2) {
        speed * 1.2 + 0.1
    } else {
        speed * rng.gen_range(0.05..0.95)
    };
    objective.speed_limit = Some(SpeedLimit { max, axes: [0, 1] });
    (objective, rows)
}

/// An optimality certificate independent of the solver: at `z`, the objective's gradient is a
/// non-negative combination of the normals of the rows active there and of the cone's outward
/// normal (KKT, sufficient for this convex problem). The largest residual of that least-squares
/// fit, relative to the gradient, and whether every multiplier is ≥ 0.
fn kkt_residual(o: &Objective, rows: &[Row], z: &[f64; DIM]) -> (f64, bool) {
    use nalgebra::{DMatrix, DVector};
    let grad: Vec<f64> = (0..DIM)
        .map(|k| 2.0 * o.weights[k] * (z[k] - o.nominal[k]))
        .collect();
    // -∇f = Σ λ_i (-a_i)... written as ∇f = Σ λ_i a_i − μ ∇‖Pz‖, λ, μ ≥ 0.
    let mut cols: Vec<[f64; DIM]> = rows
        .iter()
        .filter(|r| r.slack(z).abs() <= 1e-7 * (1.0 + r.rhs.abs()))
        .map(|r| r.a)
        .collect();
    if let Some(l) = o.speed_limit {
        let s = z[l.axes[0]].hypot(z[l.axes[1]]);
        if (s - l.max).abs() <= 1e-7 * (1.0 + l.max) && s > 0.0 {
            let mut n = [0.0; DIM];
            n[l.axes[0]] = -z[l.axes[0]] / s;
            n[l.axes[1]] = -z[l.axes[1]] / s;
            cols.push(n);
        }
    }
    // Unit columns: the same cone of combinations, better conditioned (gains of 1e3 and 1e-3).
    for c in &mut cols {
        let n = c.iter().map(|v| v * v).sum::<f64>().sqrt();
        if n > 0.0 {
            c.iter_mut().for_each(|v| *v /= n);
        }
    }
    let g = DVector::from_vec(grad.clone());
    let gnorm = g.norm().max(1e-12);
    if cols.is_empty() {
        return (g.norm(), true);
    }
    // Non-negative least squares by enumeration: some subset of the active normals (at most
    // three, linearly independent) must carry the gradient with multipliers ≥ 0.
    let mut best = (f64::INFINITY, false);
    for mask in 1u32..(1 << cols.len()) {
        let pick: Vec<&[f64; DIM]> = (0..cols.len())
            .filter(|j| mask & (1 << j) != 0)
            .map(|j| &cols[j])
            .collect();
        if pick.len() > DIM {
            continue;
        }
        let a = DMatrix::from_fn(DIM, pick.len(), |i, j| pick[j][i]);
        let Ok(m) = a.clone().svd(true, true).solve(&g, 1e-12) else {
            continue;
        };
        let r = (&a * &m - &g).norm() / gnorm;
        let signs = m.iter().all(|v| *v >= -1e-7 * gnorm);
        if (signs && !best.1) || (signs == best.1 && r < best.0) {
            best = (r, signs);
        }
        if signs && r < 1e-10 {
            return (r, true);
        }
    }
    best
}

/// The largest componentwise difference of two points.
fn max_diff(a: &[f64; DIM], b: &[f64; DIM]) -> f64 {
    (0..DIM).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

fn cost(o: &Objective, z: &[f64; DIM]) -> f64 {
    (0..DIM)
        .map(|k| o.weights[k] * (z[k] - o.nominal[k]).powi(2))
        .sum()
}

#[test]
fn the_exact_solver_matches_clarabel_with_the_cone() {
    let mut rng = ChaCha8Rng::seed_from_u64(0xc0de);
    let mut clarabel = ClarabelQp::default();
    let exact = ExactQp::new();
    let (mut worst, mut compared, mut infeasible, mut loose) = (0.0f64, 0, 0, 0);
    let (mut worst_kkt, mut clarabel_failed) = (0.0f64, 0);
    for k in 0..100_000 {
        let (objective, rows) = coned_instance(&mut rng);
        let (z, report) = clarabel.solve_stage(&objective, &rows);
        let z_exact = exact.solve(&objective, &rows);
        if report.status == SolveStatus::PrimalInfeasible {
            // A tighter limit can cut every feasible point of the rows away.
            assert!(z_exact.is_none(), "instance {k}: exact {z_exact:?}");
            infeasible += 1;
            continue;
        }
        let solved = matches!(
            report.status,
            SolveStatus::Solved | SolveStatus::AlmostSolved
        );
        let Some(z_exact) = z_exact else {
            // Clarabel stalled as well: no verdict either way.
            assert!(!solved, "instance {k}: exact found nothing, clarabel {z:?}");
            clarabel_failed += 1;
            continue;
        };
        if !solved {
            let (residual, signs) = kkt_residual(&objective, &rows, &z_exact);
            assert!(residual < 1e-8 && signs, "instance {k}: not a KKT point");
            clarabel_failed += 1;
            continue;
        }
        let err = max_diff(&z, &z_exact);
        worst = worst.max(err);
        // The certificate decides (KKT is sufficient here). Clarabel's interior point stops up
        // to a few 1e-4 short on the cone (instance 2: 3.5e-6 in z_0 where the closed form
        // agrees with the exact solver to 1e-16).
        let (residual, signs) = kkt_residual(&objective, &rows, &z_exact);
        worst_kkt = worst_kkt.max(residual);
        assert!(
            residual < 1e-8 && signs,
            "instance {k}: not a KKT point, residual {residual:e}, multipliers ≥ 0: {signs}"
        );
        assert!(err < 1e-3, "instance {k}: clarabel {z:?} exact {z_exact:?}");
        if err > 1e-6 {
            loose += 1;
        }
        let (ce, cc) = (cost(&objective, &z_exact), cost(&objective, &z));
        // Clarabel may sit outside by its own tolerance, and be cheaper by as much.
        assert!(
            ce <= cc + 1e-8 * (1.0 + cc),
            "instance {k}: exact costs {ce}, clarabel {cc}"
        );
        compared += 1;
    }
    eprintln!(
        "with the cone: largest |z_clarabel − z_exact| over {compared} instances: {worst:e}, {loose} above 1e-6 ({infeasible} infeasible for both, {clarabel_failed} not solved by Clarabel); largest KKT residual of the exact points {worst_kkt:e}"
    );
    assert!(clarabel_failed < 100);
    assert!(compared > 60_000);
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
        let err = max_diff(&z, &z_exact);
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
    // Stage 0's two rows on z0 alone contradict each other: skipped without a solve.
    assert_eq!(out.solves, 1);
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
    assert_eq!(out.solves, 0, "both stages are contradictory on z0 alone");
    // Apart by less than the acceptance tolerance they are not taken as contradictory: the
    // solver is asked.
    let rows = [
        row([1.0, 0.0, 0.0], 1.0, 0b11),
        row([-1.0, 0.0, 0.0], -1.0 + 1e-9, 0b11),
    ];
    let out = f.filter(&objective([0.0; DIM]), &rows, 2, [9.0; DIM]);
    assert!(out.solves >= 1, "{out:?}");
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

/// Solves every stage of a recorded problem with both solvers and checks the exact one:
/// Clarabel's verdict, its point within `clarabel_tol`, and a KKT certificate. Returns the
/// largest distance to Clarabel.
fn check_recorded(objective: &Objective, rows: &[Row], clarabel_tol: f64, what: &str) -> f64 {
    let mut clarabel = ClarabelQp::default();
    let exact = ExactQp::new();
    let mut worst = 0.0f64;
    for stage in 0..3u8 {
        let kept: Vec<Row> = rows.iter().filter(|r| r.in_stage(stage)).copied().collect();
        if kept.is_empty() && stage > 0 {
            break;
        }
        let (z, report) = clarabel.solve_stage(objective, &kept);
        match exact.solve(objective, &kept) {
            Some(z_exact) => {
                let (residual, signs) = kkt_residual(objective, &kept, &z_exact);
                assert!(
                    residual < 1e-8 && signs,
                    "{what}, stage {stage}: not a KKT point ({residual:e}, {signs}) at {z_exact:?}"
                );
                if matches!(
                    report.status,
                    SolveStatus::Solved | SolveStatus::AlmostSolved
                ) {
                    let err = max_diff(&z, &z_exact);
                    assert!(
                        err < clarabel_tol,
                        "{what}, stage {stage}: {z:?} vs {z_exact:?}"
                    );
                    worst = worst.max(err);
                }
            }
            None => assert_ne!(
                report.status,
                SolveStatus::Solved,
                "{what}, stage {stage}: only Clarabel solved it: {z:?}"
            ),
        }
    }
    worst
}

#[test]
fn the_exact_solver_solves_the_agents_own_problems() {
    use homeward_common::agent::{table_5_1_params, Agent, OwnState, PeerView, StepInput};
    use homeward_common::homing::{Homing, HomingInput, HomingParams};
    use homeward_common::wire::Phase;
    use homeward_common::Vec2;
    const IDS: [&str; 6] = ["r1", "r2", "r3", "r4", "r5", "r6"];
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut recorded = 0;
    // FW1, without and with the speed limit: states where the filter has work to do.
    for u_max in [None, Some(0.3)] {
        let mut params = table_5_1_params(165.0);
        params.u_max = u_max;
        let mut agent = Agent::new("r0", params.clone()).expect("valid");
        let b = params.battery;
        let mut worst = 0.0f64;
        for _ in 0..4000 {
            let angle = rng.gen_range(0.0..std::f64::consts::TAU);
            let d = rng.gen_range(0.5..4.0);
            let v_m = rng.gen_range(7.25..7.9);
            let gamma = b.return_voltage(d, params.station.radius, params.v_r);
            let v = (v_m + gamma + rng.gen_range(-0.005..0.01)).min(8.1);
            let t_a = b.arrival_time(v, v_m);
            let views: Vec<PeerView> = IDS
                .iter()
                .map(|id| PeerView {
                    id,
                    t_a: t_a + rng.gen_range(-300.0..300.0),
                    phase: Phase::Mission,
                })
                .collect();
            let input = StepInput {
                state: OwnState {
                    position: Vec2::new(d * angle.cos(), d * angle.sin()),
                    voltage: v,
                    v_m,
                    phase: Phase::Mission,
                },
                peers: &views,
                u_nom: 0.25 * Vec2::new(angle.cos(), angle.sin()),
                dt: 0.1,
                delta_t: None,
            };
            agent.step(&input).expect("valid");
            if let Some((objective, rows)) = agent.last_problem() {
                worst = worst.max(check_recorded(&objective, rows, 1e-4, "FW1"));
                recorded += 1;
            }
        }
        eprintln!("FW1 (u_max {u_max:?}): largest |z_clarabel − z_exact| {worst:e}");
    }
    // FW2: the homing step near the price of the way home, cone on the unicycle's speed.
    let waypoints = [
        Vec2::new(6.0, 7.0),
        Vec2::new(6.0, 12.0),
        Vec2::new(14.0, 12.0),
        Vec2::new(14.0, 3.0),
        Vec2::new(3.0, 3.0),
        Vec2::new(0.0, 0.0),
    ];
    let params = HomingParams::default();
    let mut base = Homing::new(params, waypoints[0]).expect("valid");
    base.offer(&waypoints, waypoints[0], 0.0, 40.0);
    let length = base.path().expect("a path").length();
    let mut worst = 0.0f64;
    for _ in 0..4000 {
        let mut homing = base.clone();
        let price = 88.8 * length + 3000.0;
        let angle = rng.gen_range(0.0..std::f64::consts::TAU);
        let input = HomingInput {
            position: waypoints[0] + 0.2 * Vec2::new(angle.cos(), angle.sin()),
            energy: params.settings.e_nom - price * rng.gen_range(0.95..1.05),
            power: rng.gen_range(30.0..120.0),
            nominal: 0.5 * Vec2::new(angle.sin(), -angle.cos()),
            heading: None,
        };
        homing.step(&input, 0.1);
        if let Some((objective, rows)) = homing.last_problem() {
            worst = worst.max(check_recorded(&objective, rows, 1e-4, "FW2"));
            recorded += 1;
        }
    }
    eprintln!("FW2: largest |z_clarabel − z_exact| {worst:e}; {recorded} problems recorded");
    assert!(recorded > 6000, "{recorded}");
}
