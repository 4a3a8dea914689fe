use super::*;
use crate::capacity::LinearCapacity;
use crate::filter::Resolution;
use proptest::prelude::*;

fn params() -> LinearParams {
    LinearParams::section_4_5_1(Some(0.3))
}

fn close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() < tol, "{a} vs {b}");
}

fn peer(id: &str, t_a: f64, phase: Phase) -> PeerView<'_> {
    PeerView { id, t_a, phase }
}

#[test]
fn table_4_1_gives_the_thesis_capacity_and_recharge_time() {
    let c = LinearCapacity::new(TABLE_4_1, u64::from(SECTION_4_5_1_ROBOTS)).expect("valid");
    // (4.32): 1.024 · 3.2 / (0.012 · (1 + 2.024 · 6)) = 3.2768 / 0.157728 = 20.775 s.
    close(c.delta_t_cr(), 20.775, 1e-3);
    // (E_max − E_lb)/k_ch = 3.2/0.5 = 6.4 s (the text of §4.5.1 rounds it to 6).
    close(c.recharge_time(), 6.4, 1e-12);
    assert!(c
        .check(Some(SECTION_4_5_1_DELTA_T))
        .expect("valid")
        .is_feasible());
}

#[test]
fn battery_rate_and_arrival_time() {
    // (4.6) and (4.12): (12 − 10.4)/0.012 = 133.33 s.
    assert_eq!(TABLE_4_1.rate(false), -0.012);
    assert_eq!(TABLE_4_1.rate(true), 0.5);
    close(TABLE_4_1.arrival_time(12.0, 10.4), 133.333_333, 1e-5);
}

#[test]
fn energy_barrier_by_hand() {
    let p = params();
    // D = 1: h_s = 12 − 11 − 0.2 ln 5 = 1 − 0.321888 = 0.678112; L_g = −0.2/1 · (1, 0).
    let b = energy_barrier(&p, Vec2::new(1.0, 0.0), 12.0, 11.0).expect("valid");
    close(b.h, 0.678_112, 1e-6);
    close(b.gain[0], -0.2, 1e-12);
    close(b.gain[1], 0.0, 1e-12);
    assert_eq!(b.gain[2], -1.0);
    assert_eq!(b.drift, -0.012);
    // D = 2 on the y axis: h_s = 1 − 0.2 ln 10 = 0.539483; L_g = −0.2/4 · (0, 2) = (0, −0.1).
    let b = energy_barrier(&p, Vec2::new(0.0, 2.0), 12.0, 11.0).expect("valid");
    close(b.h, 0.539_483, 1e-6);
    close(b.gain[1], -0.1, 1e-12);
    assert!(matches!(
        energy_barrier(&p, Vec2::zeros(), 12.0, 11.0),
        Err(LinearError::Cbf(CbfError::ZeroDistance { .. }))
    ));
}

#[test]
fn energy_gain_matches_finite_difference() {
    let p = params();
    let x = Vec2::new(1.3, -0.8);
    let h = |x: Vec2| energy_barrier(&p, x, 12.5, 10.7).expect("valid").h;
    let b = energy_barrier(&p, x, 12.5, 10.7).expect("valid");
    let e = 1e-6;
    close(
        b.gain[0],
        (h(x + Vec2::new(e, 0.0)) - h(x - Vec2::new(e, 0.0))) / (2.0 * e),
        1e-7,
    );
    close(
        b.gain[1],
        (h(x + Vec2::new(0.0, e)) - h(x - Vec2::new(0.0, e))) / (2.0 * e),
        1e-7,
    );
}

#[test]
fn overcharge_barrier_by_hand() {
    let p = params();
    // D = 0.1: h_ov = 13.2 − 13 + 0.5 ln 0.5 = 0.2 − 0.346574 = −0.146574;
    // L_g = 0.5/0.01 · (0.1, 0) = (5, 0) (4.20); drift −k_ch.
    let b = overcharge_barrier(&p, Vec2::new(0.1, 0.0), 13.0).expect("valid");
    close(b.h, -0.146_574, 1e-6);
    close(b.gain[0], 5.0, 1e-12);
    assert_eq!(b.gain[2], 0.0);
    assert_eq!(b.drift, -0.5);
}

