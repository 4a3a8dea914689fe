//! Tests of the capacity formulas against the thesis's figures.

use super::*;
use crate::battery::TABLE_5_1;
use crate::check::ValueError;

fn rel_close(got: f64, want: f64, rel: f64) -> bool {
    ((got - want) / want).abs() <= rel
}

fn assert_within_0_1_percent(got: f64, want: f64) {
    assert!(
        rel_close(got, want, 1e-3),
        "got {got}, want {want} within 0.1 %"
    );
}

fn battery(k_e: f64) -> ExponentialBattery {
    TABLE_5_1.with_k_e(k_e).expect("valid battery")
}

fn table_5_1() -> ExponentialCapacity {
    ExponentialCapacity::new(battery(0.0012), 7.2, 25.0, 7).expect("valid Table 5.1")
}

fn table_4_1() -> LinearCapacity {
    let b = LinearBattery::new(0.012, 0.5, 13.2, 10.0).expect("valid Table 4.1 battery");
    LinearCapacity::new(b, 7).expect("valid Table 4.1")
}

fn robot(id: &str, k_e: f64, k_b: f64) -> RobotDischarge {
    RobotDischarge {
        id: RobotId::new(id).expect("valid id"),
        battery: ExponentialBattery::new(8.1, k_b, k_e).expect("valid battery"),
    }
}

#[test]
fn capacity_table_5_1() {
    let c = table_5_1();
    assert_within_0_1_percent(c.delta_t_cr(), 171.3);
    // (5.38) by hand.
    let t = (1.1911f64 / (1.1911 + 7.2 - 8.1)).ln() / 0.0012;
    assert!((c.t_a_full() - t).abs() < 1e-9);
    assert!((c.delta_t_cr() - (t + 25.0) / 7.0).abs() < 1e-9);
    // (5.40).
    let t_ch_cr = c.t_ch_cr().expect("defined for 7 robots");
    assert!((t_ch_cr - t / 6.0).abs() < 1e-9);
    assert!(c.check(None).expect("valid").is_feasible());
}

#[test]
fn capacity_table_5_2() {
    let c = ExponentialCapacity::new(battery(0.00195), 7.2, 25.0, 7).expect("valid");
    assert_within_0_1_percent(c.delta_t_cr(), 106.8);
}

#[test]
fn capacity_table_5_3() {
    let c = ExponentialCapacity::new(battery(0.00195), 7.2, 65.0, 3).expect("valid");
    assert_within_0_1_percent(c.delta_t_cr(), 262.5);
    assert_within_0_1_percent(c.delta_t_cr(), 262.3);
}

#[test]
fn capacity_table_4_1_linear() {
    let c = table_4_1();
    assert_within_0_1_percent(c.delta_t_cr(), 20.77);
    assert!((c.recharge_time() - 6.4).abs() < 1e-12);
    assert_eq!(c.window().0, c.recharge_time());
    assert!(c.check(None).expect("valid").is_feasible());
    // (4.32) with n = 1 is the whole cycle: discharge plus recharge.
    let one = LinearCapacity::new(*c.battery(), 1).expect("valid");
    assert!((one.delta_t_cr() - (3.2 / 0.012 + 3.2 / 0.5)).abs() < 1e-9);
    assert_eq!(one.t_ch_cr(), None);
}

#[test]
fn capacity_linear_window_and_max_robots() {
    let c = table_4_1();
    let ok = c.check(Some(15.0)).expect("valid");
    assert!(ok.is_feasible(), "{ok:?}");
    let low = c.check(Some(5.0)).expect("valid");
    assert!(low.violates(Limit::TChWithinDeltaT));
    assert!(!low.violates(Limit::DeltaTCr));
    let high = c.check(Some(21.0)).expect("valid");
    assert!(high.violates(Limit::DeltaTCr));
    // max_robots agrees with (4.32) at the boundary.
    for robots in 1..=12u32 {
        let cr = linear_delta_t_cr(c.battery(), robots);
        if cr < c.recharge_time() {
            continue;
        }
        assert_eq!(c.max_robots(cr).expect("valid"), robots, "n = {robots}");
        assert_eq!(
            c.max_robots(cr * (1.0 + 1e-9)).expect("valid"),
            robots - 1,
            "n = {robots}"
        );
    }
    // A recharge longer than δ_t: nobody fits.
    assert_eq!(c.max_robots(5.0).expect("valid"), 0);
    // Ē_m (4.28) stays between E_lb and E_max inside the window.
    let e = c.e_m_bar(c.delta_t_cr());
    assert!(e > 10.0 && e < 13.2, "{e}");
}

