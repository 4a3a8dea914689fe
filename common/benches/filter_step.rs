//! The agent's filter step (FW1) and the homing step (FW2) — rows, the exact solver (the
//! default path), acceptance checks — against a bare exact solve and a bare Clarabel solve of
//! the same QPs, same run. Prints medians, p99s and ratios.
//!
//! `cargo bench -p homeward-common --bench filter_step`

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};
use homeward_common::agent::{table_5_1_params, Agent, OwnState, PeerView, StepInput};
use homeward_common::filter::exact::ExactQp;
use homeward_common::filter::{Objective, Resolution, Row};
use homeward_common::homing::{Homing, HomingInput, HomingParams};
use homeward_common::wire::Phase;
use homeward_common::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Instant;

const IDS: [&str; 6] = ["r1", "r2", "r3", "r4", "r5", "r6"];

struct Case {
    state: OwnState,
    peers: Vec<(usize, f64)>,
    u_nom: Vec2,
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// The exact solver on the rows of stage 0 (the same solve the filter makes first).
fn bare_exact(exact: &ExactQp, objective: &Objective, rows: &[Row]) -> f64 {
    let stage0: Vec<Row> = rows.iter().filter(|r| r.in_stage(0)).copied().collect();
    let start = Instant::now();
    black_box(exact.solve(black_box(objective), &stage0));
    start.elapsed().as_secs_f64()
}

/// Clarabel on exactly the rows of stage 0, built the plain way (dense-to-CSC, default settings).
fn bare_clarabel(objective: &Objective, rows: &[Row]) -> f64 {
    let stage0: Vec<&Row> = rows.iter().filter(|r| r.in_stage(0)).collect();
    let p = CscMatrix::new(
        3,
        3,
        vec![0, 1, 2, 3],
        vec![0, 1, 2],
        objective.weights.map(|w| 2.0 * w).to_vec(),
    );
    let q: Vec<f64> = (0..3)
        .map(|k| -2.0 * objective.weights[k] * objective.nominal[k])
        .collect();
    let mut ti = Vec::new();
    let mut tj = Vec::new();
    let mut tv = Vec::new();
    let mut b = Vec::new();
    for (i, r) in stage0.iter().enumerate() {
        for j in 0..3 {
            ti.push(i);
            tj.push(j);
            tv.push(-r.a[j]);
        }
        b.push(-r.rhs);
    }
    let m = stage0.len();
    let mut cones = vec![SupportedConeT::NonnegativeConeT(m)];
    if let Some(l) = objective.speed_limit {
        ti.extend([m + 1, m + 2]);
        tj.extend(l.axes);
        tv.extend([-1.0, -1.0]);
        b.extend([l.max, 0.0, 0.0]);
        cones.push(SupportedConeT::SecondOrderConeT(3));
    }
    let rows_total = b.len();
    let a = CscMatrix::new_from_triplets(rows_total, 3, ti, tj, tv);
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let start = Instant::now();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("valid problem");
    solver.solve();
    black_box(&solver.solution.x);
    start.elapsed().as_secs_f64()
}

fn run(label: &str, u_max: Option<f64>) {
    let mut params = table_5_1_params(165.0);
    params.u_max = u_max;
    let mut agent = Agent::new("r0", params.clone()).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let b = params.battery;
    // States where the filter has work to do: far out, low margin, crowded arrival times.
    let mut cases = Vec::new();
    while cases.len() < 3000 {
        let angle = rng.gen_range(0.0..std::f64::consts::TAU);
        let d = rng.gen_range(0.5..4.0);
        let v_m = rng.gen_range(7.25..7.9);
        let gamma = b.return_voltage(d, params.station.radius, params.v_r);
        let v = (v_m + gamma + rng.gen_range(0.0..0.01)).min(8.1);
        let state = OwnState {
            position: Vec2::new(d * angle.cos(), d * angle.sin()),
            voltage: v,
            v_m,
            phase: Phase::Mission,
        };
        let t_a = b.arrival_time(v, v_m);
        let peers = (0..6)
            .map(|k| (k, t_a + rng.gen_range(-300.0..300.0)))
            .collect();
        let out_dir = Vec2::new(angle.cos(), angle.sin());
        let case = Case {
            state,
            peers,
            u_nom: 0.25 * out_dir,
        };
        let views: Vec<PeerView> = case
            .peers
            .iter()
            .map(|(k, t)| PeerView {
                id: IDS[*k],
                t_a: *t,
                phase: Phase::Mission,
            })
            .collect();
        let out = agent
            .step(&StepInput {
                state: case.state,
                peers: &views,
                u_nom: case.u_nom,
                dt: 0.1,
                delta_t: None,
            })
            .expect("valid");
        if matches!(out.diagnostics.resolution, Some(Resolution::Modified)) {
            cases.push(case);
        }
    }
    let exact = ExactQp::new();
    let (mut t_step, mut t_bare, mut t_exact) = (Vec::new(), Vec::new(), Vec::new());
    for case in &cases {
        let views: Vec<PeerView> = case
            .peers
            .iter()
            .map(|(k, t)| PeerView {
                id: IDS[*k],
                t_a: *t,
                phase: Phase::Mission,
            })
            .collect();
        let input = StepInput {
            state: case.state,
            peers: &views,
            u_nom: case.u_nom,
            dt: 0.1,
            delta_t: None,
        };
        let start = Instant::now();
        black_box(agent.step(black_box(&input)).expect("valid"));
        t_step.push(start.elapsed().as_secs_f64());
        let (objective, rows) = agent.last_problem().expect("filtered");
        t_bare.push(bare_clarabel(&objective, rows));
        t_exact.push(bare_exact(&exact, &objective, rows));
    }
    let us = 1e6;
    println!(
        "{label}: {} active QPs (the filter modified the nominal command)",
        cases.len()
    );
    let (s50, s99) = report(
        "agent step (rows + exact + checks):",
        &mut t_step,
        &mut t_bare,
    );
    if !t_exact.is_empty() {
        let (e50, e99) = (
            percentile(&mut t_exact, 0.5),
            percentile(&mut t_exact, 0.99),
        );
        println!(
            "  bare exact solve, same QP:             median {:8.1} µs  p99 {:8.1} µs",
            e50 * us,
            e99 * us
        );
        println!(
            "  ratio step / exact:                    median {:8.2}     p99 {:8.2}",
            s50 / e50,
            s99 / e99
        );
    }
}

/// Print a step's median and p99 against the bare Clarabel solves; returns the step's.
fn report(what: &str, t_step: &mut [f64], t_bare: &mut [f64]) -> (f64, f64) {
    let us = 1e6;
    let (s50, s99) = (percentile(t_step, 0.5), percentile(t_step, 0.99));
    let (b50, b99) = (percentile(t_bare, 0.5), percentile(t_bare, 0.99));
    println!(
        "  {what:<38} median {:8.1} µs  p99 {:8.1} µs",
        s50 * us,
        s99 * us
    );
    println!(
        "  {:<38} median {:8.1} µs  p99 {:8.1} µs",
        "bare Clarabel solve, same QP:",
        b50 * us,
        b99 * us
    );
    println!(
        "  {:<38} median {:8.2}     p99 {:8.2}",
        "ratio step / bare Clarabel:",
        s50 / b50,
        s99 / b99
    );
    (s50, s99)
}

/// FW2: the homing step (path smoothing, reserve, rows, Clarabel with the cone, checks) at
/// states where the energy row binds, against a bare Clarabel solve of the same QP.
fn run_homing() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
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
    let (mut t_step, mut t_bare, mut t_exact) = (Vec::new(), Vec::new(), Vec::new());
    let exact = ExactQp::new();
    let mut tries = 0;
    while t_step.len() < 3000 && tries < 200_000 {
        tries += 1;
        let mut homing = base.clone();
        // Energy left close to the price of the way home: the reference has to move.
        let price = 88.8 * length + 3000.0;
        let energy = params.settings.e_nom - price * rng.gen_range(0.95..1.05);
        let angle = rng.gen_range(0.0..std::f64::consts::TAU);
        let input = HomingInput {
            position: waypoints[0] + 0.2 * Vec2::new(angle.cos(), angle.sin()),
            energy,
            power: rng.gen_range(30.0..120.0),
            nominal: 0.5 * Vec2::new(angle.sin(), -angle.cos()),
            heading: None,
        };
        let start = Instant::now();
        let step = black_box(homing.step(black_box(&input), 0.1));
        let elapsed = start.elapsed().as_secs_f64();
        if step.resolution != Resolution::Modified {
            continue;
        }
        t_step.push(elapsed);
        let (objective, rows) = homing.last_problem().expect("a QP");
        t_bare.push(bare_clarabel(&objective, rows));
        t_exact.push(bare_exact(&exact, &objective, rows));
    }
    println!(
        "FW2 homing step (unicycle model, 6-waypoint path, cone): {} active QPs",
        t_step.len()
    );
    let (s50, s99) = report(
        "homing step (path + rows + exact):",
        &mut t_step,
        &mut t_bare,
    );
    let (e50, e99) = (
        percentile(&mut t_exact, 0.5),
        percentile(&mut t_exact, 0.99),
    );
    println!(
        "  bare exact solve, same QP:             median {:8.1} µs  p99 {:8.1} µs",
        e50 * 1e6,
        e99 * 1e6
    );
    println!(
        "  ratio step / exact:                    median {:8.2}     p99 {:8.2}",
        s50 / e50,
        s99 / e99
    );
}

fn main() {
    run("polyhedral QP (no speed limit)", None);
    run("with the speed limit as a second-order cone", Some(0.3));
    run_homing();
}