#[test]
fn switching_gain_and_remark_2() {
    let g = LinearGains::default();
    assert_eq!(switching_gain(&g, false), 1.0);
    assert_eq!(switching_gain(&g, true), 0.001);
    assert_eq!(remark_2(true, 0.0), Yield::Neither);
    assert_eq!(remark_2(false, 1.0), Yield::Neither);
    assert_eq!(remark_2(true, -1e-9), Yield::Energy);
    assert_eq!(remark_2(false, -1e-9), Yield::Overcharge);
}

#[test]
fn conflict_margin_is_4_22() {
    let p = params();
    let x = Vec2::new(0.1, 0.0);
    let s = energy_barrier(&p, x, 13.0, 10.0).expect("valid");
    let ov = overcharge_barrier(&p, x, 13.0).expect("valid");
    // h_s = 3 + 0.2 ln 2 = 3.138629; (0.001 · 3.138629 − 0.012)/0.2 = −0.044307;
    // (k_ch − β_ov h_ov)/k_ov = (0.5 + 5 · 0.1465736)/0.5 = 2.465736; margin = −2.510043.
    close(s.h, 3.138_629, 1e-6);
    let m = conflict_margin(&p.gains, 0.001, &s, &ov);
    close(m, -2.510_043, 1e-6);
    let direct = (0.001 * s.h - 0.012) / 0.2 - (0.5 - 5.0 * ov.h) / 0.5;
    close(m, direct, 1e-12);
}

#[test]
fn pair_and_lower_bound_by_hand() {
    // T_Li = 100, T_Lj = 90, δ_t = 20: h = ln 0.5 = −0.693147; gain −1/(0.012 · 10) = −8.3333.
    let b = arrival_pair(0.012, 100.0, 90.0, 20.0, 0.01, TieBreak::SelfFirst);
    close(b.h, -std::f64::consts::LN_2, 1e-12);
    close(b.gain[2], -8.333_333, 1e-6);
    // α = 0.5 · sign(h) |h|^0.5 = −0.5 · 0.832555 = −0.416277 (4.46).
    close(alpha_power(0.5, 0.5, b.h), -0.416_277, 1e-6);
    // A tie is oriented by id: the robot that sorts first counts as earlier (gain > 0).
    let t = arrival_pair(0.012, 50.0, 50.0, 20.0, 0.01, TieBreak::SelfFirst);
    assert!(t.gain[2] > 0.0);
    let l = lower_bound(10.5, 10.0, 1.0);
    close(l.h, 0.5, 1e-12);
    assert_eq!(l.gain, [0.0, 0.0, 1.0]);
    close(alpha_power(0.5, 0.5, l.h), 0.353_553, 1e-6);
}

#[test]
fn algorithm_1_picks_the_closest_pair_or_the_bound() {
    let p = params();
    let peers = [
        peer("b", 90.0, Phase::Mission),
        peer("c", 150.0, Phase::Mission),
    ];
    // h_c(b) = −0.693 < h_L = 1: the pair with b, γ_h.
    let c = algorithm_1(&p, "a", 100.0, false, 11.0, &peers);
    assert_eq!(
        c.choice,
        Choice::Pair {
            peer: "b".into(),
            h: (0.5f64).ln()
        }
    );
    close(c.alpha, -0.416_277, 1e-6);
    // A robot in the region coordinates with γ = 0 (4.47).
    let c = algorithm_1(&p, "a", 100.0, true, 11.0, &peers);
    assert_eq!(c.alpha, 0.0);
    // Both peers well apart (ln(30/20) = 0.405 > h_L = 0.2): the lower bound.
    let far = [peer("b", 130.0, Phase::Mission)];
    let c = algorithm_1(&p, "a", 100.0, false, 10.2, &far);
    assert!(matches!(c.choice, Choice::LowerBound { h } if (h - 0.2).abs() < 1e-12));
    // A peer that arrived 30 s ago no longer counts; one 5 s ago does, with γ_h (its T_L is
    // fixed in the past, not (4.12)'s rising one).
    let old = [peer("b", -30.0, Phase::Charging)];
    let c = algorithm_1(&p, "a", 1.0, false, 11.0, &old);
    assert!(matches!(c.choice, Choice::LowerBound { .. }));
    let fresh = [peer("b", -5.0, Phase::Charging)];
    let c = algorithm_1(&p, "a", 1.0, false, 11.0, &fresh);
    assert!(matches!(c.choice, Choice::Pair { .. }));
    // h = ln(6/20) = −1.203973; α = −0.5 · 1.203973^0.5 = −0.548628.
    close(c.alpha, -0.548_628, 1e-6);
}