#[test]
fn capacity_linear_t_ch_cr_is_4_33() {
    // A slow charger: recharge 3.2/0.05 = 64 s > δ_t,cr(7).
    let b = LinearBattery::new(0.012, 0.05, 13.2, 10.0).expect("valid");
    let c = LinearCapacity::new(b, 7).expect("valid");
    let v = c.check(None).expect("valid");
    assert!(v.violates(Limit::TChCr), "{v:?}");
    assert!(!c.report(None).expect("valid").feasible);
}

#[test]
fn capacity_max_robots_consistent_with_delta_t_cr() {
    let c = table_5_1();
    for robots in 1..=12u32 {
        let cr = c.with_robots(robots).expect("valid").delta_t_cr();
        assert_eq!(c.max_robots(cr).expect("valid"), robots, "N = {robots}");
        assert_eq!(
            c.max_robots(cr * (1.0 + 1e-9)).expect("valid"),
            robots - 1,
            "N = {robots}"
        );
    }
    assert_eq!(c.max_robots(165.0).expect("valid"), 7);
    assert_eq!(c.max_robots(171.0).expect("valid"), 7);
    assert_eq!(c.max_robots(172.0).expect("valid"), 6);
    // t_ch > δ_t: no robot count works.
    assert_eq!(c.max_robots(20.0).expect("valid"), 0);
    // δ_t longer than a whole cycle.
    assert_eq!(c.max_robots(c.t_a_full() + 26.0).expect("valid"), 0);
    // A tiny δ_t does not overflow.
    let big = ExponentialCapacity::new(battery(0.0012), 7.2, 0.0, 1).expect("valid");
    assert!(big.max_robots(1e-3).expect("valid") > 1_000_000);
}

#[test]
fn capacity_v_m_bar_spreads_arrivals_by_n_minus_1_delta_t() {
    let c = table_5_1();
    let b = c.battery();
    for delta_t in [50.0, 120.0, 165.0, c.delta_t_cr()] {
        let v_m_bar = c.v_m_bar(delta_t);
        assert!(v_m_bar > 7.2 && v_m_bar < 8.1, "{v_m_bar}");
        let spread = b.arrival_time(8.1, 7.2) - b.arrival_time(8.1, v_m_bar);
        assert!((spread - 6.0 * delta_t).abs() < 1e-6, "{spread}");
    }
    // V̄_m from (5.37) at equality.
    let d = 165.0;
    let expected = 8.1 - 1.1911 + (6.0f64 * 0.0012 * d).exp() * (1.1911 + 7.2 - 8.1);
    assert!((c.v_m_bar(d) - expected).abs() < 1e-12);
    // One robot: V̄_m = V_lb.
    let one = c.with_robots(1).expect("valid");
    assert!((one.v_m_bar(100.0) - 7.2).abs() < 1e-12);
}

