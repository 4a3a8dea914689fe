//! The energy guarantee whatever peers send (docs/energy-guarantee.md): the floor
//! `V_m ≥ V_lb + margin` is in every relaxation stage, coordination is the only thing given
//! up, and a robot already short of energy gets the fastest straight return.

use homeward_common::agent::{
    table_5_1_params, Action, Agent, AgentParams, OwnState, PeerView, Relaxation, StepInput,
};
use homeward_common::battery::TABLE_5_1;
use homeward_common::filter::{FallbackReason, Resolution};
use homeward_common::wire::Phase;
use homeward_common::Vec2;
use proptest::prelude::*;

const DT: f64 = 0.1;

/// A mission that pulls the robot toward `target` at up to 0.3 m/s.
fn away(x: Vec2, target: Vec2) -> Vec2 {
    let u = 0.5 * (target - x);
    if u.norm() > 0.3 {
        u * (0.3 / u.norm())
    } else {
        u
    }
}

/// What a run until arrival saw.
#[derive(Debug, Default)]
struct Run {
    min_voltage: f64,
    min_v_m: f64,
    min_h_s: f64,
    fallbacks: u64,
    short: u64,
    arrived: bool,
    arrival_voltage: Option<f64>,
}

/// Steps `agent` on an exact plant (5.6) with the mission pulling to `target` and `peers`
/// (built fresh each step from the time) until the robot enters the station.
fn run(
    agent: &mut Agent,
    mut state: OwnState,
    target: Vec2,
    peers: impl Fn(f64) -> Vec<(String, f64, Phase)>,
    max_steps: usize,
) -> Run {
    let b = agent.params().battery;
    let mut r = Run {
        min_voltage: f64::INFINITY,
        min_v_m: f64::INFINITY,
        min_h_s: f64::INFINITY,
        ..Run::default()
    };
    for k in 0..max_steps {
        let list = peers(k as f64 * DT);
        let views: Vec<PeerView<'_>> = list
            .iter()
            .map(|(id, t_a, phase)| PeerView {
                id,
                t_a: *t_a,
                phase: *phase,
            })
            .collect();
        let out = agent
            .step(&StepInput {
                state,
                peers: &views,
                u_nom: away(state.position, target),
                dt: DT,
                delta_t: None,
            })
            .expect("valid input");
        r.min_voltage = r.min_voltage.min(state.voltage);
        r.min_v_m = r.min_v_m.min(out.v_m);
        if out.diagnostics.action != Action::Filtered {
            r.arrived = true;
            r.arrival_voltage = Some(state.voltage);
            return r;
        }
        r.min_h_s = r.min_h_s.min(out.diagnostics.h_s.expect("outside"));
        assert_ne!(
            out.diagnostics.relaxation,
            Relaxation::UpperGuard,
            "only coordination should ever need relaxing from a safe start"
        );
        if let Some(Resolution::Fallback { reason }) = out.diagnostics.resolution {
            r.fallbacks += 1;
            if reason == FallbackReason::ShortOfEnergy {
                r.short += 1;
            }
        }
        state.position += out.command * DT;
        state.voltage = b.discharge(state.voltage, DT);
        state.v_m = out.v_m;
        state.phase = out.phase;
    }
    r
}

fn params(k_e: f64) -> AgentParams {
    let mut p = table_5_1_params(105.0);
    p.battery = TABLE_5_1.with_k_e(k_e).expect("valid");
    p
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Phantom peers announce arrival times pinned near ours (they never run down) while the
    /// mission pulls away: the pairwise rows push `V_m` down as hard as they can, yet the floor
    /// holds, the energy barrier holds, and the robot comes home above `V_lb`.
    #[test]
    fn phantom_peers_cannot_spend_the_battery(
        k_e in 0.0012f64..0.004,
        pinned in proptest::collection::vec(0.0f64..400.0, 1..4),
        returning in any::<bool>(),
        angle in 0.0f64..std::f64::consts::TAU,
        v_m in 7.4f64..7.9,
    ) {
        let p = params(k_e);
        let floor = p.v_m_floor();
        let mut agent = Agent::new("r1", p.clone()).expect("valid");
        let state = OwnState {
            position: Vec2::new(0.6 * angle.cos(), 0.6 * angle.sin()),
            voltage: 8.1,
            v_m,
            phase: Phase::Mission,
        };
        let phase = if returning { Phase::Returning } else { Phase::Mission };
        let phantoms: Vec<(String, f64, Phase)> = pinned
            .iter()
            .enumerate()
            .map(|(k, t)| (format!("ghost{k}"), *t, phase))
            .collect();
        let target = 2.8 * Vec2::new((angle + 0.5).cos(), (angle + 0.5).sin());
        let r = run(&mut agent, state, target, |_| phantoms.clone(), 200_000);
        prop_assert!(r.arrived, "never came home: {r:?}");
        prop_assert!(r.min_voltage >= p.v_lb, "V fell to {} below V_lb", r.min_voltage);
        prop_assert!(r.min_v_m >= floor, "V_m fell to {} below its floor {floor}", r.min_v_m);
        prop_assert!(r.min_h_s >= -p.v_lb_margin, "h_s fell to {}", r.min_h_s);
        prop_assert_eq!(r.short, 0, "a safe start is never short of energy");
    }
}