#[test]
fn params_are_checked() {
    assert!(params().validate().is_ok());
    let mut p = params();
    p.gains.beta_l = 2.0;
    assert!(p.validate().is_err());
    let mut p = params();
    p.gains.rho = 1.0;
    assert!(p.validate().is_err());
    // 0.5 · 0.2 / 0.3 = 0.333 > 0.3.
    let mut p = params();
    p.gains.k_ov = 0.3;
    assert!(matches!(
        p.validate(),
        Err(LinearError::Value(ValueError { name: "k_ov", .. }))
    ));
    assert!(LinearAgent::new("a", p).is_err());
}

fn agent() -> LinearAgent {
    LinearAgent::new("a", params()).expect("valid")
}

fn input(x: Vec2, e: f64, e_min: f64, u_nom: Vec2) -> LinearInput<'static> {
    LinearInput {
        position: x,
        energy: e,
        e_min,
        peers: &[],
        u_nom,
        dt: 0.1,
    }
}

#[test]
fn a_full_robot_far_out_keeps_its_mission() {
    let out = agent()
        .step(&input(Vec2::new(2.0, 1.0), 13.0, 10.5, Vec2::new(0.1, 0.0)))
        .expect("valid");
    assert_eq!(out.motion, Resolution::PassedThrough);
    assert_eq!(out.eta, 0.0);
    assert_eq!(out.u, Vec2::new(0.1, 0.0));
}

#[test]
fn a_robot_at_its_threshold_heads_home() {
    let p = params();
    let x = Vec2::new(2.0, 0.0);
    // h_s = 0: E = E_min + 0.2 ln 10.
    let e_min = 10.3;
    let e = e_min + 0.2 * 10f64.ln();
    let out = agent()
        .step(&input(x, e, e_min, Vec2::new(0.2, 0.0)))
        .expect("valid");
    assert_eq!(out.motion, Resolution::Modified);
    // (4.14) at h_s = 0: radial speed at least k_e D/k_c = 0.012 · 2/0.2 = 0.12 m/s inward.
    assert!(out.u.x <= -p.holding_speed(2.0) + 1e-6, "{:?}", out.u);
}

#[test]
fn the_switching_gain_holds_a_charging_robot_in() {
    // Lemma 3: just in, nearly empty, the mission pulling out: the robot moves inward.
    let out = agent()
        .step(&input(
            Vec2::new(0.15, 0.0),
            10.4,
            10.3,
            Vec2::new(0.3, 0.0),
        ))
        .expect("valid");
    assert!(out.inside);
    assert_eq!(out.yielded, Yield::Neither);
    assert!(out.u.x < 0.0, "{:?}", out.u);
}

#[test]
fn a_full_robot_is_ejected() {
    // Remark 2: E near E_max inside, the rows conflict, h_s yields and h_ov pushes out.
    let out = agent()
        .step(&input(Vec2::new(0.1, 0.0), 13.1, 10.3, Vec2::zeros()))
        .expect("valid");
    assert_eq!(out.yielded, Yield::Energy);
    assert!(out.u.x > 0.0, "{:?}", out.u);
}

#[test]
fn coordination_moves_e_min_the_right_way() {
    let mut a = agent();
    // Own T_L = (12 − 10.8)/0.012 = 100 s; the peer lands at 90 s: arrive later, lower E_min.
    let peers = [peer("b", 90.0, Phase::Mission)];
    let mut inp = input(Vec2::new(2.0, 0.0), 12.0, 10.8, Vec2::zeros());
    inp.peers = &peers;
    let out = a.step(&inp).expect("valid");
    // η ≤ −0.416277/8.3333 = −0.049953, the least change.
    close(out.eta, -0.049_953, 1e-5);
    close(out.e_min, 10.8 - 0.004_995_3, 1e-6);
    // Near E_lb the floor E_min + η dt ≥ E_lb wins over the pair.
    inp.e_min = 10.001;
    inp.energy = 10.001 + 1.2;
    let out = a.step(&inp).expect("valid");
    assert!(out.e_min >= 10.0 - 1e-9, "{}", out.e_min);
}