#[test]
fn capacity_feasibility_verdicts() {
    let c = table_5_1();
    assert!(c.check(Some(165.0)).expect("valid").is_feasible());
    assert!(c.check(Some(c.delta_t_cr())).expect("valid").is_feasible());

    let v = c.check(Some(175.0)).expect("valid");
    assert_eq!(v.violations.len(), 1, "{v:?}");
    let x = &v.violations[0];
    assert_eq!(x.limit, Limit::DeltaTCr);
    assert_eq!(x.value, 175.0);
    assert!((x.bound - c.delta_t_cr()).abs() < 1e-12);
    assert!((x.excess - (175.0 - c.delta_t_cr())).abs() < 1e-12);
    assert!(
        x.message
            .starts_with("delta_t 175 s exceeds delta_t,cr 171.31 s by 3.69"),
        "{}",
        x.message
    );

    // t_ch 30 s > δ_t 25 s.
    let c30 = ExponentialCapacity::new(battery(0.0012), 7.2, 30.0, 7).expect("valid");
    let v = c30.check(Some(25.0)).expect("valid");
    assert!(v.violates(Limit::TChWithinDeltaT), "{v:?}");
    let x = v
        .violations
        .iter()
        .find(|x| x.limit == Limit::TChWithinDeltaT)
        .expect("present");
    assert!((x.excess - 5.0).abs() < 1e-12);
    assert!(
        x.message
            .starts_with("t_ch 30 s exceeds delta_t 25 s by 5 s"),
        "{}",
        x.message
    );

    // t_ch above t_ch,cr = 1174/6 ≈ 195.7 s, reported even with no δ_t.
    let slow = ExponentialCapacity::new(battery(0.0012), 7.2, 200.0, 7).expect("valid");
    let v = slow.check(None).expect("valid");
    assert!(v.violates(Limit::TChCr), "{v:?}");
    assert!(!slow.report(None).expect("valid").feasible);
    // ... and everything at once.
    let v = slow.check(Some(197.0)).expect("valid");
    assert!(v.violates(Limit::TChCr));
    assert!(v.violates(Limit::TChWithinDeltaT));
    assert!(v.violates(Limit::DeltaTCr));
    // One robot has no t_ch,cr.
    let lone = ExponentialCapacity::new(battery(0.0012), 7.2, 2000.0, 1).expect("valid");
    assert_eq!(lone.t_ch_cr(), None);
    assert!(lone.check(None).expect("valid").is_feasible());
}

#[test]
fn capacity_v_m_bar_must_stay_below_v0() {
    // t_ch = δ_t = δ_t,cr puts (N-1)δ_t exactly at T_a,full: V̄_m would equal V0.
    // With two robots every step is exact: t_ch = T, δ_t,cr = 2T/2 = T = t_ch,cr.
    let c = table_5_1();
    let t = c.t_a_full();
    let edge = ExponentialCapacity::new(*c.battery(), 7.2, t, 2).expect("valid");
    assert_eq!(edge.delta_t_cr(), t);
    let v = edge.check(Some(t)).expect("valid");
    assert_eq!(v.violations.len(), 1, "{v:?}");
    assert!(v.violates(Limit::VMBarBelowV0), "{v:?}");
    assert_eq!(edge.max_robots(t).expect("valid"), 1);
    // Well inside the limits it holds.
    assert!(!c
        .check(Some(165.0))
        .expect("valid")
        .violates(Limit::VMBarBelowV0));
    // Far beyond: reported along with δ_t,cr.
    let v = c.check(Some(300.0)).expect("valid");
    assert!(v.violates(Limit::VMBarBelowV0) && v.violates(Limit::DeltaTCr));
    let x = v
        .violations
        .iter()
        .find(|x| x.limit == Limit::VMBarBelowV0)
        .expect("present");
    assert!((x.value - 1800.0).abs() < 1e-9);
    assert!((x.bound - c.t_a_full()).abs() < 1e-12);
    // V̄_m < V0 ⇔ (N-1) δ_t < T_a,full.
    assert!(c.v_m_bar(300.0) > 8.1);
}