/// Regression: a phantom pinned 30 s ahead used to drag `V_m` to `V0 − k_b` through the
/// stage that dropped `h_L`, and the robot stayed on mission until it was 0.24 V below `V_lb`.
#[test]
fn a_phantom_pinned_at_thirty_seconds_leaves_the_floor_intact() {
    let p = params(0.00195);
    let mut agent = Agent::new("r1", p.clone()).expect("valid");
    let state = OwnState {
        position: Vec2::new(1.0, 0.0),
        voltage: 8.1,
        v_m: 7.6,
        phase: Phase::Mission,
    };
    let ghost = vec![("zz".to_owned(), 30.0, Phase::Returning)];
    let r = run(
        &mut agent,
        state,
        Vec2::new(2.8, 2.0),
        |_| ghost.clone(),
        200_000,
    );
    assert!(r.arrived, "{r:?}");
    assert!(r.min_v_m >= p.v_m_floor(), "{r:?}");
    assert!(r.min_voltage >= p.v_lb, "{r:?}");
}

/// A measured voltage from which even the straight return at `v_r` arrives below `V_lb` (sag,
/// a late start, a bad sensor): no QP, the fastest straight return, counted as a fallback, and
/// its predicted arrival voltage matches the plant's.
#[test]
fn a_robot_short_of_energy_goes_straight_home_at_full_speed() {
    let p = params(0.00195);
    let (floor, u_max) = (p.v_m_floor(), p.u_max.expect("speed limit"));
    let mut agent = Agent::new("r1", p.clone()).expect("valid");
    let start = Vec2::new(2.5, 1.5);
    let d = start.norm();
    // The straight return at v_r would arrive 5 mV below V_lb.
    let t = (d - p.station.radius) / p.v_r;
    let asymptote = p.battery.floor();
    let voltage = asymptote + (p.v_lb - 0.005 - asymptote) * (p.battery.k_e() * t).exp();
    assert!((p.arrival_voltage(voltage, d, p.v_r) - (p.v_lb - 0.005)).abs() < 1e-12);
    let state = OwnState {
        position: start,
        voltage,
        v_m: 7.6,
        phase: Phase::Mission,
    };
    let first = agent
        .step(&StepInput {
            state,
            peers: &[],
            u_nom: Vec2::new(0.3, 0.0),
            dt: DT,
            delta_t: None,
        })
        .expect("valid");
    assert_eq!(
        first.diagnostics.resolution,
        Some(Resolution::Fallback {
            reason: FallbackReason::ShortOfEnergy
        })
    );
    let expected = -u_max * start / d;
    assert!((first.command - expected).norm() < 1e-12, "{first:?}");
    assert_eq!(first.phase, Phase::Returning);
    assert!(first.eta <= 0.0 && first.v_m >= floor);
    let predicted = first.diagnostics.arrival_voltage.expect("reported");
    // At u_max the way home is a third of the time at v_r: the robot still arrives above V_lb.
    assert!(predicted > p.v_lb, "predicted {predicted}");

    let r = run(
        &mut agent,
        state,
        Vec2::new(2.8, 2.8),
        |_| Vec::new(),
        10_000,
    );
    assert!(r.arrived, "{r:?}");
    assert!(r.short > 0 && r.min_v_m >= floor, "{r:?}");
    let arrived = r.arrival_voltage.expect("arrived");
    // The plant is sampled: the entry is seen up to one step after the edge.
    let slack = p.battery.k_e() * p.battery.k_b() * DT;
    assert!(
        (arrived - predicted).abs() <= slack,
        "arrived at {arrived} V, predicted {predicted} V"
    );
}

/// Short of the conservative `Γ(D)` but not of the model's own drop (an obstacle's detour, a
/// reading inside the margin): not short of energy; the QP steers the robot home with the
/// recovering barrier, at no more than the speed limit.
#[test]
fn short_of_the_conservative_bound_only_the_filter_still_decides() {
    let p = params(0.00195);
    let mut agent = Agent::new("r1", p.clone()).expect("valid");
    let start = Vec2::new(1.5, 0.0);
    let gamma = p
        .battery
        .return_voltage(start.norm(), p.station.radius, p.v_r);
    let state = OwnState {
        position: start,
        voltage: p.v_lb + gamma - 0.5 * p.v_lb_margin,
        v_m: p.v_m_floor(),
        phase: Phase::Returning,
    };
    let out = agent
        .step(&StepInput {
            state,
            peers: &[],
            u_nom: Vec2::new(0.3, 0.0),
            dt: DT,
            delta_t: None,
        })
        .expect("valid");
    assert!(
        matches!(out.diagnostics.resolution, Some(Resolution::Modified)),
        "{out:?}"
    );
    assert!(out.command.x < 0.0, "toward the station: {:?}", out.command);
}

/// The separation the daemon asks for (lowered when over capacity) is the one the pairwise
/// rows use, and the diagnostics say which.
#[test]
fn the_step_keeps_the_separation_it_is_given() {
    let p = params(0.00195);
    let mut agent = Agent::new("r1", p.clone()).expect("valid");
    let state = OwnState {
        position: Vec2::new(1.0, 0.0),
        voltage: 8.0,
        v_m: 7.6,
        phase: Phase::Mission,
    };
    let own = p.battery.arrival_time(8.0, 7.6);
    // A peer 80 s away: too close for δ_t = 105 s, far enough for 70 s.
    let peers = [PeerView {
        id: "r2",
        t_a: own - 80.0,
        phase: Phase::Mission,
    }];
    let step = |agent: &mut Agent, delta_t| {
        agent
            .step(&StepInput {
                state,
                peers: &peers,
                u_nom: Vec2::zeros(),
                dt: DT,
                delta_t,
            })
            .expect("valid")
    };
    let full = step(&mut agent, None);
    assert_eq!(full.diagnostics.delta_t, 105.0);
    assert!(full.diagnostics.h_c_pair_min.is_some_and(|h| h < 0.0));
    let lowered = step(&mut agent, Some(70.0));
    assert_eq!(lowered.diagnostics.delta_t, 70.0);
    assert!(lowered.diagnostics.h_c_pair_min.is_some_and(|h| h > 0.0));
}