proptest! {
    /// With `h_s ≥ 0` outside the region and a fixed `E_min`, one step of the single
    /// integrator under the filtered `u` keeps `h_s` above `(1 − β dt) h_s`: the discrete form
    /// of `ḣ_s ≥ −β h_s`, the curvature of `ln D` over the step charged in the row's drift
    /// (`step_curvature`), so `h_s ≥ 0` is kept step by step.
    #[test]
    fn one_step_keeps_h_s(
        d in 0.3f64..4.0,
        angle in -3.2f64..3.2,
        // Between the floor E_lb + k_e dt and the ceiling Ē_m = 11.50 (4.28), so that η = 0.
        e_min in 10.01f64..11.49,
        // Half the cases within a few mV of the rim of h_s, where the row binds and the chord
        // across it is what could break the bound.
        spare in prop_oneof![0.0f64..0.003, 0.0f64..1.5],
        ux in -0.3f64..0.3,
        uy in -0.3f64..0.3,
        dt in 0.01f64..0.2,
    ) {
        let p = params();
        let x = Vec2::new(d * angle.cos(), d * angle.sin());
        let e = e_min + p.gains.k_c * (d / p.station.radius).ln() + spare;
        let mut a = agent();
        let mut inp = input(x, e, e_min, Vec2::new(ux, uy));
        inp.dt = dt;
        let out = a.step(&inp).expect("valid");
        prop_assert!(!matches!(out.motion, Resolution::Fallback { .. }), "{:?}", out.motion);
        prop_assert_eq!(out.eta, 0.0);
        let x1 = x + out.u * dt;
        // The worst case of (4.6): discharging the whole step.
        let e1 = e - p.battery.k_e() * dt;
        let h1 = e1 - e_min - p.gains.k_c * ((x1 - p.station.center).norm() / p.station.radius).ln();
        let bound = (1.0 - p.gains.beta_h * dt) * out.h_s;
        prop_assert!(h1 >= bound - 1e-9, "h1 {} bound {} h0 {}", h1, bound, out.h_s);
    }

    /// Inside the region the QP never falls back (Remark 2 leaves rows the speed limit can
    /// meet), and with `h_ov ≥ 0` one charging step keeps `h_ov` as `ḣ_ov ≥ −β_ov h_ov` asks,
    /// up to the curvature of `ln D` over the step.
    #[test]
    fn one_step_inside_keeps_h_ov(
        d in 0.05f64..0.2,
        angle in -3.2f64..3.2,
        spare in 0.0f64..3.0,
        e_min in 10.0f64..11.0,
        ux in -0.3f64..0.3,
        uy in -0.3f64..0.3,
    ) {
        let p = params();
        let dt = 0.01;
        let x = Vec2::new(d * angle.cos(), d * angle.sin());
        let e = p.battery.e_max() + p.gains.k_ov * (d / p.station.radius).ln() - spare;
        prop_assume!(e >= e_min);
        let out = agent().step(&LinearInput {
            dt,
            ..input(x, e, e_min, Vec2::new(ux, uy))
        }).expect("valid");
        prop_assert!(!matches!(out.motion, Resolution::Fallback { .. }), "{:?}", out.motion);
        let x1 = x + out.u * dt;
        let e1 = e + p.battery.k_ch() * dt;
        let h1 = p.battery.e_max() - e1
            + p.gains.k_ov * ((x1 - p.station.center).norm() / p.station.radius).ln();
        let step = out.u.norm() * dt;
        let d_min = d - step;
        let bound = (1.0 - p.gains.beta_ov * dt) * out.h_ov
            - 0.5 * p.gains.k_ov * step * step / (d_min * d_min);
        prop_assert!(h1 >= bound - 1e-9, "h1 {} bound {} h0 {}", h1, bound, out.h_ov);
    }
}

/// `T_L = 50` s at the ceiling `Ē_m` (4.28), 2 m out, `h_s` well above 0.
fn at_the_ceiling() -> (f64, f64) {
    let e_min = crate::capacity::linear_e_m_bar(&TABLE_4_1, SECTION_4_5_1_DELTA_T);
    (e_min + 50.0 * TABLE_4_1.k_e(), e_min)
}