#[test]
fn capacity_heterogeneous_identical_equals_homogeneous() {
    let robots: Vec<_> = (0..7)
        .map(|i| robot(&format!("r{i}"), 0.0012, TABLE_5_1.k_b))
        .collect();
    let h = HeterogeneousCapacity::new(8.1, 7.2, 25.0, robots).expect("valid");
    let c = table_5_1();
    assert_eq!(h.robots(), 7);
    assert_eq!(h.t_a_full(), c.t_a_full());
    assert_eq!(h.delta_t_cr(), c.delta_t_cr());
    assert_eq!(h.t_ch_cr(), c.t_ch_cr());
    for (_, v) in h.v_m_bars(165.0) {
        assert_eq!(v, c.v_m_bar(165.0));
    }
    assert_eq!(
        h.max_robots(165.0).expect("valid"),
        c.max_robots(165.0).expect("valid")
    );
    for d in [None, Some(165.0), Some(175.0), Some(300.0)] {
        let hv = h.check(d).expect("valid");
        let cv = c.check(d).expect("valid");
        assert_eq!(hv.is_feasible(), cv.is_feasible(), "{d:?}");
        let hl: BTreeSet<_> = hv.violations.iter().map(|v| v.limit.key()).collect();
        let cl: BTreeSet<_> = cv.violations.iter().map(|v| v.limit.key()).collect();
        assert_eq!(hl, cl, "{d:?}");
    }
    let hr = h.report(Some(165.0)).expect("valid");
    let cr = c.report(Some(165.0)).expect("valid");
    assert_eq!(hr.delta_t_cr, cr.delta_t_cr);
    assert_eq!(hr.v_m_bar, cr.v_m_bar);
    assert_eq!(hr.max_robots, cr.max_robots);
    assert_eq!(hr.per_robot.as_ref().map(Vec::len), Some(7));
}

#[test]
fn capacity_heterogeneous_uses_fastest_discharger() {
    let robots = vec![
        robot("slow", 0.0010, TABLE_5_1.k_b),
        robot("mid", 0.0012, TABLE_5_1.k_b),
        robot("fast", 0.00195, TABLE_5_1.k_b),
        robot("wide", 0.0012, 1.3),
    ];
    let h = HeterogeneousCapacity::new(8.1, 7.2, 25.0, robots).expect("valid");
    assert_eq!(h.neediest().id.as_str(), "fast");
    assert_eq!(h.slowest().id.as_str(), "slow");
    let t_fast = battery(0.00195).full_discharge_time(7.2);
    assert!((h.t_a_full() - t_fast).abs() < 1e-9);
    assert!((h.delta_t_cr() - (t_fast + 25.0) / 4.0).abs() < 1e-9);
    assert!((h.t_ch_cr().expect("defined") - t_fast / 3.0).abs() < 1e-9);
    // Each robot's V̄_m uses its own k_e, k_b: spread (N-1)δ_t on its own battery.
    let d = 100.0;
    let report = h.report(Some(d)).expect("valid");
    let per = report.per_robot.as_ref().expect("heterogeneous");
    for (r, (id, v)) in per.iter().zip(h.v_m_bars(d)) {
        assert_eq!(r.id, id);
        assert_eq!(r.v_m_bar, Some(v));
        let (m, _) = h.members().find(|(m, _)| m.id == id).expect("member");
        let spread = m.battery.arrival_time(8.1, 7.2) - m.battery.arrival_time(8.1, v);
        assert!((spread - 3.0 * d).abs() < 1e-6);
    }
    let highest = per
        .iter()
        .filter_map(|r| r.v_m_bar)
        .fold(f64::MIN, f64::max);
    assert_eq!(report.v_m_bar, Some(highest));
    assert_eq!(report.neediest.as_ref().map(RobotId::as_str), Some("fast"));
    assert_eq!(report.slowest.as_ref().map(RobotId::as_str), Some("slow"));
    // A δ_t fine for the slow robots but not for the fast one is refused.
    let slow_only = ExponentialCapacity::new(battery(0.0010), 7.2, 25.0, 4).expect("valid");
    let d = 0.5 * (h.delta_t_cr() + slow_only.delta_t_cr());
    assert!(slow_only.check(Some(d)).expect("valid").is_feasible());
    let v = h.check(Some(d)).expect("valid");
    assert!(v.violates(Limit::DeltaTCr), "{v:?}");
    // V̄_m violation names the robot.
    let v = h.check(Some(h.t_a_full() / 3.0 + 1.0)).expect("valid");
    let x = v
        .violations
        .iter()
        .find(|x| x.limit == Limit::VMBarBelowV0)
        .expect("present");
    assert_eq!(x.robot.as_ref().map(RobotId::as_str), Some("fast"));
    assert!(x.message.contains("robot `fast`"), "{}", x.message);
}

