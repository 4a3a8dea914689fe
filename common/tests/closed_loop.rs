//! Closed-loop tests of the agent step with a plant integrated here: single integrator with a
//! speed limit, exponential battery integrated exactly over each control period.

use homeward_common::agent::{table_5_1_params, Action, Agent, OwnState, PeerView, StepInput};
use homeward_common::battery::TABLE_5_1;
use homeward_common::cbf::DrainBound;
use homeward_common::wire::Phase;
use homeward_common::Vec2;

const DT: f64 = 0.1;

struct Robot {
    agent: Agent,
    state: OwnState,
    t_a: f64,
}

impl Robot {
    fn new(id: &str, position: Vec2, v_m: f64, delta_t: f64) -> Self {
        let agent = Agent::new(id, table_5_1_params(delta_t)).expect("valid params");
        let state = OwnState {
            position,
            voltage: 8.1,
            v_m,
            phase: Phase::Mission,
        };
        let t_a = agent.arrival_time(8.1, v_m);
        Self { agent, state, t_a }
    }

    /// Step the agent with `u_nom`, then the plant for `DT`.
    fn step(&mut self, u_nom: Vec2, peers: &[PeerView<'_>]) -> homeward_common::agent::StepOutput {
        let out = self
            .agent
            .step(&StepInput {
                state: self.state,
                peers,
                u_nom,
                dt: DT,
                delta_t: None,
            })
            .expect("valid input");
        let u_max = self.agent.params().u_max.expect("set");
        assert!(
            out.command.norm() <= u_max * (1.0 + 1e-6),
            "speed limit broken"
        );
        self.state.position += out.command * DT;
        self.state.voltage = self
            .agent
            .params()
            .battery
            .discharge(self.state.voltage, DT);
        self.state.v_m = out.v_m;
        self.state.phase = out.phase;
        self.t_a = out.t_a;
        out
    }
}

/// A mission that pulls the robot toward `target`, away from the station.
fn away(x: Vec2, target: Vec2) -> Vec2 {
    let u = 0.5 * (target - x);
    if u.norm() > 0.3 {
        u * (0.3 / u.norm())
    } else {
        u
    }
}

#[test]
fn single_robot_pulled_away_returns_with_a_bounded_margin() {
    let mut r = Robot::new("r0", Vec2::new(1.0, 0.0), 7.5, 165.0);
    let beta_s = r.agent.params().gains.beta_s;
    let target = Vec2::new(2.8, 2.8);
    let mut activation: Option<(f64, f64)> = None; // (time, h_s) when the energy row first bound
    let mut t = 0.0;
    let mut arrived = None;
    for _ in 0..200_000 {
        let v_before = r.state.voltage;
        let v_m_before = r.state.v_m;
        let out = r.step(away(r.state.position, target), &[]);
        let d = &out.diagnostics;
        if d.action == Action::Filtered {
            let h_s = d.h_s.expect("outside");
            assert!(h_s >= -1e-6, "h_s = {h_s} < 0 at t = {t}");
            assert!(v_before >= v_m_before - 1e-6, "V < V_m outside at t = {t}");
            if d.energy_binding && activation.is_none() {
                activation = Some((t, h_s));
            }
        } else {
            arrived = Some((t, v_before, v_m_before));
            break;
        }
        t += DT;
    }
    let (t_a, v_a, v_m_a) = arrived.expect("the robot came back");
    let (t_act, h_act) = activation.expect("the energy row bound before arrival");
    let margin = v_a - v_m_a;
    // Lemma 8: 0 ≤ V(t_a) − V_m ≤ h_s(T) e^{−β_s (t_a − T)}; the slack covers the last step.
    let bound = h_act * (-beta_s * (t_a - t_act)).exp();
    // Sampling: the robot is seen inside one control period after it crossed, having
    // discharged for up to that period, |V̇|·dt.
    let sampling = TABLE_5_1.k_e * TABLE_5_1.k_b * DT;
    assert!(margin >= -sampling, "arrived below V_m by {margin}");
    assert!(
        margin <= bound + 1e-3,
        "margin {margin} above Lemma 8 bound {bound}"
    );
    // On entry V_m jumps to V_lb (+ margin) (Theorem 5).
    assert_eq!(r.state.v_m, r.agent.params().v_m_floor());
    assert!(v_a >= 7.2, "arrived below V_lb");
    assert_eq!(r.state.phase, Phase::Charging);
}

/// A robot on a pack that drains at a constant `rate` (V/s), not as (5.6) says, pulled away
/// from the station until it comes back: its voltage on arrival and the least `h_d` seen. Its
/// speed limit is the return speed, so it cannot make up for a late turn by hurrying home.
fn linear_pack_sortie(drain_bound: Option<DrainBound>, rate: f64) -> (f64, f64) {
    let mut params = table_5_1_params(165.0);
    params.u_max = Some(params.v_r);
    params.drain_bound = drain_bound;
    let mut agent = Agent::new("r0", params).expect("valid params");
    let mut state = OwnState {
        position: Vec2::new(1.0, 0.0),
        voltage: 8.1,
        v_m: 7.5,
        phase: Phase::Mission,
    };
    let mut least_h_d = f64::INFINITY;
    for _ in 0..100_000 {
        let out = agent
            .step(&StepInput {
                state,
                peers: &[],
                u_nom: away(state.position, Vec2::new(2.8, 2.8)) / 3.0,
                dt: DT,
                delta_t: None,
            })
            .expect("valid input");
        if out.diagnostics.action != Action::Filtered {
            return (state.voltage, least_h_d);
        }
        least_h_d = least_h_d.min(out.diagnostics.h_drain.unwrap_or(f64::INFINITY));
        state.position += out.command * DT;
        state.voltage -= rate * DT;
        state.v_m = out.v_m;
        state.phase = out.phase;
    }
    panic!("the robot never came back");
}

#[test]
fn a_drain_bound_brings_home_a_robot_whose_pack_drains_faster_than_the_model() {
    // Table 5.1 drains at 1.4 mV/s when full and 0.35 mV/s near V_lb; this pack drains at
    // 2 mV/s throughout.
    let rate = 2e-3;
    let (unbounded, _) = linear_pack_sortie(None, rate);
    assert!(unbounded < 7.2, "the model alone arrived at {unbounded} V");
    let bound = DrainBound { rate, sag: 0.0 };
    let (v, least_h_d) = linear_pack_sortie(Some(bound), rate);
    // The drain during the control period in which the robot crosses is not priced.
    assert!(v >= 7.2 - rate * DT, "arrived at {v} V");
    assert!(least_h_d >= -1e-6, "h_d fell to {least_h_d}");
    // A sag raises V_m's floor by itself: h_d brings the robot in at V_m, the sag in hand.
    let sag = 5e-3;
    let (v, _) = linear_pack_sortie(Some(DrainBound { rate, sag }), rate);
    assert!(v >= 7.2 + sag - rate * DT, "arrived at {v} V");
}

#[test]
fn entering_the_station_sets_v_m_to_v_lb_and_holds_until_charged() {
    let mut r = Robot::new("r0", Vec2::new(0.1, 0.0), 7.6, 165.0);
    r.state.voltage = 7.7;
    let out = r.step(Vec2::new(0.2, 0.0), &[]);
    let floor = r.agent.params().v_m_floor();
    assert_eq!(out.v_m, floor);
    assert_eq!(out.phase, Phase::Charging);
    assert_eq!(out.diagnostics.action, Action::Hold);
    assert_eq!(out.command, Vec2::zeros());
    // Battery swapped: the mission's command passes and the robot leaves.
    r.state.voltage = 8.1;
    let out = r.step(Vec2::new(0.2, 0.0), &[]);
    assert_eq!(out.diagnostics.action, Action::Leave);
    assert_eq!(out.command, Vec2::new(0.2, 0.0));
    assert_eq!(out.v_m, floor, "V_m stays at V_lb after the jump");
    // Pulling away, the pack sags below V0 − charged_tolerance: the robot keeps leaving
    // (it would otherwise wait for a charge that is over).
    r.state.voltage = 8.1 - 0.005;
    let out = r.step(Vec2::new(0.2, 0.0), &[]);
    assert_eq!(out.diagnostics.action, Action::Leave);
    assert_eq!(out.command, Vec2::new(0.2, 0.0));
    // Outside, the latch is cleared: back inside low, it is held again.
    r.state.position = Vec2::new(1.0, 0.0);
    r.step(Vec2::new(0.2, 0.0), &[]);
    r.state.position = Vec2::new(0.1, 0.0);
    r.state.voltage = 7.7;
    let out = r.step(Vec2::new(0.2, 0.0), &[]);
    assert_eq!(out.diagnostics.action, Action::Hold);
}

#[test]
fn two_close_arrival_times_separate_by_delta_t() {
    let delta_t = 165.0;
    // Start 40 s apart in arrival time, well inside δ_t.
    let mut a = Robot::new("a", Vec2::new(1.5, 0.0), 7.50, delta_t);
    let b_vm = {
        let bat = a.agent.params().battery;
        bat.v_m_for_advance(7.50, -40.0)
    };
    let mut b = Robot::new("b", Vec2::new(-1.5, 0.0), b_vm, delta_t);
    let (v_lb, v_m_max) = (a.agent.params().v_m_floor(), a.agent.params().v_m_max);
    let mut separated_at = None;
    for k in 0..20_000 {
        let pa = [PeerView {
            id: "b",
            t_a: b.t_a,
            phase: b.state.phase,
        }];
        let pb = [PeerView {
            id: "a",
            t_a: a.t_a,
            phase: a.state.phase,
        }];
        // Missions that hover: the robots stay put, so only V_m moves.
        a.step(Vec2::zeros(), &pa);
        b.step(Vec2::zeros(), &pb);
        for r in [&a, &b] {
            assert!(
                r.state.v_m >= v_lb - 1e-9 && r.state.v_m <= v_m_max + 1e-9,
                "V_m bound broken"
            );
        }
        let gap = (a.t_a - b.t_a).abs();
        if gap >= delta_t * 0.99 && separated_at.is_none() {
            separated_at = Some(k as f64 * DT);
        }
        if let Some(t) = separated_at {
            // Once separated, stay separated (forward invariance of C_ij).
            assert!(
                gap >= delta_t * 0.99,
                "separation lost at t = {} after {t}",
                k as f64 * DT
            );
            if k as f64 * DT > t + 100.0 {
                break;
            }
        }
    }
    let t = separated_at.expect("separated in bounded time");
    assert!(t < 600.0, "took {t} s");
}

/// Three robots 15 s short of `δ_t` in a line, the last at its `V_m` floor (it cannot arrive
/// later): the middle one is squeezed, so the composition (5.33) has no solution for it. The
/// balanced stage lets it pass its deficit to the first, which has room ahead: the line opens
/// to `δ_t` instead of freezing.
#[test]
fn a_squeezed_line_opens_to_delta_t() {
    use homeward_common::agent::Relaxation;
    let delta_t = 165.0;
    let params = table_5_1_params(delta_t);
    let (bat, floor) = (params.battery, params.v_m_floor());
    let t_c = bat.full_discharge_time(floor);
    let names = ["a", "b", "c"];
    let mut robots: Vec<Robot> = (0..3)
        .map(|k| {
            let t = t_c - (2 - k) as f64 * (delta_t - 15.0);
            let v_m = bat.discharge(bat.v0(), t).max(floor);
            let x = Vec2::new(1.5 * (k as f64 - 1.0), 1.0);
            Robot::new(names[k], x, v_m, delta_t)
        })
        .collect();
    let mut balanced = 0;
    let mut opened_at = None;
    for k in 0..6_000 {
        let snapshot: Vec<(f64, Phase)> = robots.iter().map(|r| (r.t_a, r.state.phase)).collect();
        for (i, r) in robots.iter_mut().enumerate() {
            let peers: Vec<PeerView<'_>> = (0..3)
                .filter(|j| *j != i)
                .map(|j| PeerView {
                    id: names[j],
                    t_a: snapshot[j].0,
                    phase: snapshot[j].1,
                })
                .collect();
            let out = r.step(Vec2::zeros(), &peers);
            balanced += usize::from(out.diagnostics.relaxation == Relaxation::Balanced);
            assert!(r.state.v_m >= floor - 1e-12, "V_m below its floor");
        }
        let gaps = [robots[1].t_a - robots[0].t_a, robots[2].t_a - robots[1].t_a];
        if gaps.iter().all(|g| *g >= 0.99 * delta_t) {
            opened_at = Some(k as f64 * DT);
            break;
        }
    }
    assert!(balanced > 0, "the squeeze never reached the balanced stage");
    let t = opened_at.expect("the line opened");
    assert!(t < 400.0, "took {t} s");
}

/// A robot next in line keeps `δ_t` from a peer that has just arrived (the thesis leaves
/// charging robots out); one that arrived `δ_t` ago no longer counts.
#[test]
fn the_next_robot_keeps_delta_t_from_the_last_arrival() {
    let delta_t = 165.0;
    let params = table_5_1_params(delta_t);
    let bat = params.battery;
    // Own arrival 140 s ahead, the peer arrived 10 s ago: 15 s short.
    let v_m = bat.discharge(8.1, 140.0);
    let mut r = Robot::new("b", Vec2::new(1.5, 0.0), v_m, delta_t);
    let recent = [PeerView {
        id: "a",
        t_a: -10.0,
        phase: Phase::Charging,
    }];
    let out = r.step(Vec2::zeros(), &recent);
    assert_eq!(out.diagnostics.peers_considered, 1);
    assert!(out.eta < 0.0, "must arrive later: η = {}", out.eta);
    let old = [PeerView {
        id: "a",
        t_a: -(delta_t + 1.0),
        phase: Phase::Charging,
    }];
    let out = r.step(Vec2::zeros(), &old);
    assert_eq!(out.diagnostics.peers_considered, 0);
}

#[test]
fn the_spacing_guard_widens_the_separation_the_pairs_keep() {
    let delta_t = 100.0;
    let bat = table_5_1_params(delta_t).battery;
    // The peer arrives 101 s after this robot: 1 % more than δ_t, 0.5 % less than δ_t·1.015.
    let v_m = bat.discharge(8.1, 300.0);
    let peer = [PeerView {
        id: "b",
        t_a: 401.0,
        phase: Phase::Mission,
    }];
    let mut plain = Robot::new("a", Vec2::new(1.5, 0.0), v_m, delta_t);
    let out = plain.step(Vec2::zeros(), &peer);
    let h = out.diagnostics.h_c_pair_min.expect("a pair");
    assert!(h > 0.0, "without a guard the pair has room: h = {h}");
    let mut guarded = Robot::new("a", Vec2::new(1.5, 0.0), v_m, delta_t);
    guarded.agent.set_spacing_guard(0.015).expect("in range");
    let out = guarded.step(Vec2::zeros(), &peer);
    let h = out.diagnostics.h_c_pair_min.expect("a pair");
    assert!(h < 0.0, "with the guard it is short: h = {h}");
    assert!(out.eta > 0.0, "must arrive earlier: η = {}", out.eta);
    assert_eq!(
        out.diagnostics.delta_t, delta_t,
        "the agreed δ_t is reported"
    );
    for bad in [-0.01, 0.25, f64::NAN] {
        assert!(guarded.agent.set_spacing_guard(bad).is_err(), "{bad}");
    }
}

mod invariants {
    use super::*;
    use homeward_common::agent::{AgentParams, StepError};
    use homeward_common::battery::{BatteryError, ExponentialBattery};
    use homeward_common::check::ValueError;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// From any safe start, with a mission pulling anywhere, `V ≥ V_lb` and `h_s ≥ 0` at every
        /// control step until the robot is back in the station. `h_s` is held to the continuous
        /// condition only at the samples, so between them it can dip by the zero-order-hold
        /// error (seen: −9e-6 V at k_e = 0.019, β_s = 0.02); the agent's `v_lb_margin` exists to
        /// absorb exactly that, so the dip must stay below it.
        #[test]
        fn the_energy_barrier_stays_non_negative_in_closed_loop(
            k_e in 0.002f64..0.02,
            angle in 0.0f64..std::f64::consts::TAU,
            d0 in 0.5f64..2.5,
            target_angle in 0.0f64..std::f64::consts::TAU,
            v_m in 7.25f64..7.8,
            beta_s in 0.02f64..1.0,
        ) {
            let mut params: AgentParams = table_5_1_params(100.0);
            params.battery = TABLE_5_1.with_k_e(k_e).expect("valid");
            params.gains.beta_s = beta_s;
            let mut agent = Agent::new("p", params.clone()).expect("valid");
            let mut state = OwnState {
                position: Vec2::new(d0 * angle.cos(), d0 * angle.sin()),
                voltage: 8.1,
                v_m,
                phase: Phase::Mission,
            };
            let target = 2.8 * Vec2::new(target_angle.cos(), target_angle.sin());
            let b = params.battery;
            // Only starts inside the safe set count.
            prop_assume!(8.1 - v_m - b.return_voltage(d0, 0.3, 0.1) > 0.0);
            let mut arrived = false;
            for _ in 0..100_000 {
                let out = agent
                    .step(&StepInput { state, peers: &[], u_nom: away(state.position, target), dt: DT, delta_t: None })
                    .expect("valid input");
                prop_assert!(state.voltage >= 7.2, "V below V_lb");
                if out.diagnostics.action != Action::Filtered {
                    arrived = true;
                    break;
                }
                let h_s = out.diagnostics.h_s.expect("outside");
                prop_assert!(h_s >= -params.v_lb_margin, "h_s = {}", h_s);
                state.position += out.command * DT;
                state.voltage = b.discharge(state.voltage, DT);
                state.v_m = out.v_m;
                state.phase = out.phase;
            }
            prop_assert!(arrived, "never came back");
        }