#[test]
fn a_robot_at_the_ceiling_passes_behind_a_peer_that_does_not_move() {
    let p = params();
    let mut a = agent();
    let (e, mut e_min) = at_the_ceiling();
    let x = Vec2::new(2.0, 0.0);
    // The peer lands 5 s after us and does not move later (at its floor): its T_L falls at
    // 1 s/s. Getting ahead of it needs E_min above Ē_m; the first step stays at the ceiling.
    let mut inp = input(x, e, e_min, Vec2::zeros());
    let peers = [peer("b", 55.0, Phase::Mission)];
    inp.peers = &peers;
    let first = a.step(&inp).expect("valid");
    assert!(
        matches!(first.choice, Choice::Pair { .. }),
        "{:?}",
        first.choice
    );
    assert!(first.eta <= 1e-9, "{}", first.eta);
    // One step later the gap has not opened: the robot passes behind the peer.
    let (mut own, mut other) = (e, 55.0 - inp.dt);
    for _ in 0..400 {
        let t_l = p.battery.arrival_time(own, e_min);
        let peers = [peer("b", other, Phase::Mission)];
        let out = a
            .step(&LinearInput {
                peers: &peers,
                ..input(x, own, e_min, Vec2::zeros())
            })
            .expect("valid");
        if t_l - other >= p.delta_t {
            // Behind it by δ_t: back to Algorithm 1, and the pair is safe.
            assert!(
                matches!(out.choice, Choice::Pair { h, .. } if h >= 0.0),
                "{out:?}"
            );
            return;
        }
        assert!(
            matches!(out.choice, Choice::Pass { .. }),
            "{:?}",
            out.choice
        );
        assert!(out.eta < 0.0, "{}", out.eta);
        assert!(out.e_min >= p.battery.e_lb(), "{}", out.e_min);
        e_min = out.e_min;
        own -= p.battery.k_e() * inp.dt;
        other -= inp.dt;
    }
    panic!("never got δ_t behind the peer");
}

#[test]
fn a_robot_at_the_ceiling_waits_for_a_peer_that_moves_later() {
    let mut a = agent();
    let (e, e_min) = at_the_ceiling();
    let x = Vec2::new(2.0, 0.0);
    // The peer opens the gap by 2 s per second: it is doing the work (Theorem 3).
    for k in 0..3 {
        let other = 55.0 + k as f64 * 0.1;
        let peers = [peer("b", other, Phase::Mission)];
        let out = a
            .step(&LinearInput {
                peers: &peers,
                ..input(x, e - 0.0012 * k as f64, e_min, Vec2::zeros())
            })
            .expect("valid");
        assert!(
            matches!(out.choice, Choice::Pair { .. }),
            "{:?}",
            out.choice
        );
        assert!(out.eta.abs() < 1e-9, "{}", out.eta);
    }
}

#[test]
fn e_min_rises_no_faster_than_h_s_can_follow() {
    let p = params();
    // h_s = 0 at D = 2 (E = E_min + 0.2 ln 10), T_L = 38.4 s, the peer 9.6 s behind: the pair
    // row asks η ≥ 0.5 · √0.734 · 0.012 · 9.6 ≈ 0.049 V/s, but h_s follows at most
    // β_h h_s − k_e + k_c u_max/D = 0 − 0.012 + 0.2 · 0.3/2 = 0.018 V/s from there.
    let x = Vec2::new(2.0, 0.0);
    let e_min = 10.8;
    let e = e_min + 0.2 * 10f64.ln();
    let t_l = p.battery.arrival_time(e, e_min);
    let peers = [peer("b", t_l + 9.6, Phase::Mission)];
    let mut inp = input(x, e, e_min, Vec2::zeros());
    inp.peers = &peers;
    let out = agent().step(&inp).expect("valid");
    // Less the chord's cost over the step: ½ 0.2 (0.03)²/(1.97² · 0.1) = 0.23 mV/s at 2 m.
    let chord = super::agent::step_curvature(&p, 2.0, inp.dt);
    close(
        chord,
        0.5 * 0.2 * 0.03f64.powi(2) / (1.97f64.powi(2) * 0.1),
        1e-12,
    );
    close(out.eta, 0.018 - chord, 1e-6);
    assert!(
        !matches!(out.motion, Resolution::Fallback { .. }),
        "{:?}",
        out.motion
    );
    // The straight return at u_max is what it takes.
    close(out.u.norm(), 0.3, 1e-3);
    let s = energy_barrier(&p, x, e, e_min).expect("valid");
    close(
        follow_rate(&p, &s, 2.0).expect("a speed limit"),
        0.018,
        1e-12,
    );
    assert_eq!(
        follow_rate(&LinearParams { u_max: None, ..p }, &s, 2.0),
        None
    );
}