#[test]
fn capacity_invalid_inputs_are_named() {
    let b = battery(0.0012);
    assert_eq!(
        ExponentialCapacity::new(b, 7.2, 25.0, 0),
        Err(CapacityError::Robots { got: 0 })
    );
    assert!(matches!(
        ExponentialCapacity::new(b, 7.2, -1.0, 7),
        Err(CapacityError::ChargingTime { .. })
    ));
    assert!(matches!(
        ExponentialCapacity::new(b, 7.2, f64::INFINITY, 7),
        Err(CapacityError::ChargingTime { .. })
    ));
    assert!(ExponentialCapacity::new(b, 7.2, 0.0, 7).is_ok());
    assert!(matches!(
        ExponentialCapacity::new(b, 6.5, 25.0, 7),
        Err(CapacityError::Battery(
            BatteryError::LowerBoundBelowFloor { .. }
        ))
    ));
    assert!(matches!(
        ExponentialCapacity::new(b, 8.5, 25.0, 7),
        Err(CapacityError::Battery(
            BatteryError::LowerBoundAboveFull { .. }
        ))
    ));
    let c = table_5_1();
    for bad in [0.0, -5.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            c.check(Some(bad)),
            Err(CapacityError::Separation { .. })
        ));
        assert!(matches!(
            c.max_robots(bad),
            Err(CapacityError::Separation { .. })
        ));
    }
    let lin = LinearBattery::new(0.012, 0.5, 13.2, 10.0).expect("valid");
    assert_eq!(
        LinearCapacity::new(lin, 0),
        Err(CapacityError::Robots { got: 0 })
    );
    // Heterogeneous.
    assert_eq!(
        HeterogeneousCapacity::new(8.1, 7.2, 25.0, vec![]),
        Err(CapacityError::Robots { got: 0 })
    );
    let other_v0 = RobotDischarge {
        id: RobotId::new("odd").expect("valid"),
        battery: ExponentialBattery::new(8.4, 1.1911, 0.0012).expect("valid"),
    };
    let err = HeterogeneousCapacity::new(
        8.1,
        7.2,
        25.0,
        vec![robot("a", 0.0012, TABLE_5_1.k_b), other_v0],
    )
    .expect_err("v0 differs");
    assert!(matches!(&err, CapacityError::V0Mismatch { id, .. } if id.as_str() == "odd"));
    assert!(err.to_string().contains("robot `odd`"), "{err}");
    assert!(matches!(
        HeterogeneousCapacity::new(
            8.1,
            7.2,
            25.0,
            vec![
                robot("a", 0.0012, TABLE_5_1.k_b),
                robot("a", 0.001, TABLE_5_1.k_b)
            ]
        ),
        Err(CapacityError::DuplicateRobot { .. })
    ));
    // k_b too small for v_lb on one robot only: that robot is named.
    let err = HeterogeneousCapacity::new(
        8.1,
        7.2,
        25.0,
        vec![
            robot("a", 0.0012, TABLE_5_1.k_b),
            robot("thin", 0.0012, 0.8),
        ],
    )
    .expect_err("floor above v_lb");
    assert!(matches!(
        &err,
        CapacityError::Robot { id, source: BatteryError::LowerBoundBelowFloor { .. } }
            if id.as_str() == "thin"
    ));
    assert!(matches!(
        HeterogeneousCapacity::new(8.1, -7.2, 25.0, vec![robot("a", 0.0012, TABLE_5_1.k_b)]),
        Err(CapacityError::Battery(BatteryError::Value(ValueError {
            name: "v_lb",
            ..
        })))
    ));
    assert!(matches!(
        HeterogeneousCapacity::new(f64::NAN, 7.2, 25.0, vec![robot("a", 0.0012, TABLE_5_1.k_b)]),
        Err(CapacityError::Battery(BatteryError::Value(ValueError {
            name: "v0",
            ..
        })))
    ));
    assert!(matches!(
        HeterogeneousCapacity::new(8.1, 7.2, -3.0, vec![robot("a", 0.0012, TABLE_5_1.k_b)]),
        Err(CapacityError::ChargingTime { .. })
    ));
    // Messages name the parameter.
    assert!(CapacityError::Robots { got: 0 }
        .to_string()
        .contains("`robots`"));
    assert!(CapacityError::ChargingTime { value: -1.0 }
        .to_string()
        .contains("`t_ch`"));
    assert!(CapacityError::Separation { value: 0.0 }
        .to_string()
        .contains("`delta_t`"));
}