        /// With the online estimator, against a battery that is not the configured one (either
        /// direction, up to +15 % on `k_e` and ±10 % on `k_b`), with measurement noise and a
        /// load sag: the true voltage never falls below `V_lb` before the robot is home.
        #[test]
        fn with_the_estimator_a_mismatched_battery_never_goes_below_v_lb(
            k_e_err in -0.1f64..0.15,
            k_b_err in -0.1f64..0.1,
            noise in 0.0f64..0.02,
            sag in 0.0f64..0.1,
            angle in 0.0f64..std::f64::consts::TAU,
            target_angle in 0.0f64..std::f64::consts::TAU,
            seed in 0u64..1000,
        ) {
            use homeward_common::estimator::{BatteryEstimator, EstimatorSettings};
            use rand::Rng;
            use rand_chacha::rand_core::SeedableRng;
            let params: AgentParams = table_5_1_params(100.0);
            let mut agent = Agent::new("e", params.clone()).expect("valid");
            let settings = EstimatorSettings { enabled: true, ..EstimatorSettings::default() };
            let mut est = BatteryEstimator::new(settings, params.battery, params.v_lb).expect("valid");
            let truth = ExponentialBattery::new(TABLE_5_1.v0, TABLE_5_1.k_b * (1.0 + k_b_err), TABLE_5_1.k_e * (1.0 + k_e_err))
                .expect("valid");
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut state = OwnState {
                position: Vec2::new(1.0 * angle.cos(), 1.0 * angle.sin()),
                voltage: 8.1,
                v_m: params.v_m_floor(),
                phase: Phase::Mission,
            };
            let mut v_true = 8.1;
            let mut load = 0.0;
            let target = 2.8 * Vec2::new(target_angle.cos(), target_angle.sin());
            let mut arrived = false;
            for _ in 0..40_000 {
                let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
                let u2: f64 = rng.gen();
                let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                let measured = v_true - sag * load + noise * g;
                let r = est.observe(DT, measured, load, true);
                agent.set_battery(r.model).expect("the fit is a valid model");
                agent.set_reserve(Some(r.reserve)).expect("the bound is a valid model");
                state.voltage = r.voltage;
                let out = agent
                    .step(&StepInput { state, peers: &[], u_nom: away(state.position, target), dt: DT, delta_t: None })
                    .expect("valid input");
                prop_assert!(v_true >= 7.2, "true V {} below V_lb", v_true);
                if out.diagnostics.action != Action::Filtered {
                    arrived = true;
                    break;
                }
                state.position += out.command * DT;
                load = out.command.norm();
                v_true = truth.discharge(v_true, DT);
                state.v_m = out.v_m;
                state.phase = out.phase;
            }
            prop_assert!(arrived, "never came back");
        }
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let mut agent = Agent::new("r", table_5_1_params(100.0)).expect("valid");
        let ok = OwnState {
            position: Vec2::new(1.0, 0.0),
            voltage: 8.0,
            v_m: 7.5,
            phase: Phase::Mission,
        };
        let step = |agent: &mut Agent, state: OwnState, u: Vec2| {
            agent.step(&StepInput {
                state,
                peers: &[],
                u_nom: u,
                dt: DT,
                delta_t: None,
            })
        };
        let nan_pos = OwnState {
            position: Vec2::new(f64::NAN, 0.0),
            ..ok
        };
        assert!(matches!(
            step(&mut agent, nan_pos, Vec2::zeros()),
            Err(StepError::Value(ValueError {
                name: "position.x",
                ..
            }))
        ));
        let negative = OwnState {
            voltage: -1.0,
            ..ok
        };
        assert!(matches!(
            step(&mut agent, negative, Vec2::zeros()),
            Err(StepError::Value(ValueError {
                name: "voltage",
                ..
            }))
        ));
        let below_floor = OwnState { voltage: 6.5, ..ok };
        assert!(matches!(
            step(&mut agent, below_floor, Vec2::zeros()),
            Err(StepError::Battery(BatteryError::VoltageBelowFloor {
                name: "voltage",
                ..
            }))
        ));
        assert!(matches!(
            step(&mut agent, ok, Vec2::new(0.0, f64::INFINITY)),
            Err(StepError::Value(ValueError {
                name: "u_nom.y",
                ..
            }))
        ));
        let peers = [PeerView {
            id: "x",
            t_a: f64::NAN,
            phase: Phase::Mission,
        }];
        assert!(matches!(
            agent.step(&StepInput {
                state: ok,
                peers: &peers,
                u_nom: Vec2::zeros(),
                dt: DT,
                delta_t: None,
            }),
            Err(StepError::PeerNotFinite { .. })
        ));
        // The state is untouched by refused inputs: a good step still works.
        assert!(step(&mut agent, ok, Vec2::zeros()).is_ok());
        // Invalid configurations name the parameter.
        let mut p = table_5_1_params(100.0);
        p.v_lb = 6.8; // below V0 − k_b = 6.9089
        assert!(matches!(
            Agent::new("r", p),
            Err(StepError::Battery(
                BatteryError::LowerBoundBelowFloor { .. }
            ))
        ));
        let mut p = table_5_1_params(100.0);
        p.u_max = Some(0.05); // below v_r
        assert!(matches!(
            Agent::new("r", p),
            Err(StepError::ReturnTooFast { .. })
        ));
        let mut p = table_5_1_params(f64::NAN);
        p.gains.beta_s = 1.0;
        assert!(matches!(
            Agent::new("r", p),
            Err(StepError::Value(ValueError {
                name: "delta_t",
                ..
            }))
        ));
    }