#[test]
fn capacity_report_json_shape() {
    let query = CapacityQuery::Exponential {
        fleet: FleetDischarge::Homogeneous {
            battery: battery(0.0012),
            robots: 7,
        },
        v_lb: 7.2,
        t_ch: 25.0,
        delta_t: None,
    };
    let report = capacity_report(&query).expect("valid");
    let json = serde_json::to_value(&report).expect("serialises");
    assert_eq!(json["model"], "exponential");
    assert_eq!(json["robots"], 7);
    assert!(json["delta_t"].is_null());
    assert!(json["v_m_bar"].is_null());
    assert!(json["max_robots"].is_null());
    assert!(json["per_robot"].is_null());
    assert_eq!(json["feasible"], true);
    assert_eq!(json["violations"], serde_json::json!([]));
    let cr = json["delta_t_cr"].as_f64().expect("number");
    assert_within_0_1_percent(cr, 171.3);

    let query = CapacityQuery::Exponential {
        fleet: FleetDischarge::Homogeneous {
            battery: battery(0.0012),
            robots: 7,
        },
        v_lb: 7.2,
        t_ch: 25.0,
        delta_t: Some(180.0),
    };
    let report = capacity_report(&query).expect("valid");
    assert!(!report.feasible);
    assert_eq!(report.max_robots, Some(6));
    let json = serde_json::to_value(&report).expect("serialises");
    assert_eq!(json["violations"][0]["limit"], "delta_t_cr");
    for key in ["value", "bound", "excess", "message"] {
        assert!(!json["violations"][0][key].is_null(), "{key}");
    }
    let back: CapacityReport = serde_json::from_value(json).expect("round trip");
    assert_eq!(back, report);

    let lin = CapacityQuery::Linear {
        battery: LinearBattery::new(0.012, 0.5, 13.2, 10.0).expect("valid"),
        robots: 7,
        delta_t: Some(15.0),
    };
    let report = capacity_report(&lin).expect("valid");
    assert_eq!(report.model, CapacityModel::Linear);
    assert_eq!(report.v_m_bar, None);
    assert!(report.e_m_bar.is_some());
    assert!((report.t_ch - 6.4).abs() < 1e-12);
    let json = serde_json::to_string(&report).expect("serialises");
    assert!(json.contains("\"model\":\"linear\""), "{json}");

    let het = CapacityQuery::Exponential {
        fleet: FleetDischarge::Heterogeneous {
            v0: 8.1,
            robots: vec![
                robot("a", 0.0012, TABLE_5_1.k_b),
                robot("b", 0.00195, TABLE_5_1.k_b),
            ],
        },
        v_lb: 7.2,
        t_ch: 25.0,
        delta_t: Some(100.0),
    };
    let report = capacity_report(&het).expect("valid");
    let json = serde_json::to_value(&report).expect("serialises");
    assert_eq!(json["neediest"], "b");
    assert_eq!(json["slowest"], "a");
    assert_eq!(json["per_robot"][1]["id"], "b");
    let back: CapacityReport = serde_json::from_value(json).expect("round trip");
    assert_eq!(back, report);
}

#[test]
fn capacity_display_number() {
    assert_eq!(display_number(171.3054), "171.31");
    assert_eq!(display_number(20.775005), "20.775");
    assert_eq!(display_number(7.97341), "7.9734");
    assert_eq!(display_number(123456.78), "123456.8");
    assert_eq!(display_number(6.4), "6.4");
    assert_eq!(display_number(25.0), "25");
    assert_eq!(display_number(1174.08), "1174.1");
    assert_eq!(display_number(0.0012), "0.0012");
    assert_eq!(display_number(-0.00001), "-0.00001");
    assert_eq!(display_number(0.0), "0");
}