    #[test]
    fn equal_arrival_times_are_split_by_robot_id() {
        // Two robots with identical state (Remark 4): the tie floor and the id order push
        // them apart in opposite directions instead of dividing by zero.
        let mut a = Robot::new("a", Vec2::new(1.0, 0.0), 7.5, 100.0);
        let mut b = Robot::new("b", Vec2::new(-1.0, 0.0), 7.5, 100.0);
        let pa = [PeerView {
            id: "b",
            t_a: b.t_a,
            phase: Phase::Mission,
        }];
        let pb = [PeerView {
            id: "a",
            t_a: a.t_a,
            phase: Phase::Mission,
        }];
        let oa = a.step(Vec2::zeros(), &pa);
        let ob = b.step(Vec2::zeros(), &pb);
        assert!(oa.eta > 0.0, "a is treated as earlier: V_m rises");
        assert!(ob.eta < 0.0, "b is treated as later: V_m falls {ob:?}");
        assert!(oa.diagnostics.h_c.is_finite());
    }
}

#[test]
fn the_drain_bound_reads_the_lower_of_the_raw_voltage_and_the_estimate() {
    use homeward_common::agent::Reserve;
    let mut params = table_5_1_params(165.0);
    params.drain_bound = Some(DrainBound {
        rate: 1e-3,
        sag: 0.0,
    });
    let battery = params.battery;
    let mut agent = Agent::new("r0", params).expect("valid params");
    let input = StepInput {
        state: OwnState {
            position: Vec2::new(2.0, 0.0),
            voltage: 7.8,
            v_m: 7.5,
            phase: Phase::Mission,
        },
        peers: &[],
        u_nom: Vec2::zeros(),
        dt: DT,
        delta_t: None,
    };
    let mut h_drain = |reserve: Option<Reserve>| {
        agent.set_reserve(reserve).expect("valid reserve");
        let out = agent.step(&input).expect("valid input");
        out.diagnostics.h_drain.expect("a bound is set")
    };
    let raw = h_drain(None);
    let with = |measured| {
        Some(Reserve {
            battery,
            voltage_margin: 0.01,
            measured: Some(measured),
        })
    };
    // An estimate that lags above the pack: the raw 7.75 V counts.
    assert!((raw - h_drain(with(7.75)) - 0.05).abs() < 1e-9);
    // A raw reading above the estimate: the estimate less its margin, 7.79 V.
    assert!((raw - h_drain(with(7.9)) - 0.01).abs() < 1e-9);
}
